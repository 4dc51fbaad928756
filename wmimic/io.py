"""Building a :class:`Model` from a MuJoCo ``MjModel`` and allocating :class:`Data`."""

from __future__ import annotations

import importlib.resources
import os

import mujoco
import numpy as np
import warp as wp

from wmimic.kernels.dynamics import MAX_BODY_DOF
from wmimic.kernels.kinematics import MAX_BODY_JNT
from wmimic.types import Data, Model, data_fields

NUSER_BODY = 5
"""Character numbers in each body's ``user`` field: kp, kd, diff_weight, end_effector, fall_contact."""


def character_path(name: str = "humanoid") -> str:
    """Path of a shipped MJCF character (``characters/NAME.xml``)."""
    path = importlib.resources.files("wmimic.characters") / f"{name}.xml"
    if not path.is_file():
        shipped = sorted(p.name[:-4] for p in importlib.resources.files("wmimic.characters").iterdir()
                         if p.name.endswith(".xml"))
        raise FileNotFoundError(f"no shipped character {name!r}; expected one of {shipped}")
    return str(path)


def load_mjcf(path: str | os.PathLike) -> mujoco.MjModel:
    """Compiles an MJCF file with MuJoCo, with an error that names the file when it cannot."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such MJCF file")
    try:
        return mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        raise ValueError(f"{path}: MuJoCo could not compile this MJCF: {e}") from e


def _character(mjm: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Per-body character numbers from ``body_user``, or defaults for models without them.

    Defaults: diff_weight 1 for every body with a joint, end effectors are the leaf bodies, no PD gains, no fall
    contacts.
    """
    if mjm.nuser_body >= NUSER_BODY:
        user = np.asarray(mjm.body_user[:, :NUSER_BODY], dtype=np.float64)
        return {
            "kp": user[:, 0],
            "kd": user[:, 1],
            "diffweight": user[:, 2],
            "endeff": (user[:, 3] > 0.5).astype(np.int32),
            "fallcontact": (user[:, 4] > 0.5).astype(np.int32),
        }
    has_child = np.zeros(mjm.nbody, dtype=bool)
    has_child[mjm.body_parentid[1:]] = True
    leaf = ~has_child
    leaf[0] = False
    return {
        "kp": np.zeros(mjm.nbody),
        "kd": np.zeros(mjm.nbody),
        "diffweight": (mjm.body_jntnum > 0).astype(np.float64),
        "endeff": leaf.astype(np.int32),
        "fallcontact": np.zeros(mjm.nbody, dtype=np.int32),
    }


def _actuators(mjm: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Actuator constants, checking that each is one wmimic supports: a joint transmission, no activation
    dynamics, a fixed gain and no or affine bias (MuJoCo's motor, position and velocity actuators)."""
    nu = mjm.nu
    for a in range(nu):
        name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
        if mjm.actuator_trntype[a] != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise ValueError(f"actuator {name!r}: transmission type {mjm.actuator_trntype[a]} is not supported; "
                             "expected a joint transmission")
        if mjm.actuator_dyntype[a] != int(mujoco.mjtDyn.mjDYN_NONE):
            raise ValueError(f"actuator {name!r}: activation dynamics are not supported (dyntype none expected)")
        if mjm.actuator_gaintype[a] != int(mujoco.mjtGain.mjGAIN_FIXED):
            raise ValueError(f"actuator {name!r}: only a fixed gain is supported")
        if mjm.actuator_biastype[a] not in (int(mujoco.mjtBias.mjBIAS_NONE), int(mujoco.mjtBias.mjBIAS_AFFINE)):
            raise ValueError(f"actuator {name!r}: only no bias or an affine bias is supported")
        jtype = mjm.jnt_type[mjm.actuator_trnid[a, 0]]
        if jtype == int(mujoco.mjtJoint.mjJNT_FREE):
            raise ValueError(f"actuator {name!r}: actuators on free joints are not supported")
    affine = np.asarray(mjm.actuator_biastype) == int(mujoco.mjtBias.mjBIAS_AFFINE)
    return {
        "trnid": np.asarray(mjm.actuator_trnid[:, 0], dtype=np.int32).reshape(nu),
        "gear": np.asarray(mjm.actuator_gear[:, :3]).reshape(nu, 3),
        "gain": np.asarray(mjm.actuator_gainprm[:, 0]).reshape(nu),
        "bias": (np.asarray(mjm.actuator_biasprm[:, :3]) * affine[:, None]).reshape(nu, 3),
        "ctrlrange": np.asarray(mjm.actuator_ctrlrange).reshape(nu, 2),
        "forcerange": np.asarray(mjm.actuator_forcerange).reshape(nu, 2),
        "ctrllimited": np.asarray(mjm.actuator_ctrllimited, dtype=np.int32).reshape(nu),
        "forcelimited": np.asarray(mjm.actuator_forcelimited, dtype=np.int32).reshape(nu),
    }


def _pd_layout(mjm: mujoco.MjModel) -> tuple[np.ndarray, int, np.ndarray, str]:
    """The PD action layout and the motor of each dof.

    Every joint but free ones takes targets, in joint order: three numbers (a rotation vector) for a ball joint,
    one for a hinge or slide. A dof's motor is a plain motor actuator (fixed gain 1, no bias) on its joint whose
    gear is the unit vector of that dof. Returns ``(jnt_actadr, nact, dof_motor, missing)``: ``jnt_actadr`` is -1
    for free joints, ``nact`` the action size, ``dof_motor`` -1 where no motor drives the dof, and ``missing`` names the first such dof ("" when
    every targeted dof has its motor).
    """
    jnt_actadr = np.full(mjm.njnt, -1, dtype=np.int32)
    adr = 0
    for j in range(mjm.njnt):
        t = mjm.jnt_type[j]
        if t == int(mujoco.mjtJoint.mjJNT_FREE):
            continue
        jnt_actadr[j] = adr
        adr += 3 if t == int(mujoco.mjtJoint.mjJNT_BALL) else 1
    dof_motor = np.full(mjm.nv, -1, dtype=np.int32)
    for a in range(mjm.nu):
        plain = (mjm.actuator_gainprm[a, 0] == 1.0 and mjm.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_NONE))
        if not plain:
            continue
        j = mjm.actuator_trnid[a, 0]
        ndof = 3 if mjm.jnt_type[j] == int(mujoco.mjtJoint.mjJNT_BALL) else 1
        gear = np.asarray(mjm.actuator_gear[a, :ndof])
        k = int(np.argmax(np.abs(gear)))
        if gear[k] == 1.0 and np.count_nonzero(gear) == 1:
            dof_motor[mjm.jnt_dofadr[j] + k] = a
    missing = ""
    for i in range(mjm.nv):
        j = mjm.dof_jntid[i]
        if jnt_actadr[j] >= 0 and dof_motor[i] < 0:
            name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
            missing = f"joint {name!r} dof {i - mjm.jnt_dofadr[j]} has no motor with unit gear along it"
            break
    return jnt_actadr, adr, dof_motor, missing


def _names(mjm: mujoco.MjModel, objtype: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(mjm, objtype, i) or "" for i in range(n)]


def _quat_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo's w, x, y, z quaternions as Warp's x, y, z, w."""
    return np.ascontiguousarray(np.asarray(q)[..., [1, 2, 3, 0]])


def put_model(mjm: mujoco.MjModel, device: str | None = None) -> Model:
    """Copies the constants of a compiled MuJoCo model to a Warp device.

    Args:
      mjm: the compiled model (``mujoco.MjModel``).
      device: Warp device ("cpu", "cuda", "cuda:0"); Warp's default device when None.

    Raises:
      ValueError: for model features wmimic does not support, naming the model element.
    """
    device = str(wp.get_device(device))
    if mjm.nmocap:
        raise ValueError(f"model {mjm.names[:20]!r}...: mocap bodies are not supported")
    jntnum = np.asarray(mjm.body_jntnum)
    if jntnum.max(initial=0) > MAX_BODY_JNT:
        b = int(np.argmax(jntnum))
        name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)
        raise ValueError(f"body {name!r} has {jntnum[b]} joints; wmimic supports at most {MAX_BODY_JNT} per body")
    if np.asarray(mjm.body_dofnum).max(initial=0) > MAX_BODY_DOF:
        raise ValueError(f"a body has more than {MAX_BODY_DOF} dofs, more than wmimic supports")
    act = _actuators(mjm)
    parent = np.asarray(mjm.body_parentid)
    treeend = np.arange(1, mjm.nbody + 1)
    for b in range(mjm.nbody - 1, 0, -1):
        treeend[parent[b]] = max(treeend[parent[b]], treeend[b])
    ground = 0.0
    for g in range(mjm.ngeom):
        if mjm.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE) and mjm.geom_bodyid[g] == 0:
            ground = float(mjm.geom_pos[g, 2])
            break
    char = _character(mjm)
    jnt_actadr, nact, dof_motor, pd_missing = _pd_layout(mjm)
    pair_body, pair_anc = [], []
    for b in range(1, mjm.nbody):
        a = b
        while a > 0:
            pair_body.append(b)
            pair_anc.append(a)
            a = parent[a]
    mpair_i, mpair_j = [], []
    for i in range(mjm.nv):
        j = i
        while j >= 0:
            mpair_i.append(i)
            mpair_j.append(j)
            j = mjm.dof_parentid[j]
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit

    def arr(x, dtype=float):
        return wp.array(np.ascontiguousarray(x), dtype=dtype, device=device)

    def iarr(x):
        return wp.array(np.ascontiguousarray(x, dtype=np.int32), dtype=int, device=device)

    host = {
        "body_parentid": parent.astype(np.int32),
        "body_treeend": treeend.astype(np.int32),
        "body_jntadr": np.asarray(mjm.body_jntadr, dtype=np.int32),
        "body_jntnum": jntnum.astype(np.int32),
        "jnt_type": np.asarray(mjm.jnt_type, dtype=np.int32),
        "jnt_qposadr": np.asarray(mjm.jnt_qposadr, dtype=np.int32),
        "jnt_dofadr": np.asarray(mjm.jnt_dofadr, dtype=np.int32),
        "jnt_bodyid": np.asarray(mjm.jnt_bodyid, dtype=np.int32),
        "qpos0": np.asarray(mjm.qpos0, dtype=np.float64),
        "body_diffweight": char["diffweight"],
        "body_endeff": char["endeff"],
        "body_mass": np.asarray(mjm.body_mass, dtype=np.float64),
        "body_kp": char["kp"],
        "jnt_actadr": jnt_actadr,
        "dof_motor": dof_motor,
        "actuator_ctrlrange": act["ctrlrange"],
    }
    return Model(
        device=device,
        nq=mjm.nq,
        nv=mjm.nv,
        nbody=mjm.nbody,
        njnt=mjm.njnt,
        ngeom=mjm.ngeom,
        nu=mjm.nu,
        nact=nact,
        body_names=_names(mjm, mujoco.mjtObj.mjOBJ_BODY, mjm.nbody),
        jnt_names=_names(mjm, mujoco.mjtObj.mjOBJ_JOINT, mjm.njnt),
        geom_names=_names(mjm, mujoco.mjtObj.mjOBJ_GEOM, mjm.ngeom),
        opt_timestep=float(mjm.opt.timestep),
        opt_gravity=wp.vec3(*mjm.opt.gravity),
        qpos0=arr(mjm.qpos0),
        qpos_spring=arr(mjm.qpos_spring),
        body_parentid=iarr(parent),
        body_rootid=iarr(mjm.body_rootid),
        body_treeend=iarr(treeend),
        body_jntadr=iarr(mjm.body_jntadr),
        body_jntnum=iarr(jntnum),
        body_dofadr=iarr(mjm.body_dofadr),
        body_dofnum=iarr(mjm.body_dofnum),
        body_pos=arr(mjm.body_pos, wp.vec3),
        body_quat=arr(_quat_xyzw(mjm.body_quat), wp.quat),
        body_ipos=arr(mjm.body_ipos, wp.vec3),
        body_iquat=arr(_quat_xyzw(mjm.body_iquat), wp.quat),
        body_mass=arr(mjm.body_mass),
        body_subtreemass=arr(mjm.body_subtreemass),
        body_inertia=arr(mjm.body_inertia, wp.vec3),
        jnt_type=iarr(mjm.jnt_type),
        jnt_qposadr=iarr(mjm.jnt_qposadr),
        jnt_dofadr=iarr(mjm.jnt_dofadr),
        jnt_bodyid=iarr(mjm.jnt_bodyid),
        jnt_pos=arr(mjm.jnt_pos, wp.vec3),
        jnt_axis=arr(mjm.jnt_axis, wp.vec3),
        dof_bodyid=iarr(mjm.dof_bodyid),
        dof_jntid=iarr(mjm.dof_jntid),
        dof_parentid=iarr(mjm.dof_parentid),
        geom_type=iarr(mjm.geom_type),
        geom_bodyid=iarr(mjm.geom_bodyid),
        geom_pos=arr(mjm.geom_pos, wp.vec3),
        geom_quat=arr(_quat_xyzw(mjm.geom_quat), wp.quat),
        geom_size=arr(mjm.geom_size, wp.vec3),
        jnt_stiffness=arr(mjm.jnt_stiffness),
        dof_armature=arr(mjm.dof_armature),
        dof_damping=arr(mjm.dof_damping),
        tree_pair_body=iarr(pair_body),
        tree_pair_ancestor=iarr(pair_anc),
        m_pair_i=iarr(mpair_i),
        m_pair_j=iarr(mpair_j),
        actuator_trnid=iarr(act["trnid"]),
        actuator_gear=arr(act["gear"], wp.vec3),
        actuator_gain=arr(act["gain"]),
        actuator_bias=arr(act["bias"], wp.vec3),
        actuator_ctrlrange=arr(act["ctrlrange"], wp.vec2),
        actuator_forcerange=arr(act["forcerange"], wp.vec2),
        actuator_ctrllimited=iarr(act["ctrllimited"]),
        actuator_forcelimited=iarr(act["forcelimited"]),
        jnt_actadr=iarr(jnt_actadr),
        dof_motor=iarr(dof_motor),
        pd_missing=pd_missing,
        disable_gravity=bool(flags & dsbl.mjDSBL_GRAVITY),
        disable_spring=bool(flags & dsbl.mjDSBL_SPRING),
        disable_damper=bool(flags & dsbl.mjDSBL_DAMPER),
        disable_clampctrl=bool(flags & dsbl.mjDSBL_CLAMPCTRL),
        disable_actuation=bool(flags & dsbl.mjDSBL_ACTUATION),
        implicit_damping=bool(np.any(mjm.dof_damping > 0)) and not (flags & dsbl.mjDSBL_EULERDAMP),
        body_diffweight=arr(char["diffweight"]),
        body_endeff=iarr(char["endeff"]),
        body_kp=arr(char["kp"]),
        body_kd=arr(char["kd"]),
        body_fallcontact=iarr(char["fallcontact"]),
        ground_height=ground,
        host=host,
    )


def make_data(m: Model, nworld: int = 1, requires_grad: bool = False) -> Data:
    """Allocates Data for ``nworld`` worlds, with ``qpos = qpos0`` and everything else zero.

    Args:
      m: the model.
      nworld: number of worlds.
      requires_grad: allocate gradient buffers, for ``wp.Tape``.
    """
    if nworld < 1:
        raise ValueError(f"nworld must be at least 1, got {nworld}")
    fields = {}
    for name, (shape, dtype) in data_fields(m, nworld).items():
        fields[name] = wp.zeros(shape, dtype=dtype, device=m.device, requires_grad=requires_grad)
    fields["qpos"].assign(np.tile(m.host["qpos0"], (nworld, 1)))
    return Data(nworld=nworld, **fields)

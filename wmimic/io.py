"""Building a :class:`Model` from a MuJoCo ``MjModel`` and allocating :class:`Data`."""

from __future__ import annotations

import importlib.resources
import os

import mujoco
import numpy as np
import warp as wp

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
    parent = np.asarray(mjm.body_parentid)
    treeend = np.arange(1, mjm.nbody + 1)
    for b in range(mjm.nbody - 1, 0, -1):
        treeend[parent[b]] = max(treeend[parent[b]], treeend[b])
    ground = 0.0
    for g in range(mjm.ngeom):
        if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and mjm.geom_bodyid[g] == 0:
            ground = float(mjm.geom_pos[g, 2])
            break
    char = _character(mjm)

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
    }
    return Model(
        device=device,
        nq=mjm.nq,
        nv=mjm.nv,
        nbody=mjm.nbody,
        njnt=mjm.njnt,
        ngeom=mjm.ngeom,
        nu=mjm.nu,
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

"""Building a :class:`Model` from a MuJoCo ``MjModel`` and allocating :class:`Data`."""

from __future__ import annotations

import importlib.resources
import os

import mujoco
import numpy as np
import warp as wp

from wmimic.kernels.collision import BOX_MAXVERT
from wmimic.kernels.constraint import vec5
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


def character_file(name_or_path: str | os.PathLike = "") -> str:
    """The MJCF file of a character: a path to an existing file, or the name of a shipped character
    (``humanoid``, ``humanoid_hinge``); empty: the shipped humanoid."""
    text = os.fspath(name_or_path)
    if not text:
        return character_path("humanoid")
    if os.path.isfile(text):
        return text
    if os.sep not in text and not text.endswith(".xml"):
        return character_path(text)
    raise FileNotFoundError(f"{text}: no such MJCF file")


def model_name(mjm: mujoco.MjModel) -> str:
    """The model's name (``<mujoco model="...">``), which leads ``mjModel.names``."""
    return bytes(mjm.names).split(b"\0", 1)[0].decode()


def element_name(mjm: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    """An element's MJCF name, or ``#i`` for an unnamed one: how errors and reports name a joint, geom or body."""
    return mujoco.mj_id2name(mjm, obj, int(i)) or f"#{i}"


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

    Defaults: diff_weight 1 for every body with a joint, end effectors are the leaf bodies, no PD gains (a model
    without them is driven through position actuators, see :func:`_pd_layout`), and the fall set is every body but
    those that stand on the floor in the default pose (:func:`standing_bodies`: the feet of a humanoid whose
    ``qpos0`` stands); none for a model without a free joint.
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
    fall = np.zeros(mjm.nbody, dtype=np.int32)
    if np.any(np.asarray(mjm.jnt_type) == int(mujoco.mjtJoint.mjJNT_FREE)):
        fall[1:] = 1
        fall[standing_bodies(mjm)] = 0
    return {
        "kp": np.zeros(mjm.nbody),
        "kd": np.zeros(mjm.nbody),
        "diffweight": (mjm.body_jntnum > 0).astype(np.float64),
        "endeff": leaf.astype(np.int32),
        "fallcontact": fall,
    }


STANDING_TOLERANCE = 0.02
"""A body stands on the floor in the default pose when its lowest geom point is within this [m] of the character's
lowest point (:func:`standing_bodies`)."""


def lowest_point(geom_type, geom_size, geom_xpos, geom_xmat):
    """Height of the lowest point of each geom [m] (spheres, capsules, boxes, cylinders, ellipsoids; others give
    their centre)."""
    z = geom_xpos[..., 2].copy()
    r = geom_size[:, 0]
    sphere = geom_type == mujoco.mjtGeom.mjGEOM_SPHERE
    capsule = geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE
    box = geom_type == mujoco.mjtGeom.mjGEOM_BOX
    z[..., sphere] -= r[sphere]
    # Capsule: the lower cap's centre is half a length along the axis (the geom's z) from the centre.
    axis_z = np.abs(geom_xmat[..., 2, 2])
    z[..., capsule] -= (axis_z * geom_size[:, 1])[..., capsule] + r[capsule]
    # Box: the support point extends |R e_i| * half size along each local axis.
    ext = np.abs(geom_xmat[..., 2, :]) * geom_size
    z[..., box] -= ext.sum(-1)[..., box]
    # Cylinder: the rim of the lower cap, radius times the sine of the axis tilt, plus half the length.
    cyl = geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER
    sin = np.sqrt(np.maximum(0.0, 1.0 - axis_z ** 2))
    z[..., cyl] -= (r * sin + axis_z * geom_size[:, 1])[..., cyl]
    # Ellipsoid: the support distance along -z, |size * (R^T z)|.
    ell = geom_type == mujoco.mjtGeom.mjGEOM_ELLIPSOID
    z[..., ell] -= np.linalg.norm(geom_xmat[..., 2, :] * geom_size, axis=-1)[..., ell]
    return z


def standing_bodies(mjm: mujoco.MjModel) -> np.ndarray:
    """The bodies (indices) whose geoms reach within :data:`STANDING_TOLERANCE` of the character's lowest point in
    the default pose ``qpos0``: a humanoid's feet, when its MJCF stands it on the floor."""
    d = mujoco.MjData(mjm)
    mujoco.mj_kinematics(mjm, d)
    g = np.flatnonzero(np.asarray(mjm.geom_bodyid) > 0)
    if not len(g):
        return np.zeros(0, dtype=int)
    low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], d.geom_xpos[g],
                       d.geom_xmat.reshape(-1, 3, 3)[g])
    return np.unique(np.asarray(mjm.geom_bodyid)[g][low <= low.min() + STANDING_TOLERANCE])


_ENABLE_IGNORED = ("mjENBL_ENERGY", "mjENBL_FWDINV", "mjENBL_INVDISCRETE")
"""Enable flags that do not change what ``mj_step`` computes for the models wmimic accepts (energy, the
forward-inverse comparison and the inverse's integrator); every other enable flag is refused."""


_EQ_SIMULATED = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD), int(mujoco.mjtEq.mjEQ_JOINT))
"""The equality constraints wmimic simulates (mjtEq): connect and weld between bodies, and joint."""


def _check_model(mjm: mujoco.MjModel):
    """Refuses, naming each element and option, what wmimic would simulate differently from MuJoCo.

    Simulated as MuJoCo (each matched in the tests): the Euler integrator (with or without eulerdamp), implicitfast,
    and the Newton, CG or PGS solver with pyramidal cones; free, ball, slide and hinge joints with limits, damping,
    stiffness, armature, friction loss and (hinges and slides) ``actuatorfrcrange``; fixed tendons, and spatial
    tendons through sites and pulleys, with limits, stiffness (with a dead band), damping (Euler) and friction loss;
    connect, weld (between bodies) and joint equality constraints, active as in the model (eq_active0); motor,
    position, velocity and general actuators with a joint transmission, a fixed gain and no or an affine bias;
    contacts of the pairs in :data:`PAIR_SLOTS`; the disable flags that ``put_model`` reads. Sensors are ignored
    (wmimic computes no ``sensordata``); they do not change the dynamics. Refused here: the implicit and RK4
    integrators, fluid forces, noslip, enable flags other than :data:`_ENABLE_IGNORED`, tendons wrapping around a
    sphere or cylinder, a tendon's armature, and its damping under implicitfast, other equality constraints, gravity
    compensation, contact adhesion, flex objects and plugins. Actuators, mocap bodies and contacts are checked where
    they are read.
    """
    problems = []
    opt = mjm.opt
    if opt.integrator not in (int(mujoco.mjtIntegrator.mjINT_EULER), int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)):
        spelled = {"RK4": "RK4", "IMPLICIT": "implicit", "IMPLICITFAST": "implicitfast"}
        kind = mujoco.mjtIntegrator(opt.integrator).name[6:]
        problems.append(f"option integrator=\"{spelled.get(kind, kind.lower())}\": wmimic steps with the Euler and "
                        "implicitfast integrators only")
    fluid = {"density": opt.density, "viscosity": opt.viscosity, "wind": float(np.abs(opt.wind).max())}
    for key, value in fluid.items():
        if value:
            problems.append(f"option {key}={value:g}: fluid forces are not simulated (expected 0)")
    if opt.noslip_iterations:
        problems.append(f"option noslip_iterations={opt.noslip_iterations}: the noslip solver is not simulated")
    for flag, bit in mujoco.mjtEnableBit.__members__.items():
        if flag != "mjNENABLE" and flag not in _ENABLE_IGNORED and opt.enableflags & int(bit):
            problems.append(f"option flag {flag[7:].lower()}=\"enable\": not simulated")

    def name(obj, i):
        return element_name(mjm, obj, i)

    for t in range(mjm.ntendon):
        tendon = f"tendon {name(mujoco.mjtObj.mjOBJ_TENDON, t)!r}"
        wraps = np.asarray(mjm.wrap_type[mjm.tendon_adr[t]:mjm.tendon_adr[t] + mjm.tendon_num[t]])
        if np.any((wraps == int(mujoco.mjtWrap.mjWRAP_SPHERE)) | (wraps == int(mujoco.mjtWrap.mjWRAP_CYLINDER))):
            problems.append(f"{tendon}: wrapping around a sphere or cylinder is not simulated (spatial tendons "
                            "through sites and pulleys are)")
        if mjm.tendon_armature[t]:
            problems.append(f"{tendon}: armature={mjm.tendon_armature[t]:g} is not simulated (expected 0)")
        for key in ("stiffnesspoly", "dampingpoly", "springyield"):
            if np.any(np.asarray(getattr(mjm, f"tendon_{key}")[t]) != 0):
                problems.append(f"{tendon}: {key} is not simulated (expected 0)")
        if mjm.tendon_damping[t] and opt.integrator == int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST):
            problems.append(f"{tendon}: damping={mjm.tendon_damping[t]:g} with the implicitfast integrator is not "
                            "simulated (MuJoCo integrates it implicitly; Euler is simulated)")
    if not opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_EQUALITY):
        for e in range(mjm.neq):
            kind = mujoco.mjtEq(mjm.eq_type[e]).name[5:].lower()
            where = f"equality {name(mujoco.mjtObj.mjOBJ_EQUALITY, e)!r} ({kind})"
            if mjm.eq_type[e] not in _EQ_SIMULATED:
                problems.append(f"{where}: not simulated (connect, weld and joint equalities are)")
            elif mjm.eq_type[e] != int(mujoco.mjtEq.mjEQ_JOINT) and mjm.eq_objtype[e] != int(mujoco.mjtObj.mjOBJ_BODY):
                problems.append(f"{where}: site semantics are not simulated (expected body1 and body2)")
    for b in np.flatnonzero(np.asarray(mjm.body_gravcomp) != 0):
        problems.append(f"body {name(mujoco.mjtObj.mjOBJ_BODY, int(b))!r}: gravcomp={mjm.body_gravcomp[b]:g} is not "
                        "simulated (expected 0)")
    for g in np.flatnonzero(np.asarray(mjm.geom_adhesion) != 0):
        problems.append(f"geom {name(mujoco.mjtObj.mjOBJ_GEOM, int(g))!r}: adhesion={mjm.geom_adhesion[g]:g} is not "
                        "simulated (expected 0)")
    for p in np.flatnonzero(np.asarray(mjm.pair_adhesion) != 0):
        problems.append(f"contact pair {name(mujoco.mjtObj.mjOBJ_PAIR, int(p))!r}: adhesion={mjm.pair_adhesion[p]:g} "
                        "is not simulated (expected 0)")
    if mjm.nflex:
        problems.append(f"{mjm.nflex} flex object(s): not simulated")
    if mjm.nplugin:
        problems.append(f"{mjm.nplugin} plugin instance(s): not simulated")
    if problems:
        seen = list(dict.fromkeys(problems))
        raise ValueError("the model uses what wmimic does not simulate as MuJoCo does: " + "; ".join(seen))


def _actuators(mjm: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Actuator constants, checking that each is one wmimic supports: a joint transmission, no activation
    dynamics, a fixed gain and no or affine bias (MuJoCo's motor, position and velocity actuators)."""
    nu = mjm.nu
    for a in range(nu):
        name = element_name(mjm, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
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


def _pd_layout(mjm: mujoco.MjModel) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, str]:
    """The PD action layout and the actuator that PD control drives for each dof.

    Every joint but free ones takes targets, in joint order: three numbers (a rotation vector) for a ball joint,
    one for a hinge or slide. A dof is driven by one of:

    - a *motor*: an actuator on its joint with fixed gain 1, no bias and a gear that is the unit vector of the dof;
      wmimic computes the torque kp (target - q) with the body's kp (the character's user data) and writes it to
      the motor's ``ctrl``;
    - a *servo* (hinges and slides only): a MuJoCo ``position`` actuator on the joint with unit gear (fixed gain kp,
      affine bias ``0, -kp, -kv``); wmimic writes the target itself to its ``ctrl`` and MuJoCo's actuation makes
      the force kp (ctrl - q) - kv qdot, so the gains are the actuator's.

    A motor is preferred where a dof has both. Returns ``(jnt_actadr, nact, dof_motor, dof_servo, missing)``:
    ``jnt_actadr`` is -1 for free joints, ``nact`` the action size, ``dof_motor`` the driving actuator or -1,
    ``dof_servo`` 1 where that actuator is a servo, and ``missing`` names the first targeted dof that has neither
    ("" when every one has).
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
    dof_servo = np.zeros(mjm.nv, dtype=np.int32)
    ball = int(mujoco.mjtJoint.mjJNT_BALL)
    for a in range(mjm.nu):
        j = mjm.actuator_trnid[a, 0]
        if (mjm.actuator_trntype[a] != int(mujoco.mjtTrn.mjTRN_JOINT)
                or mjm.jnt_type[j] == int(mujoco.mjtJoint.mjJNT_FREE)):
            continue
        gain, bias = mjm.actuator_gainprm[a, 0], mjm.actuator_biasprm[a, :3]
        fixed = mjm.actuator_gaintype[a] == int(mujoco.mjtGain.mjGAIN_FIXED) and \
            mjm.actuator_dyntype[a] == int(mujoco.mjtDyn.mjDYN_NONE)
        motor = fixed and gain == 1.0 and mjm.actuator_biastype[a] == int(mujoco.mjtBias.mjBIAS_NONE)
        servo = (fixed and gain > 0 and mjm.jnt_type[j] != ball and mjm.actuator_biastype[a] == int(
            mujoco.mjtBias.mjBIAS_AFFINE) and bias[0] == 0.0 and bias[1] == -gain)
        if not (motor or servo):
            continue
        ndof = 3 if mjm.jnt_type[j] == ball else 1
        gear = np.asarray(mjm.actuator_gear[a, :ndof])
        k = int(np.argmax(np.abs(gear)))
        if gear[k] != 1.0 or np.count_nonzero(gear) != 1:
            continue
        dof = mjm.jnt_dofadr[j] + k
        if dof_motor[dof] < 0 or (motor and dof_servo[dof]):
            dof_motor[dof], dof_servo[dof] = a, int(not motor)
    missing = ""
    for i in range(mjm.nv):
        j = mjm.dof_jntid[i]
        if jnt_actadr[j] >= 0 and dof_motor[i] < 0:
            name = element_name(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)
            missing = (f"joint {name!r} dof {i - mjm.jnt_dofadr[j]} has no motor (gain 1, unit gear along it) and no "
                       "position actuator with unit gear on it" + (" (ball joints take motors only)"
                                                                   if mjm.jnt_type[j] == ball else ""))
            break
    return jnt_actadr, adr, dof_motor, dof_servo, missing


MJMINVAL = 1e-15
MJMINMU = 1e-5
MJMINIMP = 1e-4
MJMAXIMP = 0.9999
_G = mujoco.mjtGeom
PAIR_SLOTS = {
    (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_SPHERE)): 1,
    (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_CAPSULE)): 2,
    (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_ELLIPSOID)): 1,
    (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_CYLINDER)): 4,
    (int(_G.mjGEOM_PLANE), int(_G.mjGEOM_BOX)): 4,
    (int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_SPHERE)): 1,
    (int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_CAPSULE)): 1,
    (int(_G.mjGEOM_SPHERE), int(_G.mjGEOM_BOX)): 1,
    (int(_G.mjGEOM_CAPSULE), int(_G.mjGEOM_CAPSULE)): 2,
    (int(_G.mjGEOM_CAPSULE), int(_G.mjGEOM_BOX)): 2,
    (int(_G.mjGEOM_BOX), int(_G.mjGEOM_BOX)): BOX_MAXVERT,
}
"""The geom-type pairs wmimic collides (lower type first, as MuJoCo orders a pair) and the most contacts each can
make (mjc_PlaneSphere, mjc_PlaneCapsule, the plane-ellipsoid support point, mjc_PlaneCylinder, mjc_PlaneBox,
mjc_SphereSphere, mjc_SphereCapsule, mjc_SphereBox, mjc_CapsuleCapsule, mjc_CapsuleBox, and mjc_BoxBox's
clipped face: a quadrilateral clipped by four half-planes has at most 8 vertices);
``kernels/collision.collide`` dispatches on the same pairs."""


def _geoms(mjm: mujoco.MjModel, g1: int, g2: int) -> str:
    """How errors name a geom pair: ``geoms 'a' and 'b'``."""
    geom = mujoco.mjtObj.mjOBJ_GEOM
    return f"geoms {element_name(mjm, geom, g1)!r} and {element_name(mjm, geom, g2)!r}"


def _collides(mjm: mujoco.MjModel, g1: int, g2: int, excluded: set[tuple[int, int]]) -> bool:
    """MuJoCo's filter for a geom pair: contype/conaffinity, not the same welded body, not parent and child
    (unless mjDSBL_FILTERPARENT or the parent is the world), not an <exclude>d body pair."""
    if not ((mjm.geom_contype[g1] & mjm.geom_conaffinity[g2]) or (mjm.geom_contype[g2] & mjm.geom_conaffinity[g1])):
        return False
    b1, b2 = mjm.geom_bodyid[g1], mjm.geom_bodyid[g2]
    w1, w2 = mjm.body_weldid[b1], mjm.body_weldid[b2]
    if w1 == w2:
        return False
    if not mjm.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT and w1 and w2:
        if mjm.body_weldid[mjm.body_parentid[w1]] == w2 or mjm.body_weldid[mjm.body_parentid[w2]] == w1:
            return False
    return (min(b1, b2), max(b1, b2)) not in excluded


def _solparams(solref: np.ndarray, solimp: np.ndarray, timestep: float, refsafe: bool):
    """MuJoCo's clamped solimp and the reference stiffness K and damping B (mj_makeImpedance)."""
    solref = np.array(solref, dtype=np.float64)
    solimp = np.array(solimp, dtype=np.float64)
    if (solref[0] > 0) != (solref[1] > 0):
        solref = np.array([0.02, 1.0])
    if refsafe and solref[0] > 0:
        solref[0] = max(solref[0], 2 * timestep)
    solimp[0] = min(MJMAXIMP, max(MJMINIMP, solimp[0]))
    solimp[1] = min(MJMAXIMP, max(MJMINIMP, solimp[1]))
    solimp[2] = max(0.0, solimp[2])
    solimp[3] = min(MJMAXIMP, max(MJMINIMP, solimp[3]))
    solimp[4] = max(1.0, solimp[4])
    dmax = solimp[1]
    if solref[0] > 0:
        k = 1 / max(MJMINVAL, dmax * dmax * solref[0] ** 2 * solref[1] ** 2)
    else:
        k = -solref[0] / max(MJMINVAL, dmax * dmax)
    if solref[1] > 0:
        b = 2 / max(MJMINVAL, dmax * solref[0])
    else:
        b = -solref[1] / max(MJMINVAL, dmax)
    return solimp, k, b


def _contact_params(mjm: mujoco.MjModel, g1: int, g2: int):
    """Contact parameters of a geom pair as MuJoCo mixes them: the higher priority geom's, or else the larger
    condim and friction and solmix-weighted solref and solimp; margin and gap are the sums of the geoms' (MuJoCo 4.0;
    measured on 4.0.1: tests/test_contact.py)."""
    p1, p2 = mjm.geom_priority[g1], mjm.geom_priority[g2]
    if p1 != p2:
        src = g1 if p1 > p2 else g2
        condim = int(mjm.geom_condim[src])
        friction = np.array(mjm.geom_friction[src])
        solref = np.array(mjm.geom_solref[src])
        solimp = np.array(mjm.geom_solimp[src])
    else:
        condim = int(max(mjm.geom_condim[g1], mjm.geom_condim[g2]))
        friction = np.maximum(mjm.geom_friction[g1], mjm.geom_friction[g2])
        s1, s2 = mjm.geom_solmix[g1], mjm.geom_solmix[g2]
        if s1 < MJMINVAL and s2 < MJMINVAL:
            mix = 0.5
        elif s1 < MJMINVAL:
            mix = 0.0
        elif s2 < MJMINVAL:
            mix = 1.0
        else:
            mix = s1 / (s1 + s2)
        r1, r2 = mjm.geom_solref[g1], mjm.geom_solref[g2]
        solref = mix * r1 + (1 - mix) * r2 if (r1[0] > 0 and r2[0] > 0) else np.minimum(r1, r2)
        solimp = mix * mjm.geom_solimp[g1] + (1 - mix) * mjm.geom_solimp[g2]
    margin = mjm.geom_margin[g1] + mjm.geom_margin[g2]  # MuJoCo 4.0 adds the geoms' margins and gaps
    gap = mjm.geom_gap[g1] + mjm.geom_gap[g2]
    return condim, np.maximum(MJMINMU, friction), solref, solimp, margin, gap


def _candidate_pairs(mjm: mujoco.MjModel, excluded: set[tuple[int, int]]):
    """The geom pairs MuJoCo's collision checks, with their contact parameters ``(condim, friction, solref, solimp,
    margin, gap)``: first the explicit ``<contact><pair>`` elements with their own parameters (they ignore
    contype/conaffinity and ``<exclude>``), then every pair that passes :func:`_collides` and is not an explicit
    pair's, with the geoms' mixed parameters (:func:`_contact_params`).

    Raises:
      ValueError: for an explicit pair whose two tangential frictions differ or that sets solreffriction (not
        simulated), naming the pair.
    """
    explicit = set()
    for p in range(mjm.npair):
        g1, g2 = int(mjm.pair_geom1[p]), int(mjm.pair_geom2[p])
        name = element_name(mjm, mujoco.mjtObj.mjOBJ_PAIR, p)
        where = f"contact pair {name!r} ({_geoms(mjm, g1, g2)})"
        friction = np.asarray(mjm.pair_friction[p], dtype=np.float64)
        if friction[0] != friction[1]:
            raise ValueError(f"{where}: friction {friction[0]:g} {friction[1]:g}: two different tangential "
                             "frictions are not simulated (expected equal first two values)")
        if np.any(np.asarray(mjm.pair_solreffriction[p]) != 0):
            raise ValueError(f"{where}: solreffriction is not simulated (expected 0 0)")
        explicit.add((min(g1, g2), max(g1, g2)))
        yield g1, g2, (int(mjm.pair_dim[p]), np.maximum(MJMINMU, friction[:3]), np.array(mjm.pair_solref[p]),
                       np.array(mjm.pair_solimp[p]), float(mjm.pair_margin[p]), float(mjm.pair_gap[p]))
    for g1 in range(mjm.ngeom):
        for g2 in range(g1 + 1, mjm.ngeom):
            if (g1, g2) not in explicit and _collides(mjm, g1, g2, excluded):
                yield g1, g2, _contact_params(mjm, g1, g2)


EFC_LIMIT, EFC_PYRAMID, EFC_FRICTIONLESS, EFC_FRICTION, EFC_EQUALITY = range(5)
EFC_KIND_NAMES = {EFC_LIMIT: "limit", EFC_PYRAMID: "contact (pyramid edge)", EFC_FRICTIONLESS: "contact (frictionless)",
                  EFC_FRICTION: "friction loss", EFC_EQUALITY: "equality"}
"""The kinds of efc rows (``Model.host["efc_type"]``): joint and tendon limits, the edges of a pyramidal contact, a
frictionless contact, friction loss (a dof's or a tendon's), equality constraints."""


def _constraint_layout(mjm: mujoco.MjModel) -> dict:
    """The fixed constraint rows of every world: joint-limit slots first, then the two sides of each limited
    tendon, the rows of each active equality constraint (3 for a connect, 6 for a weld, 1 for a joint), the
    contact slots of each geom pair that may collide, and one friction-loss row per dof with frictionloss (see
    kernels/constraint.py), with each row's constant parameters. An equality row has frictionloss +inf: the
    Huber cost without its bound, always quadratic.

    Raises:
      ValueError: for contacts wmimic does not support (a pair not in :data:`PAIR_SLOTS`;
        condim other than 1 or 3; elliptic cones; an explicit pair with two tangential frictions or
        solreffriction), naming the geoms.
    """
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit
    refsafe = not flags & dsbl.mjDSBL_REFSAFE
    dt = float(mjm.opt.timestep)
    rows = {"type": [], "solimp": [], "k": [], "b": [], "diagapprox": [], "rscale": [], "frictionloss": []}

    def add_row(kind, solimp, k, b, dA, rscale, frictionloss=0.0):
        rows["frictionloss"].append(frictionloss)
        rows["type"].append(kind)
        rows["solimp"].append(solimp)
        rows["k"].append(k)
        rows["b"].append(b)
        rows["diagapprox"].append(dA)
        rows["rscale"].append(rscale)

    constrained = not flags & dsbl.mjDSBL_CONSTRAINT
    lim_jnt, lim_side = [], []
    tlim_tendon, tlim_side = [], []
    if constrained and not flags & dsbl.mjDSBL_LIMIT:
        for j in range(mjm.njnt):
            if not mjm.jnt_limited[j]:
                continue
            t = mjm.jnt_type[j]
            sides = [0] if t == int(mujoco.mjtJoint.mjJNT_BALL) else [-1, 1]
            solimp, k, b = _solparams(mjm.jnt_solref[j], mjm.jnt_solimp[j], dt, refsafe)
            for side in sides:
                lim_jnt.append(j)
                lim_side.append(side)
                add_row(EFC_LIMIT, solimp, k, b, float(mjm.dof_invweight0[mjm.jnt_dofadr[j]]), 1.0)
        for t in range(mjm.ntendon):
            if not mjm.tendon_limited[t]:
                continue
            solimp, k, b = _solparams(mjm.tendon_solref_lim[t], mjm.tendon_solimp_lim[t], dt, refsafe)
            for side in (-1, 1):
                tlim_tendon.append(t)
                tlim_side.append(side)
                add_row(EFC_LIMIT, solimp, k, b, float(mjm.tendon_invweight0[t]), 1.0)
    eqs = {"id": [], "efcadr": []}
    if constrained and not flags & dsbl.mjDSBL_EQUALITY:
        for e in range(mjm.neq):
            if not mjm.eq_active0[e]:
                continue
            solimp, k, b = _solparams(mjm.eq_solref[e], mjm.eq_solimp[e], dt, refsafe)
            b1, b2 = int(mjm.eq_obj1id[e]), int(mjm.eq_obj2id[e])
            eqs["id"].append(e)
            eqs["efcadr"].append(len(rows["type"]))
            if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT):
                dA = float(mjm.dof_invweight0[mjm.jnt_dofadr[b1]])
                if b2 >= 0:
                    dA += float(mjm.dof_invweight0[mjm.jnt_dofadr[b2]])
                add_row(EFC_EQUALITY, solimp, k, b, dA, 1.0, np.inf)
                continue
            weld = mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_WELD)
            for r in range(6 if weld else 3):
                rot = int(r > 2)
                add_row(EFC_EQUALITY, solimp, k, b, float(mjm.body_invweight0[b1, rot] + mjm.body_invweight0[b2, rot]),
                        1.0, np.inf)
    pairs = {"geom1": [], "geom2": [], "slot": [], "nslot": [], "margin": []}
    con = {"geom1": [], "geom2": [], "efcadr": [], "dim": [], "friction": [], "includemargin": []}
    if constrained and not flags & dsbl.mjDSBL_CONTACT and mjm.ngeom:
        if mjm.opt.cone != int(mujoco.mjtCone.mjCONE_PYRAMIDAL):
            raise ValueError("only pyramidal friction cones (option cone=\"pyramidal\") are supported")
        excluded = set()
        for sig in np.asarray(mjm.exclude_signature).reshape(-1):
            b1, b2 = int(sig) >> 16, int(sig) & 0xFFFF
            excluded.add((min(b1, b2), max(b1, b2)))
        for g1, g2, params in _candidate_pairs(mjm, excluded):
            a, b = (g1, g2) if mjm.geom_type[g1] <= mjm.geom_type[g2] else (g2, g1)
            kind = (int(mjm.geom_type[a]), int(mjm.geom_type[b]))
            if kind not in PAIR_SLOTS:
                names = " and ".join(mujoco.mjtGeom(t).name[7:].lower() for t in kind)
                raise ValueError(
                    f"{_geoms(mjm, g1, g2)} ({names}) may collide, but "
                    "wmimic collides a plane with spheres, capsules, ellipsoids, cylinders and boxes, spheres with "
                    "spheres, capsules and boxes, capsules with capsules and boxes, and boxes with boxes, only "
                    "(exclude the pair with contype/conaffinity or <exclude>)")
            condim, friction, solref, solimp, margin, gap = params
            if condim not in (1, 3):
                raise ValueError(f"{_geoms(mjm, a, b)}: condim {condim} is not supported; expected 1 or 3")
            solimp, k, bb = _solparams(solref, solimp, dt, refsafe)
            ba, bb_ = mjm.geom_bodyid[a], mjm.geom_bodyid[b]
            tran = float(mjm.body_invweight0[ba, 0] + mjm.body_invweight0[bb_, 0])
            pairs["geom1"].append(a)
            pairs["geom2"].append(b)
            pairs["slot"].append(len(con["geom1"]))
            pairs["nslot"].append(PAIR_SLOTS[kind])
            pairs["margin"].append(margin + gap)  # MuJoCo 4.0: detection within margin + gap, rows within margin
            for _ in range(PAIR_SLOTS[kind]):
                con["geom1"].append(a)
                con["geom2"].append(b)
                con["efcadr"].append(len(rows["type"]))
                con["dim"].append(condim)
                con["friction"].append(friction[[0, 0]])
                con["includemargin"].append(margin)
                if condim == 1:
                    add_row(EFC_FRICTIONLESS, solimp, k, bb, tran, 1.0)
                else:
                    f0 = friction[0]
                    rscale = 2 * f0 * f0 / max(MJMINVAL, mjm.opt.impratio)
                    for _ in range(4):
                        add_row(EFC_PYRAMID, solimp, k, bb, tran + f0 * f0 * tran, rscale)
    fric_dof, fric_tendon = [], []
    if constrained and not flags & dsbl.mjDSBL_FRICTIONLOSS:
        for dof in np.flatnonzero(np.asarray(mjm.dof_frictionloss) > 0):
            solimp, k, b = _solparams(mjm.dof_solref[dof], mjm.dof_solimp[dof], dt, refsafe)
            fric_dof.append(int(dof))
            fric_tendon.append(-1)
            add_row(EFC_FRICTION, solimp, k, b, float(mjm.dof_invweight0[dof]), 1.0, float(mjm.dof_frictionloss[dof]))
        for t in np.flatnonzero(np.asarray(mjm.tendon_frictionloss) > 0):
            solimp, k, b = _solparams(mjm.tendon_solref_fri[t], mjm.tendon_solimp_fri[t], dt, refsafe)
            fric_dof.append(-1)
            fric_tendon.append(int(t))
            add_row(EFC_FRICTION, solimp, k, b, float(mjm.tendon_invweight0[t]), 1.0,
                    float(mjm.tendon_frictionloss[t]))
    mask = np.zeros((mjm.nbody, mjm.nv), dtype=np.int32)
    for body in range(mjm.nbody):
        a = body
        while a > 0:
            n = mjm.body_dofnum[a]
            mask[body, mjm.body_dofadr[a]:mjm.body_dofadr[a] + n] = 1
            a = mjm.body_parentid[a]
    return {"lim_jnt": lim_jnt, "lim_side": lim_side, "tlim_tendon": tlim_tendon, "tlim_side": tlim_side, "eqs": eqs,
            "pairs": pairs, "con": con, "fric_dof": fric_dof, "fric_tendon": fric_tendon, "rows": rows,
            "dofmask": mask}


def _csr(lists: list[list[int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-entry lists as (count, first index, the entries one list after another), int32; the entries hold one 0
    where every list is empty (a kernel argument needs an element)."""
    num = np.array([len(x) for x in lists], dtype=np.int32)
    flat = np.array([i for x in lists for i in x] or [0], dtype=np.int32)
    return num, np.cumsum(num, dtype=np.int32) - num, flat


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
      ValueError: for model features wmimic does not support, naming the model element and option
        (:func:`_check_model` lists what is accepted).
    """
    device = str(wp.get_device(device))
    _check_model(mjm)
    if mjm.nmocap:
        b = int(np.flatnonzero(np.asarray(mjm.body_mocapid) >= 0)[0])
        raise ValueError(f"body {element_name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)!r}: mocap bodies are not supported")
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
    depth = np.zeros(mjm.nbody, dtype=np.int32)
    for b in range(1, mjm.nbody):
        depth[b] = depth[parent[b]] + 1
    level = np.argsort(depth, kind="stable").astype(np.int32)
    levels = tuple((int(np.searchsorted(depth[level], k)), int(np.sum(depth == k))) for k in range(depth.max() + 1))
    ground = 0.0
    for g in range(mjm.ngeom):
        if mjm.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE) and mjm.geom_bodyid[g] == 0:
            ground = float(mjm.geom_pos[g, 2])
            break
    char = _character(mjm)
    jnt_actadr, nact, dof_motor, dof_servo, pd_missing = _pd_layout(mjm)
    # MuJoCo clamps the total actuator force of hinges and slides (one dof each) only
    scalar = np.isin(mjm.jnt_type, (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)))
    dof_actfrclimited = (scalar & (np.asarray(mjm.jnt_actfrclimited) != 0))[np.asarray(mjm.dof_jntid)]
    cl = _constraint_layout(mjm)
    rows, pairs, con = cl["rows"], cl["pairs"], cl["con"]
    # the dofs each efc row's Jacobian can touch: a limit its joint's, a contact its bodies' ancestors', a friction
    # loss its dof
    ball = int(mujoco.mjtJoint.mjJNT_BALL)
    row_dofs = [list(range(mjm.jnt_dofadr[j], mjm.jnt_dofadr[j] + (3 if mjm.jnt_type[j] == ball else 1)))
                for j in cl["lim_jnt"]]
    # per wrap: a joint's qpos address and dof, or a site's body and position in it (-1 where not)
    wrap_type = np.asarray(mjm.wrap_type, dtype=np.int32).reshape(-1)
    wrap_obj = np.asarray(mjm.wrap_objid, dtype=np.int64).reshape(-1)
    joint = wrap_type == int(mujoco.mjtWrap.mjWRAP_JOINT)
    site = wrap_type == int(mujoco.mjtWrap.mjWRAP_SITE)
    wrap_qposadr = np.array([mjm.jnt_qposadr[o] if j else -1 for o, j in zip(wrap_obj, joint)], dtype=np.int32)
    wrap_dof = np.array([mjm.jnt_dofadr[o] if j else -1 for o, j in zip(wrap_obj, joint)], dtype=np.int32)
    wrap_body = np.array([mjm.site_bodyid[o] if k else -1 for o, k in zip(wrap_obj, site)], dtype=np.int32)
    wrap_local = np.array([mjm.site_pos[o] if k else np.zeros(3) for o, k in zip(wrap_obj, site)]).reshape(-1, 3)

    def tendon_dofs(t):
        w = slice(mjm.tendon_adr[t], mjm.tendon_adr[t] + mjm.tendon_num[t])
        dofs = set(wrap_dof[w][wrap_dof[w] >= 0].tolist())
        for b in wrap_body[w][wrap_body[w] >= 0]:
            dofs.update(np.flatnonzero(cl["dofmask"][b]).tolist())
        return sorted(dofs)

    ten_dofs = [tendon_dofs(t) for t in range(mjm.ntendon)]
    row_dofs += [ten_dofs[t] for t in cl["tlim_tendon"]]
    eq_dofs = []
    for e in cl["eqs"]["id"]:
        b1, b2 = int(mjm.eq_obj1id[e]), int(mjm.eq_obj2id[e])
        if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT):
            dofs = [int(mjm.jnt_dofadr[b1])] + ([int(mjm.jnt_dofadr[b2])] if b2 >= 0 else [])
            eq_dofs.append(sorted(dofs))
            row_dofs.append(sorted(dofs))
        else:
            dofs = np.flatnonzero(cl["dofmask"][b1] | cl["dofmask"][b2]).tolist()
            eq_dofs.append(dofs)
            row_dofs += [dofs] * (6 if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_WELD) else 3)
    for g1, g2, dim in zip(con["geom1"], con["geom2"], con["dim"]):
        dofs = np.flatnonzero(cl["dofmask"][mjm.geom_bodyid[g1]] | cl["dofmask"][mjm.geom_bodyid[g2]]).tolist()
        row_dofs += [dofs] * (1 if dim == 1 else 4)
    row_dofs += [[dof] if t < 0 else ten_dofs[t] for dof, t in zip(cl["fric_dof"], cl["fric_tendon"])]
    ten_dofnum, ten_dofadr, ten_dof = _csr(ten_dofs)
    assert len(row_dofs) == len(rows["type"])
    efc_dofnum, efc_dofadr, efc_dof = _csr(row_dofs)
    efc_treenum, efc_treeadr, efc_tree = _csr([sorted({int(mjm.dof_treeid[i]) for i in x}) for x in row_dofs])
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
    # The Newton Hessian's pairs: the mass matrix's, every pair of dofs that move the two bodies of a contact
    # between two moving bodies (J' D J couples them; a contact with the world spans one body's ancestors only), and
    # the dofs of each limited tendon.
    hpairs = set(zip(mpair_i, mpair_j))
    for g1, g2 in zip(pairs["geom1"], pairs["geom2"]):
        b1, b2 = mjm.geom_bodyid[g1], mjm.geom_bodyid[g2]
        if b1 and b2:
            dofs = np.flatnonzero(cl["dofmask"][b1] | cl["dofmask"][b2])
            hpairs.update((int(i), int(j)) for i in dofs for j in dofs if j <= i)
    for dofs in eq_dofs:  # an equality couples the dofs of its two bodies or joints
        hpairs.update((max(i, j), min(i, j)) for i in dofs for j in dofs)
    for t in set(cl["tlim_tendon"]) | {t for t in cl["fric_tendon"] if t >= 0}:  # a tendon's dofs, in any branches
        dofs = ten_dofs[t]
        hpairs.update((int(max(i, j)), int(min(i, j))) for i in dofs for j in dofs)
    hpair_i, hpair_j = (list(x) for x in zip(*sorted(hpairs))) if hpairs else ([], [])
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit

    def arr(x, dtype=float):
        return wp.array(np.ascontiguousarray(x), dtype=dtype, device=device)

    def iarr(x):
        return wp.array(np.ascontiguousarray(x, dtype=np.int32), dtype=int, device=device)

    eq_ids = np.asarray(cl["eqs"]["id"], dtype=np.int64)
    eq_data = np.asarray(mjm.eq_data, dtype=np.float64).reshape(-1, mujoco.mjNEQDATA)[eq_ids]
    # a joint equality's two joints: qpos address, dof address and qpos0 (-1 and 0 where there is none)
    eq_jnt = np.full((len(eq_ids), 4), -1, dtype=np.int32)
    eq_ref = np.zeros((len(eq_ids), 2))
    for k, e in enumerate(eq_ids):
        if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT):
            for side, j in enumerate((mjm.eq_obj1id[e], mjm.eq_obj2id[e])):
                if j >= 0:
                    eq_jnt[k, 2 * side:2 * side + 2] = mjm.jnt_qposadr[j], mjm.jnt_dofadr[j]
                    eq_ref[k, side] = mjm.qpos0[mjm.jnt_qposadr[j]]
    eq_relpose = eq_data[:, [7, 8, 9, 6]]  # a weld's relpose, w x y z -> Warp's x y z w
    # each row's impedance is taken at the norm of its constraint's violations (a connect's 3 rows, a weld's 6)
    impadr = np.arange(len(rows["type"]), dtype=np.int32)
    impnum = np.ones(len(rows["type"]), dtype=np.int32)
    for e, adr in zip(cl["eqs"]["id"], cl["eqs"]["efcadr"]):
        n = {int(mujoco.mjtEq.mjEQ_CONNECT): 3, int(mujoco.mjtEq.mjEQ_WELD): 6}.get(int(mjm.eq_type[e]), 1)
        impadr[adr:adr + n] = adr
        impnum[adr:adr + n] = n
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
        "dof_servo": dof_servo,
        "actuator_ctrlrange": act["ctrlrange"],
        "lim_jnt": np.asarray(cl["lim_jnt"], dtype=np.int32),
        "lim_side": np.asarray(cl["lim_side"], dtype=np.int32),
        "con_geom1": np.asarray(con["geom1"], dtype=np.int32),
        "con_geom2": np.asarray(con["geom2"], dtype=np.int32),
        "con_efcadr": np.asarray(con["efcadr"], dtype=np.int32),
        "con_dim": np.asarray(con["dim"], dtype=np.int32),
        "efc_type": np.asarray(rows["type"], dtype=np.int32),
    }
    return Model(
        device=device,
        side_stream=wp.Stream(device) if wp.get_device(device).is_cuda else None,
        nq=mjm.nq,
        nv=mjm.nv,
        nbody=mjm.nbody,
        njnt=mjm.njnt,
        ngeom=mjm.ngeom,
        nu=mjm.nu,
        nact=nact,
        model_name=model_name(mjm),
        body_names=_names(mjm, mujoco.mjtObj.mjOBJ_BODY, mjm.nbody),
        jnt_names=_names(mjm, mujoco.mjtObj.mjOBJ_JOINT, mjm.njnt),
        geom_names=_names(mjm, mujoco.mjtObj.mjOBJ_GEOM, mjm.ngeom),
        opt_timestep=float(mjm.opt.timestep),
        opt_gravity=wp.vec3(*mjm.opt.gravity),
        qpos0=arr(mjm.qpos0),
        qpos_spring=arr(mjm.qpos_spring),
        body_parentid=iarr(parent),
        body_levels=levels,
        body_level=iarr(level),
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
        h_pair_i=iarr(hpair_i),
        h_pair_j=iarr(hpair_j),
        actuator_trnid=iarr(act["trnid"]),
        actuator_gear=arr(act["gear"], wp.vec3),
        actuator_gain=arr(act["gain"]),
        actuator_bias=arr(act["bias"], wp.vec3),
        actuator_ctrlrange=arr(act["ctrlrange"], wp.vec2),
        actuator_forcerange=arr(act["forcerange"], wp.vec2),
        actuator_ctrllimited=iarr(act["ctrllimited"]),
        actuator_forcelimited=iarr(act["forcelimited"]),
        actfrclimited=bool(dof_actfrclimited.any()),
        dof_actfrclimited=iarr(dof_actfrclimited),
        dof_actfrcrange=arr(np.asarray(mjm.jnt_actfrcrange)[np.asarray(mjm.dof_jntid)], wp.vec2),
        jnt_actadr=iarr(jnt_actadr),
        dof_motor=iarr(dof_motor),
        dof_servo=iarr(dof_servo),
        pd_missing=pd_missing,
        nlimit=len(cl["lim_jnt"]),
        nconmax=len(con["geom1"]),
        njmax=len(rows["type"]),
        npair=len(pairs["geom1"]),
        opt_iterations=int(mjm.opt.iterations),
        opt_tolerance=float(mjm.opt.tolerance),
        opt_ls_iterations=int(mjm.opt.ls_iterations),
        opt_ls_tolerance=float(mjm.opt.ls_tolerance),
        disable_warmstart=bool(flags & dsbl.mjDSBL_WARMSTART),
        solver_cg=mjm.opt.solver == int(mujoco.mjtSolver.mjSOL_CG),
        disable_island=bool(flags & dsbl.mjDSBL_ISLAND),
        ntree=int(mjm.ntree),
        dof_treeid=iarr(np.asarray(mjm.dof_treeid) if mjm.nv else np.zeros(1)),
        jnt_range=arr(mjm.jnt_range, wp.vec2),
        jnt_margin=arr(mjm.jnt_margin),
        body_dofmask=wp.array(cl["dofmask"], dtype=int, device=device),
        lim_jnt=iarr(cl["lim_jnt"]),
        lim_side=iarr(cl["lim_side"]),
        ntendonlimit=len(cl["tlim_tendon"]),
        tlim_tendon=iarr(cl["tlim_tendon"]),
        tlim_side=iarr(cl["tlim_side"]),
        tendon_adr=iarr(np.asarray(mjm.tendon_adr)),
        tendon_num=iarr(np.asarray(mjm.tendon_num)),
        tendon_range=arr(np.asarray(mjm.tendon_range).reshape(-1, 2), wp.vec2),
        tendon_margin=arr(np.asarray(mjm.tendon_margin)),
        wrap_type=iarr(wrap_type),
        wrap_qposadr=iarr(wrap_qposadr),
        wrap_dofadr=iarr(wrap_dof),
        wrap_body=iarr(wrap_body),
        wrap_local=arr(wrap_local.reshape(-1, 3), wp.vec3),
        wrap_coef=arr(np.asarray(mjm.wrap_prm).reshape(-1)),
        neq=len(cl["eqs"]["id"]),
        eq_type=iarr(np.asarray(mjm.eq_type)[eq_ids]),
        eq_obj1id=iarr(np.asarray(mjm.eq_obj1id)[eq_ids]),
        eq_obj2id=iarr(np.asarray(mjm.eq_obj2id)[eq_ids]),
        eq_efcadr=iarr(cl["eqs"]["efcadr"]),
        eq_data=arr(eq_data),
        eq_qposadr1=iarr(eq_jnt[:, 0]),
        eq_dofadr1=iarr(eq_jnt[:, 1]),
        eq_qposadr2=iarr(eq_jnt[:, 2]),
        eq_dofadr2=iarr(eq_jnt[:, 3]),
        eq_ref=arr(eq_ref, wp.vec2),
        eq_relpose=arr(eq_relpose, wp.quat),
        efc_impadr=iarr(impadr),
        efc_impnum=iarr(impnum),
        nfriction=len(cl["fric_dof"]),
        fric_dof=iarr(cl["fric_dof"]),
        fric_tendon=iarr(cl["fric_tendon"]),
        ntendon=int(mjm.ntendon),
        ten_dofadr=iarr(ten_dofadr),
        ten_dofnum=iarr(ten_dofnum),
        ten_dof=iarr(ten_dof),
        tendon_stiffness=arr(np.asarray(mjm.tendon_stiffness).reshape(-1)),
        tendon_lengthspring=arr(np.asarray(mjm.tendon_lengthspring).reshape(-1, 2), wp.vec2),
        tendon_damping=arr(np.asarray(mjm.tendon_damping).reshape(-1)),
        efc_frictionloss=arr(np.asarray(rows["frictionloss"], dtype=np.float64)),
        pair_geom1=iarr(pairs["geom1"]),
        pair_geom2=iarr(pairs["geom2"]),
        pair_slot=iarr(pairs["slot"]),
        pair_nslot=iarr(pairs["nslot"]),
        pair_margin=arr(np.asarray(pairs["margin"], dtype=np.float64)),
        con_geom1=iarr(con["geom1"]),
        con_geom2=iarr(con["geom2"]),
        con_efcadr=iarr(con["efcadr"]),
        con_dim=iarr(con["dim"]),
        con_friction=arr(np.asarray(con["friction"], dtype=np.float64).reshape(-1, 2), wp.vec2),
        con_includemargin=arr(np.asarray(con["includemargin"], dtype=np.float64)),
        efc_dofadr=iarr(efc_dofadr),
        efc_dofnum=iarr(efc_dofnum),
        efc_dof=iarr(efc_dof),
        efc_treeadr=iarr(efc_treeadr),
        efc_treenum=iarr(efc_treenum),
        efc_tree=iarr(efc_tree),
        efc_solimp=arr(np.asarray(rows["solimp"], dtype=np.float64).reshape(-1, 5), vec5),
        efc_k=arr(np.asarray(rows["k"], dtype=np.float64)),
        efc_b=arr(np.asarray(rows["b"], dtype=np.float64)),
        efc_diagapprox=arr(np.asarray(rows["diagapprox"], dtype=np.float64)),
        efc_rscale=arr(np.asarray(rows["rscale"], dtype=np.float64)),
        disable_gravity=bool(flags & dsbl.mjDSBL_GRAVITY),
        disable_spring=bool(flags & dsbl.mjDSBL_SPRING),
        disable_damper=bool(flags & dsbl.mjDSBL_DAMPER),
        disable_clampctrl=bool(flags & dsbl.mjDSBL_CLAMPCTRL),
        disable_actuation=bool(flags & dsbl.mjDSBL_ACTUATION),
        implicit_damping=bool(np.any(mjm.dof_damping > 0)) and not flags & (dsbl.mjDSBL_EULERDAMP | dsbl.mjDSBL_DAMPER),
        implicitfast=int(mjm.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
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

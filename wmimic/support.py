"""What wmimic simulates as MuJoCo does, and the checks :func:`wmimic.put_model` runs before it reads a model.

Each check refuses, naming the element and the option, what wmimic would simulate differently from MuJoCo. The
joint and geom types are the enums of ``kernels/math.py`` (:class:`JointType`, :class:`GeomType`); contacts are
checked by pair where the pair table is read (:func:`wmimic.collision_driver.pair_layout`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from wmimic.mjcf import element_name
from wmimic.kernels.dynamics import MAX_BODY_DOF
from wmimic.kernels.kinematics import MAX_BODY_JNT
from wmimic.kernels.math import JointType


def check_model(mjm: mujoco.MjModel):
    """Refuses what wmimic does not simulate as MuJoCo: the options and elements of :func:`_check_options`, mocap
    bodies, joint types outside :class:`JointType`, bodies with more joints or dofs than the kernels hold, and
    actuators other than those :func:`_check_actuators` accepts.

    Raises:
      ValueError: naming the model element and option.
    """
    _check_options(mjm)
    if mjm.nmocap:
        b = int(np.flatnonzero(np.asarray(mjm.body_mocapid) >= 0)[0])
        raise ValueError(f"body {element_name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)!r}: mocap bodies are not supported")
    unknown = np.flatnonzero(~np.isin(mjm.jnt_type, [int(t) for t in JointType]))
    if len(unknown):
        j = int(unknown[0])
        raise ValueError(f"joint {element_name(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)!r}: type {int(mjm.jnt_type[j])} is "
                         f"not simulated; expected one of {[t.name.lower() for t in JointType]}")
    jntnum = np.asarray(mjm.body_jntnum)
    if jntnum.max(initial=0) > MAX_BODY_JNT:
        b = int(np.argmax(jntnum))
        name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)
        raise ValueError(f"body {name!r} has {jntnum[b]} joints; wmimic supports at most {MAX_BODY_JNT} per body")
    if np.asarray(mjm.body_dofnum).max(initial=0) > MAX_BODY_DOF:
        raise ValueError(f"a body has more than {MAX_BODY_DOF} dofs, more than wmimic supports")
    _check_actuators(mjm)


_ENABLE_IGNORED = ("mjENBL_ENERGY", "mjENBL_FWDINV", "mjENBL_INVDISCRETE")
"""Enable flags that do not change what ``mj_step`` computes for the models wmimic accepts (energy, the
forward-inverse comparison and the inverse's integrator); every other enable flag is refused."""


_EQ_SIMULATED = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD), int(mujoco.mjtEq.mjEQ_JOINT))
"""The equality constraints wmimic simulates (mjtEq): connect and weld between bodies, and joint."""


def _check_options(mjm: mujoco.MjModel):
    """Refuses the options and elements wmimic would simulate differently from MuJoCo.

    Simulated as MuJoCo (each matched in the tests): the Euler integrator (with or without eulerdamp), implicitfast,
    and the Newton, CG or PGS solver with pyramidal cones; free, ball, slide and hinge joints with limits, damping,
    stiffness, armature, friction loss and (hinges and slides) ``actuatorfrcrange``; fixed tendons, and spatial
    tendons through sites and pulleys, with limits, stiffness (with a dead band), damping (Euler) and friction loss;
    connect, weld (between bodies) and joint equality constraints, active as in the model (eq_active0); motor,
    position, velocity and general actuators with a joint transmission, a fixed gain and no or an affine bias;
    contacts of the geom-type pairs of ``kernels/collision.COLLIDERS``; the disable flags that ``put_model``
    reads. Sensors are ignored (wmimic computes no ``sensordata``); they do not change the dynamics. Refused here:
    the implicit and RK4 integrators, fluid forces, noslip, enable flags other than :data:`_ENABLE_IGNORED`, tendons
    wrapping around a sphere or cylinder, a tendon's armature, and its damping under implicitfast, other equality
    constraints, gravity compensation, contact adhesion, flex objects and plugins.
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
    # MuJoCo 4.1 on: how a pair mixes its geoms' solref, solimp and friction, an option
    if getattr(opt, "solmix", 0) != 0:
        problems.append(f"option solmix=\"{mujoco.mjtSolMix(opt.solmix).name[9:].lower()}\": not simulated "
                        "(expected average)")
    if getattr(opt, "fricmix", 0) != 0:
        problems.append(f"option fricmix=\"{mujoco.mjtFricMix(opt.fricmix).name[10:].lower()}\": not simulated "
                        "(expected max)")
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


def _check_actuators(mjm: mujoco.MjModel):
    """Refuses an actuator wmimic does not simulate: anything but a joint transmission (not on a free joint), no
    activation dynamics, a fixed gain and no or an affine bias (MuJoCo's motor, position and velocity actuators)."""
    for a in range(mjm.nu):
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

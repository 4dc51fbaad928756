"""DeepMimic's PD control: per-joint pose targets turned into motor torques every physics substep.

An action holds, for every joint but free ones and in joint order, a rotation vector (3 numbers, axis times
angle [rad]) for a ball joint, the target rotation relative to the parent, and an angle [rad] (or offset [m]) for a
hinge (slide). The torque is ``kp (target - q)`` per dof, clamped to the motor's ctrlrange (the character's torque
limits), written to the dof's motor ``ctrl``; ``kd`` is the joints' MJCF ``damping``, which the Euler integrator
(wmimic's and MuJoCo's alike) treats implicitly. A MuJoCo replay therefore applies the same forces by calling
:func:`mujoco_pd_ctrl` (the same kernel) before each ``mj_step`` with the same MJCF.

Substep. The humanoid steps at 600 Hz (its MJCF timestep, 20 substeps per 30 Hz control step). Implicit damping is
unconditionally stable, so the bound comes from the explicit stiffness: semi-implicit Euler on ``I qdd = -kp q``
is stable for ``dt sqrt(kp / I) < 2``; the stiffest joint relative to its inertia is the ankle (kp 400 on a 1 kg
foot, about 0.005 kg m^2 about the ankle), ``sqrt(kp / I) dt`` about 0.47 at 600 Hz. DeepMimic's explicit damping
(kd 40 on the same foot, ``kd dt / I`` about 13 at 600 Hz) would need about 20 kHz, which is why it, and we, treat
damping implicitly.
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from wmimic.forward import step
from wmimic.kernels import dynamics as _dyn
from wmimic.kernels.math import JointType
from wmimic.mjcf import element_name
from wmimic.types import Data, Model, farray, iarray


def pd_control(m: Model, d: Data, action: wp.array):
    """Writes the PD torques for the targets ``action`` (nworld, nact) into the motors' ``ctrl``, and the targets
    themselves into the ``ctrl`` of servos (position actuators, which apply their own gains).

    Raises:
      ValueError: when the model has a targeted dof without a motor (``m.pd_missing``) or the action has the
        wrong shape.
    """
    if m.pd_missing:
        raise ValueError(f"PD control needs one motor per dof: {m.pd_missing}")
    if tuple(action.shape) != (d.nworld, m.nact):
        raise ValueError(f"action: shape {tuple(action.shape)}, expected (nworld, nact) = ({d.nworld}, {m.nact})")
    _launch_pd(m, d.nworld, d.qpos, action, d.ctrl)


def _launch_pd(m: Model, nworld: int, qpos: wp.array, action: wp.array, ctrl: wp.array):
    wp.launch(_dyn.pd_control, dim=(nworld, m.njnt),
              inputs=[m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, m.jnt_bodyid, m.jnt_actadr, m.dof_motor, m.dof_servo,
                      m.body_kp, m.actuator_ctrlrange, qpos, action],
              outputs=[ctrl], device=m.device)


def control_step(m: Model, d: Data, action: wp.array, nsubstep: int):
    """One control step: ``nsubstep`` times PD control then :func:`wmimic.step`, in place.

    It launches kernels only (no allocation, no host synchronization), so on CUDA it can be captured in a graph
    with ``wp.ScopedCapture`` and replayed with ``wp.capture_launch``.
    """
    for _ in range(nsubstep):
        pd_control(m, d, action)
        step(m, d)


def mujoco_pd_ctrl(m: Model, qpos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """The ``ctrl`` (nu,) that :func:`pd_control` writes for one state ``qpos`` (nq,) and targets ``action``
    (nact,), by the same kernel and so in float32: a MuJoCo replay of a wmimic policy sets it before each
    ``mj_step``."""
    qpos = wp.array(np.asarray(qpos, dtype=np.float32).reshape(1, m.nq), dtype=float, device=m.device)
    action = wp.array(np.asarray(action, dtype=np.float32).reshape(1, m.nact), dtype=float, device=m.device)
    ctrl = wp.zeros((1, m.nu), dtype=float, device=m.device)
    _launch_pd(m, 1, qpos, action, ctrl)
    return ctrl.numpy()[0].astype(np.float64)


def actuator_layout(mjm: mujoco.MjModel, device: str) -> dict:
    """The Model's actuator and PD control fields (``actuator_*``, ``dof_actfrc*``, ``jnt_actadr``, ``dof_motor``,
    ``dof_servo``, ``nact``, ``pd_missing``) on ``device``; the model's actuators are checked by
    :func:`wmimic.support.check_model`."""
    nu = mjm.nu
    affine = np.asarray(mjm.actuator_biastype) == int(mujoco.mjtBias.mjBIAS_AFFINE)
    jnt_actadr, nact, dof_motor, dof_servo, pd_missing = _pd_layout(mjm)
    # MuJoCo clamps the total actuator force of hinges and slides (one dof each) only
    scalar = np.isin(mjm.jnt_type, (int(JointType.HINGE), int(JointType.SLIDE)))
    dof_actfrclimited = (scalar & (np.asarray(mjm.jnt_actfrclimited) != 0))[np.asarray(mjm.dof_jntid)]
    return {
        "nact": nact,
        "actuator_trnid": iarray(np.asarray(mjm.actuator_trnid[:, 0]).reshape(nu), device),
        "actuator_gear": farray(np.asarray(mjm.actuator_gear[:, :3]).reshape(nu, 3), device, wp.vec3),
        "actuator_gain": farray(np.asarray(mjm.actuator_gainprm[:, 0]).reshape(nu), device),
        "actuator_bias": farray((np.asarray(mjm.actuator_biasprm[:, :3]) * affine[:, None]).reshape(nu, 3), device,
                                wp.vec3),
        "actuator_ctrlrange": farray(np.asarray(mjm.actuator_ctrlrange).reshape(nu, 2), device, wp.vec2),
        "actuator_forcerange": farray(np.asarray(mjm.actuator_forcerange).reshape(nu, 2), device, wp.vec2),
        "actuator_ctrllimited": iarray(np.asarray(mjm.actuator_ctrllimited).reshape(nu), device),
        "actuator_forcelimited": iarray(np.asarray(mjm.actuator_forcelimited).reshape(nu), device),
        "actfrclimited": bool(dof_actfrclimited.any()),
        "dof_actfrclimited": iarray(dof_actfrclimited, device),
        "dof_actfrcrange": farray(np.asarray(mjm.jnt_actfrcrange)[np.asarray(mjm.dof_jntid)], device, wp.vec2),
        "jnt_actadr": iarray(jnt_actadr, device),
        "dof_motor": iarray(dof_motor, device),
        "dof_servo": iarray(dof_servo, device),
        "pd_missing": pd_missing,
    }


def _pd_layout(mjm: mujoco.MjModel) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, str]:
    """The PD action layout and the actuator that PD control drives for each dof.

    Every joint but free ones takes targets, in joint order: three numbers (a rotation vector) for a ball joint,
    one for a hinge or slide. A dof is driven by one of:

    - a *motor*: an actuator on its joint with fixed gain 1, no bias and a gear that is the unit vector of the dof;
      wmimic computes the torque kp (target - q) with the body's kp (:func:`wmimic.character.character_data`) and
      writes it to the motor's ``ctrl``;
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

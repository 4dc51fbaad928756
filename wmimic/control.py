"""DeepMimic's PD control: per-joint pose targets turned into motor torques every physics substep.

An action holds, for every joint but free ones and in joint order, a rotation vector (3 numbers, axis times
angle [rad]) for a ball joint, the target rotation relative to the parent, and an angle [rad] (or offset [m]) for a
hinge (slide). The torque is ``kp (target - q)`` per dof, clamped to the motor's ctrlrange (the character's torque
limits), written to the dof's motor ``ctrl``; ``kd`` is the joints' MJCF ``damping``, which the Euler integrator
(wmimic's and MuJoCo's alike) treats implicitly. A MuJoCo replay therefore applies the same forces by calling
:func:`mujoco_pd_ctrl` before each ``mj_step`` with the same MJCF.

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
from wmimic.types import Data, Model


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
    wp.launch(_dyn.pd_control, dim=(d.nworld, m.njnt),
              inputs=[m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, m.jnt_bodyid, m.jnt_actadr, m.dof_motor, m.dof_servo,
                      m.body_kp, m.actuator_ctrlrange, d.qpos, action],
              outputs=[d.ctrl], device=m.device)


def control_step(m: Model, d: Data, action: wp.array, nsubstep: int):
    """One control step: ``nsubstep`` times PD control then :func:`wmimic.step`, in place.

    It launches kernels only (no allocation, no host synchronization), so on CUDA it can be captured in a graph
    with ``wp.ScopedCapture`` and replayed with ``wp.capture_launch``.
    """
    for _ in range(nsubstep):
        pd_control(m, d, action)
        step(m, d)


def mujoco_pd_ctrl(m: Model, qpos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """The ``ctrl`` that :func:`pd_control` writes, computed with numpy for one MuJoCo state (a MuJoCo replay
    calls it before each ``mj_step``). ``qpos`` (nq,) and ``action`` (nact,) of one world."""
    h = m.host
    ctrl = np.zeros(m.nu)
    for j in range(m.njnt):
        adr = h["jnt_actadr"][j]
        if adr < 0:
            continue
        kp = h["body_kp"][h["jnt_bodyid"][j]]
        qadr, dadr = h["jnt_qposadr"][j], h["jnt_dofadr"][j]
        if h["jnt_type"][j] == int(mujoco.mjtJoint.mjJNT_BALL):
            q = qpos[qadr:qadr + 4] / np.linalg.norm(qpos[qadr:qadr + 4])
            target = np.zeros(4)
            rotvec = np.asarray(action[adr:adr + 3], dtype=np.float64)
            angle = np.linalg.norm(rotvec)
            mujoco.mju_axisAngle2Quat(target, rotvec / angle if angle > 0 else np.array([1.0, 0, 0]), angle)
            err = np.zeros(3)
            mujoco.mju_subQuat(err, target, q)
            torque = kp * err
            motors = h["dof_motor"][dadr:dadr + 3]
        elif h["dof_servo"][dadr]:
            ctrl[h["dof_motor"][dadr]] = action[adr]  # a position actuator: its ctrl is the target
            continue
        else:
            torque = np.array([kp * (action[adr] - qpos[qadr])])
            motors = h["dof_motor"][dadr:dadr + 1]
        r = h["actuator_ctrlrange"][motors]
        ctrl[motors] = np.clip(torque, r[:, 0], r[:, 1])
    return ctrl

"""DeepMimic PD control: the kernel against a computation from MuJoCo's own model fields, a PD-controlled trajectory
against a MuJoCo replay, and 10 s of free fall tracking a fixed pose."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, MODELS, random_qpos, reference_pd_ctrl

import wmimic

NOCONSTRAINT = mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT


def _humanoid(nworld, seed, scale=0.5):
    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    mjm.opt.disableflags |= NOCONSTRAINT
    m = wmimic.put_model(mjm, device=DEVICE)
    rng = np.random.default_rng(seed)
    qpos = np.stack([random_qpos(mjm, rng, scale) for _ in range(nworld)])
    qvel = rng.normal(size=(nworld, mjm.nv)) * 0.3
    action = rng.normal(size=(nworld, m.nact)) * 0.4
    d = wmimic.make_data(m, nworld)
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    return mjm, m, d, qpos, qvel, action


def test_action_layout():
    mjm, m, _, _, _, _ = _humanoid(1, 0)
    assert m.nact == 28 and m.pd_missing == ""
    # kd is the joints' damping, so that Euler integrates it implicitly
    kd = mjm.body_user[mjm.dof_bodyid, 1]
    np.testing.assert_array_equal(mjm.dof_damping[6:], kd[6:])
    assert np.all(kd[6:] > 0)
    # one motor per non-root dof, in dof order for this character
    np.testing.assert_array_equal(m.host["dof_motor"], [-1] * 6 + list(range(28)))


def test_pd_kernel_matches_reference():
    mjm, m, d, qpos, _, action = _humanoid(8, 1, scale=2.0)
    action[0] *= 50  # saturates: torques clamp at the limits
    wmimic.pd_control(m, d, wp.array(action, dtype=float, device=m.device))
    ours = d.ctrl.numpy()
    ref = np.stack([reference_pd_ctrl(mjm, qpos[i], action[i]) for i in range(len(qpos))])
    np.testing.assert_allclose(ours, ref, atol=1e-3, rtol=1e-4)
    replay = np.stack([wmimic.mujoco_pd_ctrl(m, qpos[i], action[i]) for i in range(len(qpos))])
    np.testing.assert_allclose(replay, ref, atol=1e-3, rtol=1e-4)
    assert np.all(np.abs(ours[0]) <= mjm.actuator_ctrlrange[:, 1] + 1e-6)
    assert np.any(np.isclose(np.abs(ours[0]), mjm.actuator_ctrlrange[:, 1])), "the saturated world should clamp"


def test_pd_trajectory_matches_mujoco_replay():
    """60 substeps (0.1 s) under PD control: wmimic's kernel in the loop, MuJoCo with the reference ctrl each step."""
    mjm, m, d, qpos, qvel, action = _humanoid(3, 2)
    act = wp.array(action, dtype=float, device=m.device)
    mjds = []
    for i in range(len(qpos)):
        x = mujoco.MjData(mjm)
        x.qpos[:], x.qvel[:] = qpos[i], qvel[i]
        mjds.append(x)
    for _ in range(3):
        wmimic.control_step(m, d, act, nsubstep=20)
        for i, x in enumerate(mjds):
            for _ in range(20):
                x.ctrl[:] = reference_pd_ctrl(mjm, x.qpos, action[i])
                mujoco.mj_step(mjm, x)
    err = np.abs(d.qpos.numpy() - np.stack([x.qpos for x in mjds])).max()
    assert err < 1e-3, f"qpos differs from the MuJoCo replay by {err:.2e}"


@pytest.mark.slow
def test_free_fall_tracks_constant_pose_for_10_s():
    """No contact: from a random pose and velocity the PD-controlled humanoid reaches a fixed target pose and holds
    it for 10 s of simulated time at its 600 Hz substep, without blowing up."""
    mjm, m, d, _, _, action = _humanoid(2, 3)
    act = wp.array(action, dtype=float, device=m.device)
    steps = round(10.0 / mjm.opt.timestep)
    worst_late = 0.0
    for k in range(steps // 20):
        wmimic.control_step(m, d, act, nsubstep=20)
        if k >= steps // 40:  # second half: after the transient
            worst_late = max(worst_late, _tracking_error(mjm, d.qpos.numpy(), action))
    qpos, qvel = d.qpos.numpy(), d.qvel.numpy()
    assert np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))
    np.testing.assert_allclose(d.time.numpy(), 10.0, rtol=1e-4)
    assert worst_late < 0.01, f"joint tracking error {worst_late:.3f} rad in the last 5 s"
    assert np.abs(qvel[:, 6:]).max() < 0.01, "joints should be at rest on the target"


def _tracking_error(mjm, qpos, action):
    """Largest joint-space distance [rad] between each joint and its target, over worlds and joints (the action
    layout: 3 numbers per ball joint, 1 per hinge, free joints skipped)."""
    worst = 0.0
    for w in range(len(qpos)):
        adr = 0
        for j in range(mjm.njnt):
            if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                continue
            qadr = mjm.jnt_qposadr[j]
            ball = mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL
            if ball:
                target, err = np.zeros(4), np.zeros(3)
                angle = np.linalg.norm(action[w, adr:adr + 3])
                mujoco.mju_axisAngle2Quat(target, action[w, adr:adr + 3] / angle, angle)
                mujoco.mju_subQuat(err, target, qpos[w, qadr:qadr + 4])
                worst = max(worst, float(np.linalg.norm(err)))
            else:
                worst = max(worst, abs(float(action[w, adr] - qpos[w, qadr])))
            adr += 3 if ball else 1
    return worst


def test_pd_needs_motors():
    mjm = mujoco.MjModel.from_xml_path(MODELS["chain"])
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, 1)
    with pytest.raises(ValueError, match="PD control needs one motor per dof: joint '.*' dof 0 has no motor"):
        wmimic.pd_control(m, d, wp.zeros((1, m.nact), dtype=float, device=m.device))
    m = wmimic.put_model(mujoco.MjModel.from_xml_path(MODELS["humanoid"]), device=DEVICE)
    with pytest.raises(ValueError, match=r"action: shape \(1, 5\), expected"):
        wmimic.pd_control(m, wmimic.make_data(m, 1), wp.zeros((1, 5), dtype=float, device=m.device))

"""The imitation environment: RSI, the observation layout, rewards, early termination and timeouts."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import DEVICE

import wmimic
from wmimic.env import EnvConfig, ImitationEnv


def _env(**kw):
    return ImitationEnv(EnvConfig(**{"num_envs": 4, **kw}), device=DEVICE, seed=3)


def test_reset_is_reference_state_initialization():
    env = _env()
    obs = env.reset()
    # the tracking observation (the default): DeepMimic's 227 values, then 2 target frames of 9 nbody values
    assert obs.shape == (4, env.obs_dim) and env.obs_dim == 2 + 15 * 15 + 2 * 9 * 16 and env.action_dim == 28
    assert _env(obs="deepmimic").obs_dim == 2 + 15 * 15
    np.testing.assert_allclose(env.d.qpos.numpy(), env.d_ref.qpos.numpy(), atol=1e-6)
    np.testing.assert_allclose(env.d.qvel.numpy(), env.d_ref.qvel.numpy(), atol=1e-6)
    t = env._clip_time.cpu().numpy()
    assert np.all((t >= 0) & (t < env.motion.duration)) and len(set(np.round(t, 4))) == 4, "uniform clip times"


def test_observation_layout():
    env = _env(obs="deepmimic")
    obs = env.reset().cpu().numpy()
    d = env.d
    xpos, xquat = d.xpos.numpy(), d.xquat.numpy()
    for w in range(4):
        q = xquat[w, 1]
        fwd = np.array([1 - 2 * (q[2] ** 2 + q[3] ** 2), 2 * (q[1] * q[2] + q[0] * q[3])])
        yaw = np.arctan2(fwd[1], fwd[0])
        c, s = np.cos(-yaw), np.sin(-yaw)
        rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        assert abs(obs[w, 0] - env._phase.cpu().numpy()[w]) < 1e-6
        assert abs(obs[w, 1] - xpos[w, 1, 2]) < 1e-6
        for b in (1, 5, 15):
            base = 2 + 15 * (b - 1)
            np.testing.assert_allclose(obs[w, base:base + 3], rot @ (xpos[w, b] - xpos[w, 1]), atol=1e-5)
            mat = np.zeros(9)
            import mujoco

            mujoco.mju_quat2Mat(mat, xquat[w, b])
            mat = rot @ mat.reshape(3, 3)
            np.testing.assert_allclose(obs[w, base + 3:base + 6], mat[:, 0], atol=1e-5)
            np.testing.assert_allclose(obs[w, base + 6:base + 9], mat[:, 2], atol=1e-5)
        # the root's linear velocity is the free joint's (world frame) rotated into the heading frame
        np.testing.assert_allclose(obs[w, 11:14], rot @ env.d.qvel.numpy()[w, :3], atol=1e-4)


def test_step_rewards_and_terms():
    env = _env()
    env.reset()
    obs, reward, done, info = env.step(torch.zeros(4, 28, device=env.torch_device))
    assert obs.shape == (4, env.obs_dim) and reward.shape == (4,) and done.dtype == torch.bool
    assert torch.all((reward >= 0) & (reward <= 1)) and torch.isfinite(obs).all()
    assert set(info["terms"]) == {"pose", "vel", "end_eff", "root", "com", "imitation"}
    torch.testing.assert_close(info["terms"]["imitation"], reward)  # the task none: imitation alone
    np.testing.assert_allclose(env._episode_time.cpu().numpy(), env.dt, rtol=1e-5)
    assert env.nsubstep == 20 and abs(env.dt - 1 / 30) < 1e-9


def test_fall_ends_episode_with_zero_reward():
    env = _env()
    env.reset()
    qpos = env.d.qpos.numpy()
    qpos[1, 2] = 0.15  # root sphere (radius 0.09, 7 cm above the root) into the floor
    env.d.qpos.assign(qpos)
    _, reward, done, info = env.step(torch.zeros(4, 28, device=env.torch_device))
    assert bool(info["fall"][1]) and bool(done[1]) and not bool(info["timeout"][1])
    assert float(reward[1]) == 0.0
    # the fallen world restarted from the reference
    np.testing.assert_allclose(env.d.qpos.numpy()[1], env.d_ref.qpos.numpy()[1], atol=1e-6)
    assert int(info["episode_length"][1]) == 1


def test_timeout_is_not_a_fall():
    env = _env(time_limit=2 / 30)
    env.reset()
    zero = torch.zeros(4, 28, device=env.torch_device)
    _, _, done, info = env.step(zero)
    assert not bool(done.any())
    _, reward, done, info = env.step(zero)
    assert bool(info["timeout"].all()) and not bool(info["fall"].any()) and bool(done.all())
    assert torch.all(reward > 0)
    assert not torch.equal(info["final_obs"], env.obs), "final_obs is the state before the restart"


def test_fall_contacts_are_checked():
    import pytest

    with pytest.raises(ValueError, match="fall_contacts: no bodies \\['hand'\\]"):
        _env(fall_contacts=("hand",))
    assert wmimic.character_path("humanoid")


def test_gymnasium_adapter():
    import pytest

    gym = pytest.importorskip("gymnasium")
    from wmimic.gym import GymVectorEnv

    env = GymVectorEnv(EnvConfig(num_envs=3, time_limit=1 / 30), device=DEVICE)
    obs, info = env.reset(seed=1)
    assert obs.shape == (3, env.env.obs_dim) and env.single_action_space.shape == (28,)
    assert isinstance(env.observation_space, gym.spaces.Box)
    obs, reward, terminated, truncated, info = env.step(np.zeros((3, 28), dtype=np.float32))
    assert reward.shape == (3,) and truncated.all() and not terminated.any()
    assert info["final_obs"].shape == (3, env.env.obs_dim)


def test_mujoco_physics_matches_warp_physics():
    """physics="mujoco" (MuJoCo C substeps, the CPU default) and physics="warp" (wmimic's kernels) give the same
    episode: 10 control steps (200 substeps) under random PD targets from the same RSI states."""
    out = {}
    for physics in ("warp", "mujoco"):
        env = ImitationEnv(EnvConfig(num_envs=6, physics=physics), device="cpu", seed=3)
        assert env.physics == physics
        env.reset()
        gen = torch.Generator().manual_seed(1)
        rewards = []
        for _ in range(10):
            _, reward, done, _ = env.step(0.3 * torch.randn(6, 28, generator=gen))
            assert not bool(done.any())
            rewards.append(reward.numpy().copy())
        out[physics] = np.array(rewards), env.d.qpos.numpy().copy(), env.d.qvel.numpy().copy()
    np.testing.assert_allclose(out["mujoco"][0], out["warp"][0], atol=1e-3)
    np.testing.assert_allclose(out["mujoco"][1], out["warp"][1], atol=1e-3)
    np.testing.assert_allclose(out["mujoco"][2], out["warp"][2], atol=2e-2)
    assert ImitationEnv(EnvConfig(num_envs=1), device="cpu").physics == "mujoco", "the CPU default"


def test_physics_option_errors():
    import pytest

    with pytest.raises(ValueError, match="physics: 'bullet', expected auto, warp or mujoco"):
        _env(physics="bullet")


def _heading_rot(q):
    """The z rotation (3, 3) that removes the heading of the wxyz quaternion ``q`` (numpy, from MuJoCo's matrix)."""
    import mujoco

    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    yaw = np.arctan2(mat[3], mat[0])  # the body's x axis: column 0 of the row-major matrix
    c, s = np.cos(-yaw), np.sin(-yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _mat(q):
    import mujoco

    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, q)
    return mat.reshape(3, 3)


def test_tracking_observation_is_the_next_reference_in_the_heading_frame():
    """The first target frame (1 control step ahead) of the tracking observation, recomputed in numpy from the
    reference pose the environment reaches one step later (posed by MuJoCo's mj_kinematics) and the simulated state
    now: reference root relative to the simulated root and its rotation axes, in the simulated heading frame; body
    positions and axes relative to the reference root, in the reference heading frame."""
    import mujoco

    env = _env(time_limit=100.0)
    obs = env.reset().cpu().numpy()
    xpos, xquat = env.d.xpos.numpy().copy(), env.d.xquat.numpy().copy()
    env.step(torch.zeros(4, 28, device=env.torch_device))  # no world ends in one step
    mjd = mujoco.MjData(env.mjm)
    base = 2 + 15 * 15
    for w in range(4):
        mjd.qpos[:] = env.d_ref.qpos.numpy()[w]
        mujoco.mj_kinematics(env.mjm, mjd)
        h = _heading_rot(xquat[w, 1])
        np.testing.assert_allclose(obs[w, base:base + 3], h @ (mjd.xpos[1] - xpos[w, 1]), atol=1e-4)
        r = h @ _mat(mjd.xquat[1])
        np.testing.assert_allclose(obs[w, base + 3:base + 9], np.concatenate([r[:, 0], r[:, 2]]), atol=1e-4)
        hr = _heading_rot(mjd.xquat[1])
        for b in (2, 8, 15):
            col = base + 9 * b
            np.testing.assert_allclose(obs[w, col:col + 3], hr @ (mjd.xpos[b] - mjd.xpos[1]), atol=1e-4)
            rb = hr @ _mat(mjd.xquat[b])
            np.testing.assert_allclose(obs[w, col + 3:col + 9], np.concatenate([rb[:, 0], rb[:, 2]]), atol=1e-4)


def test_tracking_observation_sees_drift_from_the_clip():
    """Moving the simulated character 1 m to its left (and the reference not) shows in the target's root position:
    the reference root is then 1 m to the character's right, whichever way it faces."""
    env = _env(time_limit=100.0)
    env.reset()
    before = env.obs.cpu().numpy()
    qpos = env.d.qpos.numpy().copy()
    h = _heading_rot(env.d.xquat.numpy()[:, 1][0])
    left = h.T @ np.array([0.0, 1.0, 0.0])  # the character's left in world axes
    qpos[0, :3] += left
    env.load_state_dict({**env.state_dict(), "qpos": qpos})
    after = env.obs.cpu().numpy()
    base = 2 + 15 * 15
    for k in (0, 1):  # both target frames
        col = base + 9 * 16 * k
        np.testing.assert_allclose(after[0, col:col + 3] - before[0, col:col + 3], [0.0, -1.0, 0.0], atol=1e-4)
    np.testing.assert_allclose(after[1:], before[1:], atol=1e-6)


def _clip(tmp_path, loop="wrap", termination=None, seconds=None):
    """The shipped walk saved again with other settings (a clip file of the wmimic format)."""
    import dataclasses

    from wmimic.motion import Termination

    m = wmimic.put_model(wmimic.load_mjcf(wmimic.character_path("humanoid")), device="cpu")
    walk = wmimic.load_motion("walk", m)
    keep = slice(None) if seconds is None else walk.frame_times <= seconds + 1e-9
    clip = dataclasses.replace(walk, qpos=walk.qpos[keep], frame_times=walk.frame_times[keep], loop=loop,
                               termination=termination or Termination(), _device={})
    path = tmp_path / f"clip_{loop}.npz"
    wmimic.save_motion(clip, path)
    return str(path)


def test_clip_termination_settings_round_trip_and_override(tmp_path):
    from wmimic.motion import Termination

    path = _clip(tmp_path, termination=Termination(fall_contacts=("root", "chest", "neck"), root_rot_fail=False))
    env = _env(motion=path)
    assert env.termination == Termination(fall_contacts=("root", "chest", "neck"), root_rot_fail=False)
    names = env.m.body_names
    assert [names[b] for b in np.flatnonzero(env.fall_bodies)] == ["root", "chest", "neck"]
    # the environment's settings override the clip's; no set at all: the character's fall_contact flags
    env = _env(motion=path, fall_contacts=(), root_rot_fail=True)
    assert env.termination == Termination(fall_contacts=(), root_rot_fail=True) and not env.fall_bodies.any()
    env = _env()
    assert sorted(names[b] for b in np.flatnonzero(env.fall_bodies)) == sorted(
        set(names[1:]) - {"right_ankle", "left_ankle"}), "every body but the feet"


def test_deepmimic_skill_table():
    from wmimic.motion import deepmimic_termination

    assert deepmimic_termination("humanoid3d_crawl").fall_contacts == ("root", "chest", "neck")
    cart = deepmimic_termination("humanoid3d_cartwheel")
    assert not cart.root_rot_fail and "right_wrist" not in cart.fall_contacts and "chest" in cart.fall_contacts
    assert deepmimic_termination("humanoid3d_roll").fall_contacts == ()
    assert deepmimic_termination("humanoid3d_getup_faceup").fall_contacts == ()
    assert not deepmimic_termination("humanoid3d_backflip").root_rot_fail
    walk = deepmimic_termination("humanoid3d_walk")
    assert walk.fall_contacts is None and walk.root_rot_fail


def test_contact_falls_follow_the_fall_set():
    """The root pushed into the floor is a fall with the default set, and not with contact falls off."""
    for contacts, expect in ((None, True), ((), False)):
        env = _env(fall_contacts=contacts, root_rot_fail=False)
        env.reset()
        qpos = env.d.qpos.numpy().copy()
        qpos[1, 2] = 0.15
        env.d.qpos.assign(qpos)
        _, _, done, info = env.step(torch.zeros(4, 28, device=env.torch_device))
        assert bool(info["fall"][1]) == expect and bool(done[1]) == expect


def test_root_rotation_failure():
    """A root turned 120 degrees about its forward axis from the reference is a fall when the root-rotation
    failure is on (DeepMimic's threshold is 90 degrees) and not when it is off; 60 degrees is no fall. The other
    worlds are left as they were."""
    import mujoco

    for angle, on, expect in ((120, True, True), (120, False, False), (60, True, False)):
        env = _env(root_rot_fail=on, fall_contacts=(), time_limit=100.0)
        env.reset()
        state = env.state_dict()
        qpos = state["qpos"].copy()
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, np.array([1.0, 0.0, 0.0]), np.deg2rad(angle))
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, qpos[2, 3:7].astype(np.float64), turn)
        qpos[2, 3:7] = out
        qpos[2, 2] += 1.0  # in the air: no contact either way
        env.load_state_dict({**state, "qpos": qpos})
        _, _, done, info = env.step(torch.zeros(4, 28, device=env.torch_device))
        assert bool(info["fall"][2]) == expect, (angle, on)
        assert not bool(info["fall"][[0, 1, 3]].any())


def test_clip_that_does_not_loop_ends_at_its_end(tmp_path):
    """A clip with loop none ends each episode at its end: a terminal state (clip_done), neither a fall nor a
    timeout; two control steps before the end, two steps remain."""
    path = _clip(tmp_path, loop="none", seconds=0.5)
    env = _env(motion=path, time_limit=100.0, fall_contacts=(), root_rot_fail=False)
    dur = env.motion.duration
    env.reset(torch.full((4,), dur - 2 * env.dt + 1e-4))
    zero = torch.zeros(4, 28, device=env.torch_device)
    _, _, done, info = env.step(zero)
    assert not bool(done.any())
    _, _, done, info = env.step(zero)
    assert bool(info["clip_done"].all()) and bool(done.all())
    assert not bool(info["fall"].any()) and not bool(info["timeout"].any())


@pytest.mark.parametrize("extra", [{}, {"motion": "humanoid3d_walk,humanoid3d_run"},
                                   {"motion": "humanoid3d_walk", "terrain": "stairs_up,gaps", "terrain_levels": 3}],
                         ids=["clip", "library", "terrain"])
def test_state_dict_continues_exactly(extra):
    """An environment restored from another's state_dict steps identically (same observations, rewards and
    restarts), including the random restarts after timeouts: of one clip, of a library (clip draws and their
    counts) and over terrain (levels and tiles)."""
    a, b = _env(time_limit=3 / 30, **extra), _env(time_limit=3 / 30, **extra)
    a.reset()
    b.reset()
    if "terrain" in extra:  # the restarts draw tiles: the state must carry them
        b._level.fill_(2)
        b._offset.fill_(0.0)
    gen = torch.Generator().manual_seed(0)
    for _ in range(2):
        a.step(0.1 * torch.randn(4, 28, generator=gen))
    b.load_state_dict(a.state_dict())
    torch.testing.assert_close(a.obs, b.obs, rtol=0, atol=0)
    for _ in range(4):
        act = 0.1 * torch.randn(4, 28, generator=gen)
        oa, ra, da, _ = a.step(act)
        ob, rb, db, _ = b.step(act)
        torch.testing.assert_close(oa, ob, rtol=0, atol=0)
        torch.testing.assert_close(ra, rb, rtol=0, atol=0)
        assert torch.equal(da, db)

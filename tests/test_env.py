"""The imitation environment: RSI, the observation layout, rewards, early termination and timeouts."""

from __future__ import annotations

import numpy as np
import torch
from conftest import DEVICE

import wmimic
from wmimic.env import EnvConfig, ImitationEnv


def _env(**kw):
    return ImitationEnv(EnvConfig(**{"num_envs": 4, **kw}), device=DEVICE, seed=3)


def test_reset_is_reference_state_initialization():
    env = _env()
    obs = env.reset()
    assert obs.shape == (4, env.obs_dim) and env.obs_dim == 2 + 15 * 15 and env.action_dim == 28
    np.testing.assert_allclose(env.d.qpos.numpy(), env.d_ref.qpos.numpy(), atol=1e-6)
    np.testing.assert_allclose(env.d.qvel.numpy(), env.d_ref.qvel.numpy(), atol=1e-6)
    t = env._clip_time.cpu().numpy()
    assert np.all((t >= 0) & (t < env.motion.duration)) and len(set(np.round(t, 4))) == 4, "uniform clip times"


def test_observation_layout():
    env = _env()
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
    assert set(info["terms"]) == {"pose", "vel", "end_eff", "root", "com"}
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
    assert not torch.equal(info["final_obs"], env._obs), "final_obs is the state before the restart"


def test_allowed_contacts_are_checked():
    import pytest

    with pytest.raises(ValueError, match="allowed_contacts: no bodies \\['hand'\\]"):
        _env(allowed_contacts=("hand",))
    assert wmimic.character_path("humanoid")


def test_gymnasium_adapter():
    import pytest

    gym = pytest.importorskip("gymnasium")
    from wmimic.gym import GymVectorEnv

    env = GymVectorEnv(EnvConfig(num_envs=3, time_limit=1 / 30), device=DEVICE)
    obs, info = env.reset(seed=1)
    assert obs.shape == (3, 227) and env.single_action_space.shape == (28,)
    assert isinstance(env.observation_space, gym.spaces.Box)
    obs, reward, terminated, truncated, info = env.step(np.zeros((3, 28), dtype=np.float32))
    assert reward.shape == (3,) and truncated.all() and not terminated.any()
    assert info["final_obs"].shape == (3, 227)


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

"""Learning shown on the CPU: a short PPO run on the shipped walking clip beats the untrained policy clearly."""

from __future__ import annotations

import shutil

import pytest

from wmimic.env import EnvConfig
from wmimic.ppo import PPOConfig
from wmimic.config import TrainConfig
from wmimic.evaluation import evaluate
from wmimic.train import train


@pytest.mark.slow
def test_training_raises_the_imitation_reward(tmp_path):
    """About half a minute on 2 cores: 30 iterations of 1024 samples (64 worlds, MuJoCo C substeps, residual targets),
    then the untrained and the trained policy are evaluated deterministically on the same 32 start states, 2 s
    each. Normalized return is the imitation reward per step, 0 after a fall (1 would be perfect tracking)."""
    cfg = TrainConfig(env=EnvConfig(num_envs=64, time_limit=2.0, physics="mujoco", residual=True),
                      ppo=PPOConfig.cpu(), iterations=30, device="cpu",
                      out=str(tmp_path), seed=0)
    train(cfg, progress=False, max_iterations=0)  # the untrained policy's checkpoint
    shutil.copy(tmp_path / "last.pt", tmp_path / "untrained.pt")
    metrics = train(cfg, resume=True, progress=False)
    assert metrics["iteration"] == 30
    before = evaluate(tmp_path / "untrained.pt", episodes=32, seconds=2.0)
    after = evaluate(tmp_path / "last.pt", episodes=32, seconds=2.0)
    gain = after["normalized_return"] - before["normalized_return"]
    assert gain > 0.08 and after["body_pos_err"] < before["body_pos_err"], (
        f"normalized return {before['normalized_return']:.3f} -> {after['normalized_return']:.3f}, body error "
        f"{before['body_pos_err']:.3f} -> {after['body_pos_err']:.3f} m")

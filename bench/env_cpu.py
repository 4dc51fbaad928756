"""The imitation environment on the CPU: environment steps/s with each physics, and what a short PPO run learns
with residual and with absolute PD targets.

    python bench/env_cpu.py [--worlds 64] [--steps 30] [--iterations 60] [--no-record]

Speed: ``ImitationEnv.step`` on the shipped walk with random PD-target actions (std 0.3), physics ``mujoco``
(MuJoCo C substeps on all cores) and ``warp`` (wmimic's kernels on Warp's CPU device, a tenth of the steps).
Learning: the setup of tests/test_learning.py (64 worlds, 16 steps per iteration, 256-128 networks, 2 s episodes,
seed 0) for each target mode; the untrained and the trained policy are evaluated deterministically on the same
32 start states, 2 s each. The run is appended to bench/RESULTS.md with the machine and versions.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

import torch
import warp as wp

from step import record
from wmimic.env import EnvConfig, ImitationEnv
from wmimic.ppo import PPOConfig
from wmimic.config import TrainConfig
from wmimic.evaluation import evaluate
from wmimic.train import train


def _env_rate(physics: str, nworld: int, nstep: int) -> float:
    env = ImitationEnv(EnvConfig(num_envs=nworld, physics=physics), device="cpu", seed=0)
    env.reset()
    gen = torch.Generator().manual_seed(0)
    actions = [0.3 * torch.randn(nworld, env.action_dim, generator=gen) for _ in range(nstep + 1)]
    env.step(actions[0])  # loads the kernels
    t = time.perf_counter()
    for a in actions[1:]:
        env.step(a)
    return nworld * nstep / (time.perf_counter() - t)


def _learn(residual: bool, iterations: int, out: str) -> tuple[dict, dict]:
    cfg = TrainConfig(env=EnvConfig(num_envs=64, time_limit=2.0, physics="mujoco", residual=residual),
                      ppo=PPOConfig.cpu(), iterations=iterations, device="cpu", out=out,
                      seed=0)
    train(cfg, progress=False, max_iterations=0)
    shutil.copy(os.path.join(out, "last.pt"), os.path.join(out, "untrained.pt"))
    train(cfg, resume=True, progress=False)
    return (evaluate(os.path.join(out, "untrained.pt"), episodes=32, seconds=2.0),
            evaluate(os.path.join(out, "last.pt"), episodes=32, seconds=2.0))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--worlds", type=int, default=64)
    p.add_argument("--steps", type=int, default=30, help="environment steps timed (warp physics: a tenth)")
    p.add_argument("--iterations", type=int, default=60, help="PPO iterations per target mode (0: no learning)")
    p.add_argument("--no-record", action="store_true", help="do not append to bench/RESULTS.md")
    args = p.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    fast = _env_rate("mujoco", args.worlds, args.steps)
    slow = _env_rate("warp", args.worlds, max(2, args.steps // 10))
    table = (f"| physics | env steps/s at {args.worlds} worlds |\n|---|---:|\n"
             f"| mujoco | {fast:,.0f} |\n| warp | {slow:,.0f} |\n")
    if args.iterations:
        table += ("\n| targets | untrained normalized return | trained | untrained body error [m] | trained |\n"
                  "|---|---:|---:|---:|---:|\n")
        for residual in (True, False):
            with tempfile.TemporaryDirectory() as out:
                before, after = _learn(residual, args.iterations, out)
            table += (f"| {'residual' if residual else 'absolute'} | {before['normalized_return']:.3f} | "
                      f"{after['normalized_return']:.3f} | {before['body_pos_err']:.3f} | "
                      f"{after['body_pos_err']:.3f} |\n")
    print(table)
    if not args.no_record:
        record("environment on the CPU", "none used", "bench/env_cpu.py", argv,
               f"learning: {args.iterations} iterations of 1024 samples per target mode", table,
               versions=(f"torch {torch.__version__}",))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

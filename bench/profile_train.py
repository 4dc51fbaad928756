"""Where a PPO iteration's time goes in ``wmimic train``, and what a few changes to the training loop buy.

    python bench/profile_train.py [--motion walk] [--num-envs 4096] [--iterations 6] [--device cuda]
                                  [--variants default,high,envs8192] [--no-record]

Part 1, the split. A Runner with the ``wmimic train`` defaults for the device (evaluations off) runs ``--warmup``
iterations, then ``--iterations`` more with every stage of the loop (:data:`STAGES`) wrapped: the device is
synchronized before and after each stage, and the stage's time is split into *host* (from the call to its return)
and *wait* (the synchronization after it: device work the host had queued and not waited for). The iteration's time
without the wrappers, on the same Runner, is printed beside it: the gap is what asynchronous launches hide.

Part 2, the variants (``--variants``, :func:`_config`): each builds a fresh Runner with one change and times
``--iterations`` unprofiled iterations after ``--warmup``; environment steps per second relative to ``default``.
Samples per second alone: whether a change keeps learning per sample is a training run's question (bench/RESULTS.md).
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import statistics
import sys
import tempfile
import time

import torch
import warp as wp

import wmimic.env as env_mod
from step import record
from wmimic.config import TrainConfig
from wmimic.env import EnvConfig
from wmimic.ppo import PPOConfig
from wmimic.train import Runner

STAGES = ("physics", "reference", "reward", "observation", "restart", "env other", "policy", "storage", "ppo update",
          "normalizer", "checkpoint", "unaccounted")
"""The rows of part 1. Nested stages count in their own row only (a stage's time excludes the stages it calls).

- ``physics``: the substeps (PD control and wmimic.step, one CUDA graph per control step on CUDA);
- ``reference``: the clip's reference states at the new clip times (reference motion, the task's adjustment and
  forward kinematics of the reference and the target frames);
- ``reward``: the imitation reward kernels (with forward kinematics, centre of mass and velocities of the state);
- ``observation``: the observation kernels;
- ``restart``: the resets of finished worlds (RSI), beside the reference they recompute;
- ``env other``: the rest of the environment step (PD targets, termination, torch bookkeeping);
- ``policy``: the policy and value networks in the rollout (the action and the values of obs and final obs);
- ``storage``: recording each step and the GAE returns;
- ``ppo update``: the clipped-surrogate epochs (its per-minibatch statistics are read back to the host);
- ``normalizer``: the observation normalizer's update;
- ``checkpoint``: writing ``last.pt`` (every iteration, atomically);
- ``unaccounted``: the iteration's time not in any stage (the loop's own code and the wrappers).
"""


def _config(args, out: str, variant: str = "default") -> TrainConfig:
    """Returns the run's configuration with ``variant``'s change: ``default`` (none); ``high`` (the networks' float32
    matmuls on TF32 tensor cores, ``--matmul-precision high``); ``envs8192`` (twice the worlds); ``epochs3`` (3 PPO
    epochs instead of 5); ``minibatch2`` (2 minibatches per epoch instead of 4); ``steps16`` (16 control steps per
    iteration instead of 32)."""
    cuda = args.device.startswith("cuda")
    env = EnvConfig(motion=args.motion, num_envs=args.num_envs)
    ppo = PPOConfig() if cuda else PPOConfig.cpu()
    cfg = TrainConfig(env=env, ppo=ppo, iterations=10 ** 6, device=args.device, out=out, eval_every=0)
    changes = {
        "default": {},
        "high": {"matmul_precision": "high"},
        "envs8192": {"env": dataclasses.replace(env, num_envs=2 * args.num_envs)},
        "epochs3": {"ppo": dataclasses.replace(ppo, num_epochs=3)},
        "minibatch2": {"ppo": dataclasses.replace(ppo, num_minibatches=2)},
        "steps16": {"ppo": dataclasses.replace(ppo, num_steps=16)},
    }
    if variant not in changes:
        raise SystemExit(f"--variants: unknown variant {variant!r}; known: {', '.join(changes)}")
    return dataclasses.replace(cfg, **changes[variant])


class _Profiler:
    """Wraps callables so that each call synchronizes the device and adds its host and wait time to its stage,
    excluding the time of the wrapped calls inside it."""

    def __init__(self, device: str):
        self.device = device
        self.host = collections.defaultdict(float)
        self.wait = collections.defaultdict(float)
        self._stack: list[list[float]] = []  # per open stage: time of nested stages so far

    def _sync(self):
        wp.synchronize_device(self.device)
        if self.device.startswith("cuda"):
            torch.cuda.synchronize()

    def wrap(self, stage: str, fn):
        """Returns ``fn`` wrapped so that its calls count toward ``stage``."""
        def wrapped(*a, **k):
            self._sync()
            self._stack.append([0.0])
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                t1 = time.perf_counter()
                self._sync()
                t2 = time.perf_counter()
                nested = self._stack.pop()[0]
                self.host[stage] += t1 - t0 - nested
                self.wait[stage] += t2 - t1
                if self._stack:
                    self._stack[-1][0] += t2 - t0
        return wrapped

    @contextlib.contextmanager
    def patched(self, runner: Runner):
        """The wrappers on ``runner``'s environment, model, storage and PPO, for the duration of the block."""
        env, model, storage, ppo = runner.env, runner.model, runner.storage, runner.ppo
        saved = []

        def patch(obj, name, stage):
            saved.append((obj, name, obj.__dict__.get(name, None), name in obj.__dict__))
            setattr(obj, name, self.wrap(stage, getattr(obj, name)))

        patch(env, "_substeps", "physics")
        patch(env, "_set_clip_time", "reference")
        patch(env, "_observe", "observation")
        patch(env, "_restart", "restart")
        patch(env, "step", "env other")
        patch(model, "act", "policy")
        patch(model, "value", "policy")
        patch(storage, "add", "storage")
        patch(storage, "compute_returns", "storage")
        patch(ppo, "update", "ppo update")
        patch(model.normalizer, "update", "normalizer")
        patch(runner, "save", "checkpoint")
        reward = env_mod.imitation_reward
        env_mod.imitation_reward = self.wrap("reward", reward)
        try:
            yield
        finally:
            env_mod.imitation_reward = reward
            for obj, name, old, had in reversed(saved):
                if had:
                    setattr(obj, name, old)
                else:
                    delattr(obj, name)


def _iteration_times(runner: Runner, n: int) -> list[float]:
    """Wall-clock seconds of each of ``n`` iterations of the unmodified loop (synchronized at each end)."""
    times = []
    for _ in range(n):
        t = time.perf_counter()
        runner.learn(progress=False, max_iterations=1)
        wp.synchronize_device(runner.env.device)
        times.append(time.perf_counter() - t)
    return times


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--motion", default="walk", help="clip (a shipped name or a path)")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--iterations", type=int, default=6, help="timed iterations (profiled ones, and per variant)")
    p.add_argument("--warmup", type=int, default=2, help="untimed iterations first (compilation, graph capture)")
    p.add_argument("--device", default="cuda")
    p.add_argument("--variants", default="default,high,envs8192,epochs3,minibatch2",
                   help="comma-separated variants to time (part 2), empty for none")
    p.add_argument("--no-record", action="store_true", help="do not append to bench/RESULTS.md")
    args = p.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    device_name = wp.get_device(args.device).name
    with tempfile.TemporaryDirectory() as tmp:
        runner = Runner(_config(args, tmp + "/profile"))
        batch = runner.storage.num_steps * runner.env.num_envs
        _iteration_times(runner, args.warmup)
        plain = statistics.median(_iteration_times(runner, args.iterations))
        prof = _Profiler(args.device)
        t = time.perf_counter()
        with prof.patched(runner):
            for _ in range(args.iterations):
                runner.learn(progress=False, max_iterations=1)
        whole = (time.perf_counter() - t) / args.iterations
        k = args.iterations
        host = {s: prof.host[s] / k for s in STAGES}
        wait = {s: prof.wait[s] / k for s in STAGES}
        host["unaccounted"] = whole - sum(host.values()) - sum(wait.values())
        lines = ["| stage | host ms | wait ms | total ms | share |", "|---|---:|---:|---:|---:|"]
        for s in STAGES:
            tot = host[s] + wait[s]
            lines.append(f"| {s} | {1e3 * host[s]:.1f} | {1e3 * wait[s]:.1f} | {1e3 * tot:.1f} | "
                         f"{100 * tot / whole:.1f}% |")
        lines.append(f"| **iteration, profiled** | | | {1e3 * whole:.1f} | 100% |")
        lines.append(f"| **iteration, as trained (no wrappers)** | | | {1e3 * plain:.1f} | "
                     f"{batch / plain:,.0f} env steps/s |")
        split = "\n".join(lines) + "\n"
        print(split, flush=True)
        del runner
        rows = []
        base = None
        for v in [v for v in args.variants.split(",") if v]:
            r = Runner(_config(args, f"{tmp}/{v}", v))
            n = r.storage.num_steps * r.env.num_envs
            _iteration_times(r, args.warmup)
            rate = n / statistics.median(_iteration_times(r, args.iterations))
            base = rate if v == "default" else base
            rows.append((v, n, rate))
            print(f"variant {v}: {n:,} samples per iteration, {rate:,.0f} env steps/s", flush=True)
            del r
            torch.cuda.empty_cache() if args.device.startswith("cuda") else None
    table = ""
    if rows:
        table = ("\n| variant | samples per iteration | env steps/s | against default |\n|---|---:|---:|---:|\n"
                 + "".join(f"| {v} | {n:,} | {rate:,.0f} | {'-' if base is None else f'{rate / base:.2f}'} |\n"
                           for v, n, rate in rows))
        print(table)
    if not args.no_record:
        record(f"training profile, `{args.motion}`", device_name, "bench/profile_train.py", argv,
               f"{args.num_envs} worlds, the `wmimic train` defaults for the device, evaluations off; {args.warmup} "
               f"warm-up iterations, then {args.iterations} timed (medians for the variants)",
               split + table, versions=(f"torch {torch.__version__}",))
    return 0


if __name__ == "__main__":
    sys.exit(main())

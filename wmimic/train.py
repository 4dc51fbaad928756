"""Training (``wmimic train``): the runner that owns the PPO loop over the imitation environment, its logs, its
evaluations and its checkpoints, with exact resumption.

The pieces, as rsl_rl splits them: :class:`wmimic.storage.RolloutStorage` (one iteration's transitions and the
GAE returns), :class:`wmimic.ppo.PPO` (the update and its adaptive learning rate), :class:`Runner` (the loop, the
run directory and the columns of ``metrics.csv``), :mod:`wmimic.checkpoint` (files) and :mod:`wmimic.evaluation`
(the evaluations).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import pathlib
import signal
import sys
import threading
import time

import numpy as np
import torch

from wmimic.checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    KIND_RUN,
    TrainingError,
    atomic_save,
    check_compatible,
    load_checkpoint,
    read_data,
)
from wmimic.config import TrainConfig
from wmimic.env import ImitationEnv
from wmimic.evaluation import run_episodes
from wmimic.motion import clip_hashes
from wmimic.ppo import PPO, ActorCritic, explained_variance
from wmimic.reward import REWARD_TERMS
from wmimic.storage import RolloutStorage

EVAL_COLUMNS = ("normalized_return", "fall_rate", "episode_length_s", "body_pos_err_heading", "body_pos_err_world",
                "root_pos_err")
"""The evaluation metrics logged as ``eval_<name>``, with the task's (its METRICS); ``best.pt`` is the best
``eval_normalized_return``."""
EVAL_SEED = 7919
"""Seed of the evaluation worlds' restarts (which the metrics do not count)."""

__all__ = ["EVAL_COLUMNS", "Runner", "TrainConfig", "TrainingError", "train"]


class _Logger:
    """CSV and TensorBoard, written by the training loop (rank 0 in distributed runs)."""

    def __init__(self, out: pathlib.Path, resume_at: int, extra: tuple[str, ...] = ()):
        """``resume_at``: the iteration a resumed run continues from (0 for a new run): rows of ``metrics.csv``
        after it (iterations logged after the checkpoint, before a hard stop) are dropped, since the run does them
        again."""
        self.extra = extra
        """Columns that only some rows have (the header is fixed by the first row written)."""
        self.csv_path = out / "metrics.csv"
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as e:  # tensorboard is a dependency; a bare environment may still lack it
            print(f"wmimic train: warning: no TensorBoard logs ({e}); metrics.csv is still written")
            self.writer = None
        else:
            self.writer = SummaryWriter(str(out / "tb"))
        self.header = None
        if resume_at > 0 and self.csv_path.is_file():
            with open(self.csv_path, newline="") as f:
                rows = list(csv.reader(f))
            self.header = rows[0] if rows else None
            if self.header and "iteration" in self.header:
                col = self.header.index("iteration")
                kept = [r for r in rows[1:] if r and int(r[col]) <= resume_at]
                if len(kept) < len(rows) - 1:
                    tmp = self.csv_path.with_name(f".{self.csv_path.name}.tmp")
                    with open(tmp, "w", newline="") as f:
                        csv.writer(f).writerows([self.header, *kept])
                    os.replace(tmp, self.csv_path)

    def log(self, row: dict):
        if self.header is None:
            self.header = list(row) + [k for k in self.extra if k not in row]
            with open(self.csv_path, "w", newline="") as f:
                csv.writer(f).writerow(self.header)
        with open(self.csv_path, "a", newline="") as f:
            csv.writer(f).writerow([row.get(k, "") for k in self.header])
        if self.writer is None:
            return
        for k, v in row.items():
            if k != "iteration" and isinstance(v, (int, float)):
                self.writer.add_scalar(k, v, row["iteration"])
        self.writer.flush()

    def close(self):
        if self.writer is not None:
            self.writer.close()


def _nan_check(iteration: int, name: str, x: torch.Tensor, world_axis: int | None = None):
    """Raises TrainingError naming the iteration (and the world, the index along ``world_axis`` of per-world data)
    of the first non-finite value."""
    bad = ~torch.isfinite(x)
    if bool(bad.any()):
        where = torch.nonzero(bad)[0].tolist()
        world = "" if world_axis is None else f", world {where[world_axis]}"
        raise TrainingError(f"iteration {iteration}: non-finite {name}{world} (index {where})")


class Runner:
    """Owns a training run: the environment, the policy and its PPO algorithm, the rollout storage, the evaluation
    worlds, the logs and the checkpoints. ``distributed`` (wmimic.distributed) merges gradients and normalizer
    statistics across ranks; only rank 0 writes files but each rank's worlds' state, which every rank writes.

    Run directory (``cfg.out``): ``config.json`` (the resolved configuration), ``metrics.csv`` and TensorBoard event
    files (one row / scalar set per iteration), ``last.pt`` (every ``save_every`` iterations and after the last) and
    ``best.pt`` (the best evaluation so far), both written atomically (a temporary file in the same folder, then
    ``os.replace``). ``--resume`` continues exactly from ``last.pt``'s iteration. Ctrl-C lets the running iteration
    finish and its checkpoint be written; a second Ctrl-C stops at once (``last.pt`` keeps the last one written,
    at most ``save_every`` iterations back; ``metrics.csv`` may then hold rows past it, which a resume writes
    again).

    Checkpoint selection: every ``eval_every`` iterations, and after the run's last one, the policy's mean action
    runs ``eval_envs`` episodes of ``eval_seconds`` from fixed start times on a separate batch of worlds
    (wmimic.evaluation); the one with the best normalized return is ``best.pt``. The evaluation draws nothing from
    training's random generators, so a run with evaluations trains exactly as one without, and resumes exactly.

    Columns of ``metrics.csv`` (and TensorBoard scalars), one row per iteration: ``env_steps`` (samples so far),
    ``steps_per_s``, ``wall_s`` (training time so far [s], summed over resumes), ``reward`` and ``reward_<term>``
    (mean per control step; 1 is the most; the imitation terms, ``reward_imitation`` their weighted total and, with
    a task, ``reward_task``), ``episode_length`` [control steps] and ``episode_return`` of the episodes that ended in
    the iteration, ``fall_rate`` (the fraction of worlds that fell at least once during the iteration's rollout),
    ``episode_fall_fraction`` (of the episodes that ended, the fraction that ended in a fall rather than at the time
    limit), the PPO losses, ``kl`` (the analytic KL of the two Gaussians, which drives the adaptive learning rate)
    and ``approx_kl`` (the sampled estimate), both of the updated policy from the rollout's, ``clip_fraction``,
    ``entropy``, ``action_std``, ``lr`` and ``explained_variance`` of the value function; in the rows of an
    evaluation, ``eval_<metric>`` for the metrics of :data:`EVAL_COLUMNS` and the task's (wmimic.tasks; empty
    elsewhere).
    """

    def __init__(self, cfg: TrainConfig, resume: bool = False, distributed=None):
        cfg.validate()
        self.cfg, self.distributed = cfg, distributed
        self.rank = 0 if distributed is None else distributed.rank
        self.rank0 = self.rank == 0
        self.out = out = pathlib.Path(cfg.out)
        torch.manual_seed(cfg.seed + self.rank)
        np.random.seed(cfg.seed + self.rank)
        torch.set_float32_matmul_precision(cfg.matmul_precision)
        device = cfg.device if distributed is None else distributed.device
        self.env = env = ImitationEnv(cfg.env, device=device, seed=cfg.seed + self.rank)
        self.eval_env = None
        if cfg.eval_every > 0:
            eval_cfg = dataclasses.replace(cfg.env, num_envs=cfg.eval_envs, time_limit=cfg.eval_seconds)
            self.eval_env = ImitationEnv(eval_cfg, device=device, seed=EVAL_SEED)
        td = env.torch_device
        self.model = model = ActorCritic(env.obs_dim, env.action_dim, cfg.ppo).to(td)
        if distributed is not None:
            distributed.broadcast_parameters(model)
        self.ppo = PPO(model, cfg.ppo, seed=cfg.seed + 1,
                       after_backward=None if distributed is None else distributed.average_gradients,
                       reduce_mean=None if distributed is None else distributed.mean)
        self.storage = RolloutStorage(cfg.ppo.num_steps, env.num_envs, env.obs_dim, env.action_dim, td)
        self.iteration, self.best, self.env_steps, self.wall = 0, -float("inf"), 0, 0.0
        self.last_eval: dict = {}
        task = type(env.task)
        self.eval_columns = EVAL_COLUMNS + task.METRICS + tuple(f"{k}{s}" for k in task.EVENTS
                                                                for s in ("_rate", "_time_s"))
        """The evaluation's columns in metrics.csv (``eval_<name>``): EVAL_COLUMNS and the task's metrics."""
        self.obs = env.reset()
        if resume:
            self._load(out / "last.pt")
        # the run folder is made once the environment and the policy exist, so a bad setting leaves none; by every
        # rank, since each writes its own env_state.rank<N>.pt there
        out.mkdir(parents=True, exist_ok=True)
        if self.rank0:
            with open(out / "config.json", "w") as f:
                json.dump(cfg.to_dict(), f, indent=2)
        if not resume:
            self.save(out / "last.pt")  # the untrained policy: a checkpoint exists from the start

    def describe(self) -> str:
        """Returns what the run's environment does, in a few lines (the command line prints it)."""
        env = self.env
        names = env.m.body_names[1:]

        def falls_of(term) -> str:
            safe = [b for b in names if b not in term.fall_contacts]
            falls = ("no contact falls" if not term.fall_contacts else
                     f"falls on ground contact of any body but {', '.join(safe)}" if safe else
                     "falls on ground contact of any body")
            return f"{falls}; root-rotation failure {'on' if term.root_rot_fail else 'off'}"

        if len(set(env.terminations)) == 1:
            falls = falls_of(env.termination)
        else:
            falls = "; ".join(f"{c.name}: {falls_of(t)}" for c, t in zip(env.clips.clips, env.terminations))
        ev = (f"best.pt by {self.cfg.eval_envs} evaluation episodes of up to {self.cfg.eval_seconds:g} s every "
              f"{self.cfg.eval_every} iterations" if self.eval_env is not None else "no evaluations, no best.pt")
        blend = "" if env.cfg.task == "none" else \
            f"; reward {env.cfg.imitation_weight:g} imitation + {env.cfg.task_weight:g} task"
        clips = ", ".join(f"{c.name} ({c.duration:.2f} s, loop {c.loop})" for c in env.clips.clips)
        clips = f"clip {clips}" if env.nclip == 1 else f"library of {env.nclip} clips: {clips}"
        return (f"  {clips}; {falls}\n"
                f"  {env.task.describe()}{blend}\n"
                f"  observation {env.cfg.obs} ({env.obs_dim} values); {ev}")

    # -- checkpoints ---------------------------------------------------------------------------------------

    def save(self, path: pathlib.Path):
        """Writes a resumable checkpoint (rank 0; every rank writes its worlds' state beside it)."""
        if self.distributed is not None:
            atomic_save({"env_state": self.env.state_dict(), **self._rng_state(),
                         "iteration": self.iteration}, self.out / f"env_state.rank{self.rank}.pt")
            if not self.rank0:
                return
        env = self.env
        atomic_save({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": KIND_RUN,
                     "model": self.model.state_dict(), "ppo": self.ppo.state_dict(),
                     "rng": self._rng_state(), "iteration": self.iteration, "best": self.best,
                     "eval": self.last_eval, "env_steps": self.env_steps, "wall_s": self.wall,
                     "config": self.cfg.to_dict(), "clips": clip_hashes(env.clips), "obs_dim": env.obs_dim,
                     "action_dim": env.action_dim,
                     "character": env.m.body_names, "env_state": env.state_dict(),
                     "ep_return": self.storage.ep_return.cpu().clone()}, path)

    def _rng_state(self) -> dict:
        """torch's random state: the CPU generator's, and on CUDA the device's, which samples the actions there."""
        td = torch.device(self.env.torch_device)
        state = {"torch": torch.get_rng_state()}
        if td.type == "cuda":
            state["cuda"] = torch.cuda.get_rng_state(td)
        return state

    def _set_rng_state(self, state: dict):
        td = torch.device(self.env.torch_device)
        torch.set_rng_state(state["torch"])
        if td.type == "cuda" and "cuda" in state:
            torch.cuda.set_rng_state(state["cuda"], td)

    def _load(self, path: pathlib.Path):
        ckpt = load_checkpoint(path, resumable=True)
        check_compatible(ckpt, self.env, path, same_clips=True)
        self.model.load_state_dict(ckpt["model"])
        self.ppo.load_state_dict(ckpt["ppo"])
        self._set_rng_state(ckpt["rng"])
        self.iteration, self.best, self.env_steps = ckpt["iteration"], ckpt["best"], ckpt["env_steps"]
        self.wall, self.last_eval = ckpt["wall_s"], ckpt["eval"]
        self.storage.ep_return.copy_(ckpt["ep_return"])
        if self.distributed is None:
            self.env.load_state_dict(ckpt["env_state"])
        else:
            mine = read_data(self.out / f"env_state.rank{self.rank}.pt")
            self.env.load_state_dict(mine["env_state"])
            self._set_rng_state(mine)
        self.obs = self.env.obs

    # -- one iteration -------------------------------------------------------------------------------------

    @torch.no_grad()
    def _rollout(self):
        env, model, storage = self.env, self.model, self.storage
        storage.clear()
        obs = self.obs
        for _ in range(storage.num_steps):
            action, log_prob, value, mean = model.act(obs)
            next_obs, reward, done, info = env.step(action)
            storage.add(obs, action, log_prob, value, mean, reward, done, info, model.value(info["final_obs"]))
            obs = next_obs
        self.obs = obs
        for name in ("obs", "rewards"):  # rollout buffers are (step, world, ...)
            _nan_check(self.iteration, name, getattr(storage, name), world_axis=1)
        storage.compute_returns(model.value(obs), self.cfg.ppo.gamma, self.cfg.ppo.lam)

    def _update(self) -> dict:
        storage, model, dist = self.storage, self.model, self.distributed
        batch = storage.batch(model.log_std.detach().exp().clone())
        value_ev = explained_variance(storage.values.reshape(-1), storage.returns.reshape(-1))
        it = self.iteration
        losses = self.ppo.update(batch, check=lambda name, x: _nan_check(it, name, x))
        # The normalizer moves after the update, so that the update sees the rollout's action distribution.
        if dist is not None:
            dist.merge_normalizer(model.normalizer, storage.obs)
            dist.check_identical(model, it)
        else:
            model.normalizer.update(storage.obs)
        return {**losses, "explained_variance": value_ev}

    def evaluate(self) -> dict:
        """Evaluates the current policy on the evaluation worlds; returns the metrics of
        :func:`wmimic.evaluation.run_episodes`."""
        self.eval_env.seed(EVAL_SEED)
        return run_episodes(self.eval_env, self.model)

    def _select(self, metrics: dict):
        """Evaluates, logs ``eval_*`` into ``metrics`` and writes ``best.pt`` when the policy is the best so far."""
        res = self.evaluate()
        score = res["normalized_return"]
        if self.distributed is not None:  # rank 0's score decides, for every rank alike
            score_t = torch.tensor([score], dtype=torch.float64, device=self.env.torch_device)
            self.distributed.broadcast(score_t)
            score = float(score_t)
        self.last_eval = {"iteration": self.iteration, **{k: res[k] for k in self.eval_columns if k in res}}
        metrics.update({f"eval_{k}": res[k] for k in self.eval_columns if k in res})
        if score > self.best:
            self.best = score
            self.save(self.out / "best.pt")

    # -- the loop ------------------------------------------------------------------------------------------

    def learn(self, progress: bool = True, max_iterations: int | None = None) -> dict:
        """Runs until ``cfg.iterations`` or ``cfg.minutes`` (or ``max_iterations`` more, or Ctrl-C); returns the
        last iteration's metrics (the columns of ``metrics.csv``) with ``run_dir``, ``iteration`` and, after a
        Ctrl-C, ``stopped``."""
        cfg, dist = self.cfg, self.distributed
        logger = _Logger(self.out, self.iteration, extra=tuple(f"eval_{k}" for k in self.eval_columns)) \
            if self.rank0 else None
        deadline = time.time() + cfg.minutes * 60 if cfg.minutes > 0 else None
        bar = None
        if progress and self.rank0:
            from tqdm import tqdm

            bar = tqdm(total=cfg.iterations or None, initial=self.iteration, unit="it", dynamic_ncols=True,
                       disable=None)  # None: a bar only on a terminal
        metrics: dict = {}
        ran = 0
        stop = _StopRequest(install=dist is None)
        stopped = None

        def finished() -> bool:
            return bool((cfg.iterations and self.iteration >= cfg.iterations)
                        or (deadline is not None and time.time() >= deadline)
                        or (max_iterations is not None and ran >= max_iterations))

        try:
            while not finished():
                if stop.requested:
                    stopped = "interrupted"
                    break
                t_start = time.time()
                self._rollout()
                losses = self._update()
                self.iteration += 1
                ran += 1
                batch = self.storage.num_steps * self.env.num_envs * (1 if dist is None else dist.world_size)
                self.env_steps += batch
                self.wall += time.time() - t_start
                metrics = {"iteration": self.iteration, "env_steps": self.env_steps,
                           "steps_per_s": batch / (time.time() - t_start), "wall_s": self.wall,
                           **self.storage.metrics(), **losses, **self.env.sampling_metrics()}
                if self.eval_env is not None and (self.iteration % cfg.eval_every == 0
                                                  or (finished() and not stop.requested)):
                    self._select(metrics)
                if self.iteration % cfg.save_every == 0 or finished() or stop.requested:
                    self.save(self.out / "last.pt")
                    if dist is not None:
                        dist.barrier()
                if logger is not None:
                    logger.log(metrics)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(
                        f"{metrics['steps_per_s']:,.0f} steps/s reward {metrics['reward']:.3f} "
                        + " ".join(f"{k} {metrics['reward_' + k]:.2f}" for k in REWARD_TERMS + ("task",)
                                   if "reward_" + k in metrics)
                        + f" ep_len {metrics['episode_length']:.1f} falls {metrics['fall_rate']:.2f}"
                        + (f" eval {self.last_eval['normalized_return']:.3f}" if self.last_eval else ""))
        except KeyboardInterrupt:  # a second Ctrl-C (or one in a distributed run): the unfinished iteration is dropped
            stopped = "interrupted"
        finally:
            stop.restore()
            if bar is not None:
                bar.close()
            if logger is not None:
                logger.close()
        metrics["run_dir"] = str(self.out)
        metrics["iteration"] = self.iteration
        if stopped:
            metrics["stopped"] = stopped
        return metrics


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True, max_iterations: int | None = None,
          distributed=None) -> dict:
    """Runs PPO as ``cfg`` says (a :class:`Runner`); returns the last iteration's metrics."""
    return Runner(cfg, resume=resume, distributed=distributed).learn(progress, max_iterations)


class _StopRequest:
    """SIGINT while training: the first asks the loop to stop after the running iteration, the second interrupts at
    once. Installed only in the main thread of a single-process run (torchrun's ranks keep the default)."""

    def __init__(self, install: bool):
        self.requested = False
        self._previous = None
        if install and threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nwmimic train: Ctrl-C: stopping after this iteration and its checkpoint (Ctrl-C again to stop now)",
              file=sys.stderr, flush=True)

    def restore(self):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

"""Training (``wmimic train``) and evaluation (``wmimic eval``): PPO on the imitation environment, logs,
checkpoints and exact resumption.

Run directory: ``config.json`` (the resolved configuration), ``metrics.csv`` and TensorBoard event files (one row /
scalar set per iteration), ``last.pt`` (every iteration) and ``best.pt`` (the best mean episode return so far),
both written atomically (a temporary file in the same folder, then ``os.replace``). A checkpoint holds the policy
with its observation normalizer, the optimizer, every random generator, the iteration count and the environment's
state, so ``--resume`` continues exactly where the run stopped. Ctrl-C lets the running iteration finish and its
checkpoint be written; a second Ctrl-C stops at once and discards the unfinished iteration (``last.pt`` keeps the
one before).

Columns of ``metrics.csv`` (and TensorBoard scalars), one row per iteration: ``env_steps`` (samples so far),
``steps_per_s``, ``wall_s`` (training time so far [s], summed over resumes), ``reward`` and ``reward_<term>`` (mean
per control step; 1 is the most), ``episode_length`` [control steps] and ``episode_return`` of the episodes that
ended in the iteration, ``fall_rate`` (the fraction of worlds that fell at least once during the iteration's
rollout), ``episode_fall_fraction`` (of the episodes that ended, the fraction that ended in a fall rather than at
the time limit), the PPO losses, ``approx_kl`` (the sampled KL estimate that drives the adaptive learning rate) and
``kl`` (the analytic KL of the two Gaussians), both of the updated policy from the rollout's, ``clip_fraction``,
``entropy``, ``action_std``, ``lr`` and ``explained_variance`` of the value function.

A policy export (:func:`export_policy`, ``wmimic export``) keeps only what playing a policy needs: the actor, its
observation normalizer and the run's configuration. wmimic ships one, ``policies/walk.pt`` (trained by wmimic on the
shipped walk; bench/RESULTS.md says how), which ``--checkpoint walk`` names.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.resources
import json
import os
import pathlib
import signal
import sys
import threading
import time

import numpy as np
import torch
import warp as wp

from wmimic.env import EnvConfig, ImitationEnv
from wmimic.ppo import ActorCritic, PPOConfig, explained_variance, gae, ppo_update
from wmimic.reward import REWARD_TERMS
from wmimic.reward import pose_metrics

CHECKPOINT_FORMAT = "wmimic.checkpoint"
CHECKPOINT_VERSION = 1
KIND_RUN, KIND_POLICY = "run", "policy"
"""Checkpoint kinds: a run's ``last.pt`` / ``best.pt`` (everything, resumable) or a policy export (actor and
normalizer only)."""


class TrainingError(RuntimeError):
    """Training stopped: a NaN, or a checkpoint that cannot be used."""


@dataclasses.dataclass
class TrainConfig:
    """Everything a run needs; saved as config.json beside the checkpoints."""

    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    iterations: int = 0
    """Iterations to run (0: until ``minutes``)."""
    minutes: float = 0.0
    """Wall-clock budget [min] (0: until ``iterations``)."""
    seed: int = 0
    device: str = "cpu"
    out: str = "runs/walk"
    """Run directory."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def validate(self):
        """Raises ValueError naming the field of a setting out of range."""
        if self.iterations < 0 or self.minutes < 0:
            raise ValueError(f"iterations {self.iterations} and minutes {self.minutes} must not be negative")
        if self.iterations == 0 and self.minutes == 0:
            raise ValueError("either iterations or minutes must be positive (both are 0: the run would not end)")
        if self.env.num_envs < 1:
            raise ValueError(f"env.num_envs must be at least 1, got {self.env.num_envs}")
        if not self.env.time_limit > 0:
            raise ValueError(f"env.time_limit must be positive, got {self.env.time_limit}")

    @staticmethod
    def from_dict(doc: dict) -> TrainConfig:
        env = EnvConfig(**{**doc["env"], "allowed_contacts": tuple(doc["env"]["allowed_contacts"])})
        ppo = PPOConfig(**{**doc["ppo"], "hidden": tuple(doc["ppo"]["hidden"])})
        rest = {k: v for k, v in doc.items() if k not in ("env", "ppo")}
        return TrainConfig(env=env, ppo=ppo, **rest)


def atomic_save(obj, path: pathlib.Path):
    """torch.save to a temporary file beside ``path``, then rename over it: a reader never sees half a file, and an
    interrupted save leaves the previous file as it was."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        torch.save(obj, tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _env_state(env: ImitationEnv) -> dict:
    d = env.d
    # copies: on the CPU, numpy() and cpu() return views of memory that the next step overwrites
    return {"qpos": d.qpos.numpy().copy(), "qvel": d.qvel.numpy().copy(),
            "qacc_warmstart": d.qacc_warmstart.numpy().copy(), "time": d.time.numpy().copy(),
            "t0": env._t0.cpu().clone(), "episode_time": env._episode_time.cpu().clone(),
            "steps": env._steps.cpu().clone(), "generator": env._gen.get_state()}


def _set_env_state(env: ImitationEnv, s: dict):
    d = env.d
    d.qpos.assign(s["qpos"])
    d.qvel.assign(s["qvel"])
    d.qacc_warmstart.assign(s["qacc_warmstart"])
    d.time.assign(s["time"])
    env._t0.copy_(s["t0"])
    env._episode_time.copy_(s["episode_time"])
    env._steps.copy_(s["steps"])
    env._gen.set_state(s["generator"])
    env._set_clip_time()
    env._observe("obs")


def shipped_policies() -> list[str]:
    """Names of the policies shipped in ``policies/``."""
    return sorted(p.name[:-3] for p in importlib.resources.files("wmimic.policies").iterdir() if p.name.endswith(".pt"))


def checkpoint_path(path_or_name: str | os.PathLike) -> pathlib.Path:
    """A checkpoint file, or a shipped policy's name (``walk``) resolved to its file."""
    s = os.fspath(path_or_name)
    if os.path.exists(s) or os.sep in s or s.endswith(".pt"):
        return pathlib.Path(s)
    if s in shipped_policies():
        return pathlib.Path(str(importlib.resources.files("wmimic.policies") / f"{s}.pt"))
    raise FileNotFoundError(f"checkpoint {s}: no such file, and not a shipped policy (those are {shipped_policies()})")


def load_checkpoint(path: str | os.PathLike, resumable: bool = False) -> dict:
    """Reads a checkpoint (a file or a shipped policy's name), with errors that name the file and what was expected;
    ``resumable`` refuses a policy export."""
    path = checkpoint_path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - any unreadable file
        raise TrainingError(f"checkpoint {path}: cannot be read as a torch checkpoint ({e})") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"checkpoint {path}: not a wmimic checkpoint (field 'format' != {CHECKPOINT_FORMAT!r})")
    if ckpt.get("version") != CHECKPOINT_VERSION:
        raise TrainingError(f"checkpoint {path}: version {ckpt.get('version')}, expected {CHECKPOINT_VERSION}")
    if resumable and ckpt.get("kind", KIND_RUN) != KIND_RUN:
        raise TrainingError(f"checkpoint {path}: a policy export (field 'kind' is {ckpt['kind']!r}: actor and "
                            f"normalizer only), which plays and evaluates but cannot resume training")
    return ckpt


def export_policy(checkpoint: str | os.PathLike, out: str | os.PathLike) -> dict:
    """Writes the policy of a run's checkpoint alone (actor, log-std and observation normalizer, on the CPU, with
    the run's configuration), for ``play`` and ``eval``. Returns what was written."""
    ckpt = load_checkpoint(checkpoint, resumable=True)
    keep = {k: v.cpu() for k, v in ckpt["model"].items() if not k.startswith("critic.")}
    doc = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": KIND_POLICY, "model": keep,
           **{k: ckpt[k] for k in ("iteration", "env_steps", "config", "obs_dim", "action_dim", "character")},
           "source": f"exported from {os.fspath(checkpoint)} (iteration {ckpt['iteration']})"}
    out = pathlib.Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(doc, out)
    return {"path": str(out), "iteration": ckpt["iteration"], "env_steps": ckpt["env_steps"],
            "bytes": out.stat().st_size}


def _check_compatible(ckpt: dict, env: ImitationEnv, path):
    for key, ours in (("obs_dim", env.obs_dim), ("action_dim", env.action_dim), ("character", env.m.body_names)):
        if ckpt[key] != ours:
            raise TrainingError(f"checkpoint {path}: {key} {ckpt[key]!r} does not match this environment's {ours!r}")


class _Logger:
    """CSV and TensorBoard, written by the training loop (rank 0 in distributed runs)."""

    def __init__(self, out: pathlib.Path, resume: bool):
        self.csv_path = out / "metrics.csv"
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError as e:  # tensorboard is a dependency; a bare environment may still lack it
            print(f"wmimic train: warning: no TensorBoard logs ({e}); metrics.csv is still written")
            self.writer = None
        else:
            self.writer = SummaryWriter(str(out / "tb"))
        self.header = None
        if resume and self.csv_path.is_file():
            with open(self.csv_path) as f:
                self.header = next(csv.reader(f), None)

    def log(self, row: dict):
        if self.header is None:
            self.header = list(row)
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


def train(cfg: TrainConfig, resume: bool = False, progress: bool = True, max_iterations: int | None = None,
          distributed=None) -> dict:
    """Runs PPO as ``cfg`` says; returns the last iteration's metrics. ``distributed`` (wmimic.distributed) merges
    gradients and normalizer statistics across ranks; only rank 0 writes files."""
    cfg.validate()
    rank0 = distributed is None or distributed.rank == 0
    rank = 0 if distributed is None else distributed.rank
    out = pathlib.Path(cfg.out)
    torch.manual_seed(cfg.seed + rank)
    np.random.seed(cfg.seed + rank)
    device = cfg.device if distributed is None else distributed.device
    env = ImitationEnv(cfg.env, device=device, seed=cfg.seed + rank)
    td = env.torch_device
    model = ActorCritic(env.obs_dim, env.action_dim, cfg.ppo).to(td)
    if distributed is not None:
        distributed.broadcast_parameters(model)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.ppo.lr)
    gen = torch.Generator().manual_seed(cfg.seed + 1)
    iteration, best, env_steps, wall = 0, -float("inf"), 0, 0.0
    obs = env.reset()
    last_path, best_path = out / "last.pt", out / "best.pt"
    if resume:
        ckpt = load_checkpoint(last_path, resumable=True)
        _check_compatible(ckpt, env, last_path)
        model.load_state_dict(ckpt["model"])
        optimizer.load_state_dict(ckpt["optimizer"])
        gen.set_state(ckpt["rng"]["ppo"])
        torch.set_rng_state(ckpt["rng"]["torch"])
        iteration, best, env_steps, wall = ckpt["iteration"], ckpt["best"], ckpt["env_steps"], ckpt.get("wall_s", 0.0)
        if distributed is None:
            _set_env_state(env, ckpt["env_state"])
        else:
            mine = torch.load(out / f"env_state.rank{rank}.pt", map_location="cpu", weights_only=False)
            _set_env_state(env, mine["env_state"])
            torch.set_rng_state(mine["torch"])
        obs = env._obs.clone()
    # the run folder is made once the environment and the policy exist, so a bad setting leaves none; by every rank,
    # since each writes its own env_state.rank<N>.pt there
    out.mkdir(parents=True, exist_ok=True)
    if rank0:
        with open(out / "config.json", "w") as f:
            json.dump(cfg.to_dict(), f, indent=2)
    logger = _Logger(out, resume) if rank0 else None
    T, N = cfg.ppo.num_steps, env.num_envs
    stop_at = cfg.iterations
    deadline = time.time() + cfg.minutes * 60 if cfg.minutes > 0 else None
    bar = None
    if progress and rank0:
        from tqdm import tqdm

        bar = tqdm(total=stop_at or None, initial=iteration, unit="it", dynamic_ncols=True)
    ep_return = torch.zeros(N, device=td)
    metrics = {}
    ran = 0
    stop = _StopRequest(install=distributed is None)

    def checkpoint(path, it):
        if distributed is not None:  # every rank's own worlds, for --resume
            atomic_save({"env_state": _env_state(env), "torch": torch.get_rng_state(), "iteration": it},
                        out / f"env_state.rank{rank}.pt")
            if not rank0:
                return
        atomic_save({"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "kind": KIND_RUN,
                     "model": model.state_dict(),
                     "optimizer": optimizer.state_dict(), "rng": {"ppo": gen.get_state(), "torch": torch.get_rng_state()},
                     "iteration": it, "best": best, "env_steps": env_steps, "wall_s": wall, "config": cfg.to_dict(),
                     "obs_dim": env.obs_dim, "action_dim": env.action_dim, "character": env.m.body_names,
                     "env_state": _env_state(env)}, path)

    if not resume:
        checkpoint(last_path, iteration)  # the untrained policy: a checkpoint exists from the start
    stopped = None
    try:
        while True:
            if stop_at and iteration >= stop_at:
                break
            if deadline is not None and time.time() >= deadline:
                break
            if max_iterations is not None and ran >= max_iterations:
                break
            if stop.requested:
                stopped = "interrupted"
                break
            t_start = time.time()
            buf = {k: torch.zeros(T, N, device=td) for k in
                   ("rewards", "values", "dones", "timeouts", "final_values", "log_probs")}
            buf["obs"] = torch.zeros(T, N, env.obs_dim, device=td)
            buf["actions"] = torch.zeros(T, N, env.action_dim, device=td)
            buf["means"] = torch.zeros(T, N, env.action_dim, device=td)
            terms = {k: torch.zeros((), device=td) for k in REWARD_TERMS}
            finished = torch.zeros((), device=td)
            falls = torch.zeros((), device=td)
            fell = torch.zeros(N, dtype=torch.bool, device=td)
            length_sum = torch.zeros((), device=td)
            return_sum = torch.zeros((), device=td)
            for t in range(T):
                action, logp, value, mean = model.act(obs)
                nobs, reward, done, info = env.step(action)
                buf["obs"][t], buf["actions"][t], buf["log_probs"][t], buf["values"][t] = obs, action, logp, value
                buf["means"][t] = mean
                buf["rewards"][t] = reward
                buf["dones"][t] = done.float()
                buf["timeouts"][t] = info["timeout"].float()
                with torch.no_grad():
                    buf["final_values"][t] = model.value(info["final_obs"]) * info["timeout"].float()
                for k in REWARD_TERMS:
                    terms[k] += info["terms"][k].mean()
                ep_return += reward
                finished += done.sum()
                falls += info["fall"].sum()
                fell |= info["fall"]
                length_sum += (info["episode_length"] * done).sum()
                return_sum += (ep_return * done).sum()
                ep_return = torch.where(done, torch.zeros_like(ep_return), ep_return)
                obs = nobs
            for k in ("obs", "rewards"):  # rollout buffers are (step, world, ...)
                _nan_check(iteration, k, buf[k], world_axis=1)
            with torch.no_grad():
                last_value = model.value(obs)
            adv, ret = gae(buf["rewards"], buf["values"], buf["dones"], buf["timeouts"], buf["final_values"],
                           last_value, cfg.ppo.gamma, cfg.ppo.lam)
            flat = {"obs": buf["obs"].reshape(T * N, -1), "actions": buf["actions"].reshape(T * N, -1),
                    "log_probs": buf["log_probs"].reshape(-1), "advantages": adv.reshape(-1),
                    "returns": ret.reshape(-1), "means": buf["means"].reshape(T * N, -1),
                    "std": model.log_std.detach().exp().clone()}
            value_ev = explained_variance(buf["values"].reshape(-1), ret.reshape(-1))
            losses = ppo_update(model, optimizer, flat, cfg.ppo, gen,
                                check=lambda name, x: _nan_check(iteration, name, x),
                                after_backward=None if distributed is None else distributed.average_gradients,
                                reduce_mean=None if distributed is None else distributed.mean)
            # The normalizer moves after the update, so that the update sees the rollout's action distribution.
            if distributed is not None:
                distributed.merge_normalizer(model.normalizer, buf["obs"])
                distributed.check_identical(model, iteration)
            else:
                model.normalizer.update(buf["obs"])
            iteration += 1
            ran += 1
            batch = T * N * (1 if distributed is None else distributed.world_size)
            env_steps += batch
            n_fin = float(finished)
            metrics = {
                "iteration": iteration,
                "env_steps": env_steps,
                "steps_per_s": batch / (time.time() - t_start),
                "wall_s": wall + (time.time() - t_start),
                "reward": float(buf["rewards"].mean()),
                **{f"reward_{k}": float(v) / T for k, v in terms.items()},
                "episode_length": float(length_sum) / n_fin if n_fin else float("nan"),
                "episode_return": float(return_sum) / n_fin if n_fin else float("nan"),
                "fall_rate": float(fell.float().mean()),
                "episode_fall_fraction": float(falls) / n_fin if n_fin else float("nan"),
                **losses,
                "explained_variance": value_ev,
            }
            wall = metrics["wall_s"]
            score = metrics["episode_return"] if n_fin else metrics["reward"] * T
            if distributed is not None:  # rank 0's score decides, for every rank alike
                score_t = torch.tensor([score], dtype=torch.float64, device=env.torch_device)
                distributed.broadcast(score_t)
                score = float(score_t)
            if score > best:
                best = score
                checkpoint(best_path, iteration)
            checkpoint(last_path, iteration)
            if distributed is not None:
                distributed.barrier()
            if rank0:
                logger.log(metrics)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix_str(
                        f"{metrics['steps_per_s']:,.0f} steps/s reward {metrics['reward']:.3f} "
                        + " ".join(f"{k} {metrics['reward_' + k]:.2f}" for k in REWARD_TERMS)
                        + f" ep_len {metrics['episode_length']:.1f} falls {metrics['fall_rate']:.2f}")
    except KeyboardInterrupt:  # a second Ctrl-C (or one in a distributed run): the unfinished iteration is dropped
        stopped = "interrupted"
    finally:
        stop.restore()
        if bar is not None:
            bar.close()
        if logger is not None:
            logger.close()
    metrics["run_dir"] = str(out)
    metrics["iteration"] = iteration
    if stopped:
        metrics["stopped"] = stopped
    return metrics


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


def evaluate(checkpoint: str | os.PathLike, episodes: int = 16, device: str | None = None,
             seconds: float | None = None, deterministic: bool = True, seed: int = 12345,
             physics: str | None = None) -> dict:
    """Runs the checkpoint's policy (its mean action, or sampled when not ``deterministic``), one episode per world,
    and returns the imitation metrics: mean root-relative body position error [m] (``body_pos_err``; in each root's
    heading frame ``body_pos_err_heading``, which heading drift does not enter), mean joint rotation error [rad],
    root-relative end-effector error [m], world-frame root position error [m] and heading error [rad] (drift from
    the clip), fall rate, mean episode length [steps and s], normalized return (return over
    the largest possible, one per step). ``physics`` overrides the run's (EnvConfig.physics): a policy trained on
    CUDA replays on the CPU in MuJoCo C by default."""
    overrides = {"num_envs": episodes} if seconds is None else {"num_envs": episodes, "time_limit": seconds}
    if physics is not None:
        overrides["physics"] = physics
    cfg, env, model = _load_policy(checkpoint, device, seed=seed, **overrides)
    torch.manual_seed(seed)
    obs = env.reset()
    max_steps = int(round(env.cfg.time_limit / env.dt))
    joints = [j for j in range(env.m.njnt) if env.m.host["jnt_type"][j] != 0]  # all but the free root
    alive = torch.ones(episodes, dtype=torch.bool, device=env.torch_device)
    ret = torch.zeros(episodes, device=env.torch_device)
    length = torch.zeros(episodes, device=env.torch_device)
    fell = torch.zeros(episodes, dtype=torch.bool, device=env.torch_device)
    # eval metric <- pose_metrics field, per world and step, averaged over the living worlds' steps
    fields = {"body_pos_err": "body_pos_err_local", "body_pos_err_heading": "body_pos_err_heading",
              "end_eff_err": "end_eff_err_local", "root_pos_err": "root_pos_err", "heading_err": "heading_err"}
    sums = dict.fromkeys([*fields, "joint_rot_err"], 0.0)
    samples = 0
    for _ in range(max_steps):
        action = model.act(obs, deterministic=deterministic)[0]
        obs, reward, done, info = env.step(action)
        a = alive.cpu().numpy()
        pm = pose_metrics(env.m, env.d, env.d_ref)  # the restarted worlds are excluded through ``alive``
        keep = a & ~done.cpu().numpy()
        if keep.any():
            for k, field in fields.items():
                sums[k] += float(pm[field][keep].sum())
            sums["joint_rot_err"] += float(pm["joint_rot_err"][:, joints].mean(1)[keep].sum())
            samples += int(keep.sum())
        ret += reward * alive
        length += alive.float()
        fell |= info["fall"] & alive
        alive &= ~done
        if not bool(alive.any()):
            break
    res = {
        "checkpoint": str(checkpoint),
        "motion": cfg.env.motion,
        "episodes": episodes,
        "seconds": env.cfg.time_limit,
        **{k: v / max(samples, 1) for k, v in sums.items()},
        "fall_rate": float(fell.float().mean()),
        "episode_length_steps": float(length.mean()),
        "episode_length_s": float(length.mean()) * env.dt,
        "normalized_return": float((ret / max_steps).mean()),
    }
    return res


def _load_policy(checkpoint: str | os.PathLike, device: str | None, seed: int = 0, **env_overrides):
    """The checkpoint's run configuration, an environment built from it (``env_overrides`` replace fields of its
    EnvConfig; ``device`` its device; its worlds draw with the run's seed plus ``seed``) and the policy with the
    checkpoint's weights. Returns (cfg, env, model)."""
    ckpt = load_checkpoint(checkpoint)
    cfg = TrainConfig.from_dict(ckpt["config"])
    if device:
        _device_check(device)
    elif cfg.device.startswith("cuda") and not wp.is_cuda_available():
        device = "cpu"  # a GPU-trained policy on a machine without one: the CPU, with MuJoCo C physics by default
        print(f"wmimic: {checkpoint} was trained on {cfg.device}; no CUDA device here, so it runs on the CPU",
              file=sys.stderr)
    env = ImitationEnv(dataclasses.replace(cfg.env, **env_overrides), device=device or cfg.device,
                       seed=cfg.seed + seed)
    _check_compatible(ckpt, env, checkpoint)
    model = ActorCritic(env.obs_dim, env.action_dim, cfg.ppo).to(env.torch_device)
    missing, unexpected = model.load_state_dict(ckpt["model"], strict=False)
    allowed = [k for k in missing if ckpt.get("kind", KIND_RUN) == KIND_POLICY and k.startswith("critic.")]
    if unexpected or len(allowed) != len(missing):
        raise TrainingError(f"checkpoint {checkpoint}: field 'model' does not fit the policy of its configuration "
                            f"(missing {sorted(set(missing) - set(allowed))}, unexpected {sorted(unexpected)})")
    return cfg, env, model


def _device_check(device: str):
    try:
        wp.get_device(device)
    except Exception as e:  # noqa: BLE001
        raise ValueError(f"--device {device!r}: not a device Warp knows ({e}); expected cpu or cuda[:N]") from e


def rollout(checkpoint: str | os.PathLike, num_envs: int = 1, seconds: float = 5.0, device: str | None = None,
            seed: int = 0) -> dict:
    """Plays the checkpoint's policy deterministically (no resets: a world that falls stays down) and records the
    simulated and reference body poses at the control rate, for USD export."""
    _, env, model = _load_policy(checkpoint, device, seed=seed, num_envs=num_envs, time_limit=1e9)
    obs = env.reset()
    sources = {"qpos": env.d.qpos, "xpos": env.d.xpos, "xquat": env.d.xquat, "ref_qpos": env.d_ref.qpos,
               "ref_xpos": env.d_ref.xpos, "ref_xquat": env.d_ref.xquat}
    # copies: on Warp's CPU device numpy() is a view of the array, which the next step overwrites
    frames = {k: [a.numpy().copy()] for k, a in sources.items()}
    fell = np.zeros(num_envs, dtype=bool)
    fall_bodies = env._fall.numpy().astype(bool)
    env._fall.zero_()  # keep playing after a fall: nothing ends an episode
    for _ in range(int(round(seconds / env.dt))):
        action = model.act(obs, deterministic=True)[0]
        obs, _, _, _ = env.step(action)
        fell |= (env.d.body_contact.numpy().astype(bool) & fall_bodies).any(1)
        for k, a in sources.items():
            frames[k].append(a.numpy().copy())
    out = {k: np.stack(v) for k, v in frames.items()}
    out.update(mjm=env.mjm, fps=1.0 / env.dt, ground=env.m.ground_height, falls=int(fell.sum()))
    return out

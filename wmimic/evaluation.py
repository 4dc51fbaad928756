"""Evaluation (``wmimic eval``, and the evaluations during training that pick ``best.pt``) and playback of a
policy (``wmimic play``).

An evaluation runs the policy's mean action (or sampled actions) on a batch of worlds, one episode each, from fixed
start times: spread evenly over one cycle of a looping clip (world i starts at i / n of it), at the start of a clip
that does not loop (its whole length is the episode). Episodes end on a fall, at ``seconds``, or at the end of a
clip that does not loop. A task's goals are its evaluation goals (wmimic.tasks: fixed, so evaluations compare), and
its metrics are averaged over the steps it counts.

Normalized return, as DeepMimic's paper defines it: the episode's (undiscounted) return normalized by the minimum
and maximum possible return of that episode, (R - R_min) / (R_max - R_min), averaged over episodes. The imitation
reward of a step lies in [0, 1] and is 0 from a fall on, so R_min = 0 and R_max is the number of control steps the
episode can last (``seconds`` over the control step, or the steps to the end of a clip that does not loop), times
the largest reward of a step with a task (w_I + w_G, 1 by default). ``normalized_imitation_return`` is the same
for the imitation reward alone, which compares a task's policy with an imitation-only one of the same clip.
"""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np
import torch
import warp as wp

from wmimic.checkpoint import KIND_POLICY, KIND_RUN, TrainingError, check_compatible, load_checkpoint
from wmimic.config import TrainConfig
from wmimic.env import ImitationEnv
from wmimic.kernels.env import EndKind
from wmimic.kernels.math import JointType
from wmimic.ppo import ActorCritic
from wmimic.reward import pose_metrics

POSE_FIELDS = {"body_pos_err": "body_pos_err_local", "body_pos_err_heading": "body_pos_err_heading",
               "body_pos_err_world": "body_pos_err", "end_eff_err": "end_eff_err_local",
               "root_pos_err": "root_pos_err", "heading_err": "heading_err"}
"""Evaluation metric <- wmimic.pose_metrics field, per world and step, averaged over the living worlds' steps."""


FALLS = (EndKind.CONTACT, EndKind.ROOT_ROTATION, EndKind.NOT_FINITE)
"""The ends that are falls (Early Termination): wmimic's training, ``eval`` and ``play`` share this meaning."""


@dataclasses.dataclass(frozen=True)
class EpisodeEnd:
    """How and when a world's (first) episode ended."""

    world: int
    kind: EndKind
    time_s: float
    """Seconds from the episode's start to the end of the step that ended it."""
    body: str = ""
    """The fall-set body touching the ground (kind CONTACT)."""
    root_angle_deg: float = 0.0
    """The root's rotation from the reference root's at the end [deg]."""

    @property
    def fall(self) -> bool:
        return self.kind in FALLS

    @property
    def reason(self) -> str:
        """Why, without the numbers that vary: ``contact of left_hand``, ``root rotation``, ``time limit``, ..."""
        return {EndKind.CONTACT: f"contact of {self.body}", EndKind.ROOT_ROTATION: "root rotation",
                EndKind.NOT_FINITE: "state not finite", EndKind.CLIP_END: "end of the clip",
                EndKind.TIME_LIMIT: "time limit"}[self.kind]

    def describe(self) -> str:
        """One line: ``world 3: root rotation 94 deg at 7.20 s``, ``world 5: contact of left_hand at 3.10 s``, ..."""
        why = f"root rotation {self.root_angle_deg:.0f} deg" if self.kind == EndKind.ROOT_ROTATION else self.reason
        return f"world {self.world}: {why} at {self.time_s:.2f} s"


class EndRecorder:
    """The first end of each world's episode, from the ``info`` of :meth:`ImitationEnv.step`."""

    def __init__(self, env: ImitationEnv):
        self._dt = env.dt
        self._names = [env.mjm.body(b).name for b in range(env.m.nbody)]
        self.ends: list[EpisodeEnd | None] = [None] * env.num_envs
        self.later_falls: list[EpisodeEnd | None] = [None] * env.num_envs
        """With restarts off (playback): the first fall of a world whose episode had ended otherwise (the end of its
        clip), as the world played on."""

    def _end(self, info: dict, i: int) -> EpisodeEnd:
        k = EndKind(int(info["end_kind"][i]))
        return EpisodeEnd(int(i), k, float(info["episode_length"][i]) * self._dt,
                          self._names[int(info["end_body"][i])] if k == EndKind.CONTACT else "",
                          float(np.degrees(float(info["root_angle"][i]))))

    def update(self, info: dict, done: np.ndarray):
        """Records the worlds ``done`` (N,) bool this step that had not ended yet, and later falls of worlds whose
        episode had ended without one."""
        fall = info["fall"].cpu().numpy()
        first = [i for i in np.flatnonzero(done) if self.ends[i] is None]
        later = [i for i in np.flatnonzero(fall) if self.ends[i] is not None and not self.ends[i].fall
                 and self.later_falls[i] is None]
        if not first and not later:
            return
        host = {k: info[k].cpu().numpy() for k in ("end_kind", "end_body", "root_angle", "episode_length")}
        for i in first:
            self.ends[i] = self._end(host, i)
        for i in later:
            self.later_falls[i] = self._end(host, i)

    def finish(self, steps: np.ndarray) -> list[EpisodeEnd]:
        """The ends, the worlds that have not ended given the time limit's at ``steps`` (N,) control steps."""
        return [e if e is not None else EpisodeEnd(i, EndKind.TIME_LIMIT, float(steps[i]) * self._dt)
                for i, e in enumerate(self.ends)]


def end_summary(ends: list[EpisodeEnd]) -> dict[str, int]:
    """Episodes per reason they ended (``contact of left_hand``, ``root rotation``, ``time limit``, ...)."""
    out: dict[str, int] = {}
    for e in ends:
        out[e.reason] = out.get(e.reason, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def start_clips(env: ImitationEnv) -> torch.Tensor:
    """Each world's clip in an evaluation (num_envs,): world i follows clip i mod the library's size (0 for one
    clip)."""
    return torch.arange(env.num_envs) % env.nclip


def start_times(env: ImitationEnv) -> torch.Tensor:
    """Returns the fixed start times [s] (num_envs,) of an evaluation: spread over a looping clip, 0 for one that
    does not loop; in a library, over each clip among the worlds that follow it (:func:`start_clips`)."""
    ids = start_clips(env)
    t0 = torch.zeros(env.num_envs)
    for c, clip in enumerate(env.clips.clips):
        worlds = torch.nonzero(ids == c).flatten()
        if clip.loop == "wrap" and len(worlds):
            t0[worlds] = torch.arange(len(worlds), dtype=torch.float32) * (float(clip.duration) / len(worlds))
    return t0


def episode_steps(env: ImitationEnv, t0: torch.Tensor) -> np.ndarray:
    """Returns the most control steps each world's episode can last from clip time ``t0`` (num_envs,), each world
    on its clip of :func:`start_clips`."""
    limit = int(round(env.cfg.time_limit / env.dt))
    clips = [env.clips.clips[c] for c in start_clips(env).tolist()]
    t = t0.cpu().numpy().astype(np.float64)
    to_end = np.array([np.inf if c.loop == "wrap" else np.ceil((float(c.duration) - t[i]) / env.dt - 1e-6)
                       for i, c in enumerate(clips)])
    return np.minimum(limit, np.maximum(to_end, 1)).astype(int)


@torch.no_grad()
def run_episodes(env: ImitationEnv, model: ActorCritic, deterministic: bool = True) -> dict:
    """One episode per world of ``env`` from :func:`start_times`, with the task's evaluation goals; returns the
    metrics (see :func:`evaluate`)."""
    t0 = start_times(env)
    env.task.evaluation_goals(env.cfg.time_limit)
    obs = env.reset(t0, start_clips(env))
    max_steps = episode_steps(env, t0)
    n = env.num_envs
    joints = [j for j in range(env.m.njnt) if env.m.host["jnt_type"][j] != JointType.FREE]
    alive = np.ones(n, dtype=bool)
    ret = np.zeros(n)
    ret_imitation = np.zeros(n)
    length = np.zeros(n)
    last_root_err = np.zeros(n)
    sums = dict.fromkeys([*POSE_FIELDS, "joint_rot_err"], 0.0)
    samples = 0
    task_sums: dict[str, float] = {}
    task_samples = 0
    events = {k: np.full(n, -1) for k in type(env.task).EVENTS}  # the step of each event's first occurrence
    ends = EndRecorder(env)
    for step in range(int(max_steps.max())):
        action = model.act(obs, deterministic=deterministic)[0]
        obs, reward, done, info = env.step(action)
        done, reward = done.cpu().numpy(), reward.cpu().numpy().astype(np.float64)
        pm = pose_metrics(env.m, env.d, env.d_ref)  # of the state the step reached (before restarts below)
        keep = alive & ~done  # the restarted worlds' state is their next episode's first
        if keep.any():
            for k, field in POSE_FIELDS.items():
                sums[k] += float(pm[field][keep].sum())
            sums["joint_rot_err"] += float(pm["joint_rot_err"][:, joints].mean(1)[keep].sum())
            samples += int(keep.sum())
            last_root_err[keep] = pm["root_pos_err"][keep]
        values, counted = env.task.metrics()
        if values:
            # a world's last step counts too: an event of the step that ended the episode (a hit at the end of
            # a clip) happened in it
            for k in events:
                first = (values[k].cpu().numpy() > 0) & alive & (events[k] < 0)
                events[k][first] = step
            sel = torch.as_tensor(keep, device=env.torch_device)
            if counted is not None:
                sel &= counted
            for k, v in values.items():
                if k not in events:
                    task_sums[k] = task_sums.get(k, 0.0) + float(v[sel].double().sum())
            task_samples += int(sel.sum())
        ret += reward * alive
        imitation = info["terms"]["imitation"].cpu().numpy().astype(np.float64)
        ret_imitation += np.where(info["fall"].cpu().numpy(), 0.0, imitation) * alive
        length += alive
        ends.update(info, done & alive)
        alive &= ~done
        if not alive.any():
            break
    episode_ends = ends.finish(length)
    fell = np.array([e.fall for e in episode_ends])
    return {
        "episodes": n,
        "seconds": env.cfg.time_limit,
        **{k: v / max(samples, 1) for k, v in sums.items()},
        "root_pos_err_final": float(last_root_err.mean()),
        "fall_rate": float(fell.mean()),
        "episode_length_steps": float(length.mean()),
        "episode_length_s": float(length.mean()) * env.dt,
        "normalized_return": float((ret / (max_steps * env.reward_max)).mean()),
        "normalized_imitation_return": float((ret_imitation / max_steps).mean()),
        **{k: v / max(task_samples, 1) for k, v in task_sums.items()},
        **{f"{k}_rate": float((first >= 0).mean()) for k, first in events.items()},
        **{f"{k}_time_s": float((first[first >= 0].mean() + 1) * env.dt) if (first >= 0).any() else float("nan")
           for k, first in events.items()},
        "ends": end_summary(episode_ends),
        "episode_ends": [e.describe() for e in episode_ends if e.kind != EndKind.TIME_LIMIT],
    }


def evaluate(checkpoint: str | os.PathLike, episodes: int = 16, device: str | None = None,
             seconds: float | None = None, deterministic: bool = True, seed: int = 12345,
             physics: str | None = None, motion: str | None = None) -> dict:
    """Runs the checkpoint's policy (its mean action, or sampled when not ``deterministic``), one episode per world,
    and returns the imitation metrics: mean root-relative body position error [m] (``body_pos_err``; in each root's
    heading frame ``body_pos_err_heading``, which heading drift does not enter; in world axes
    ``body_pos_err_world``), mean joint rotation error [rad], root-relative end-effector error [m], world-frame root
    position error [m] (``root_pos_err``, the drift from the clip, averaged over the steps; ``root_pos_err_final``
    at each episode's last step) and heading error [rad], fall rate, mean episode length [steps and s] and the
    normalized return (module docstring). ``physics`` overrides the run's (EnvConfig.physics): a policy trained on
    CUDA replays on the CPU in MuJoCo C by default. ``seed`` seeds the restarts of finished worlds, which the
    metrics do not count. ``motion`` (a clip file or shipped name of the same character) replaces the run's clip."""
    overrides = {"num_envs": episodes} if seconds is None else {"num_envs": episodes, "time_limit": seconds}
    if physics is not None:
        overrides["physics"] = physics
    if motion is not None:
        overrides["motion"] = os.fspath(motion)
    _, env, model = load_policy(checkpoint, device, seed=seed, **overrides)
    return {"checkpoint": str(checkpoint), "motion": env.cfg.motion, "obs": env.cfg.obs, "task": env.cfg.task,
            **run_episodes(env, model, deterministic)}


def load_policy(checkpoint: str | os.PathLike, device: str | None, seed: int = 0, **env_overrides):
    """The checkpoint's run configuration, an environment built from it (``env_overrides`` replace fields of its
    EnvConfig; ``device`` its device; its worlds draw with the run's seed plus ``seed``) and the policy with the
    checkpoint's weights. Returns (cfg, env, model)."""
    ckpt = load_checkpoint(checkpoint)
    cfg = TrainConfig.from_dict(ckpt["config"])
    if device:
        device_check(device)
    elif cfg.device.startswith("cuda") and not wp.is_cuda_available():
        device = "cpu"  # a GPU-trained policy on a machine without one: the CPU, with MuJoCo C physics by default
        print(f"wmimic: {checkpoint} was trained on {cfg.device}; no CUDA device here, so it runs on the CPU",
              file=sys.stderr)
    env = ImitationEnv(dataclasses.replace(cfg.env, **env_overrides), device=device or cfg.device,
                       seed=cfg.seed + seed)
    check_compatible(ckpt, env, checkpoint)
    model = ActorCritic(env.obs_dim, env.action_dim, cfg.ppo).to(env.torch_device)
    missing, unexpected = model.load_state_dict(ckpt["model"], strict=False)
    allowed = [k for k in missing if ckpt.get("kind", KIND_RUN) == KIND_POLICY and k.startswith("critic.")]
    if unexpected or len(allowed) != len(missing):
        raise TrainingError(f"checkpoint {checkpoint}: field 'model' does not fit the policy of its configuration "
                            f"(missing {sorted(set(missing) - set(allowed))}, unexpected {sorted(unexpected)})")
    return cfg, env, model


def device_check(device: str):
    """Raises ValueError for a device name Warp does not know."""
    try:
        wp.get_device(device)
    except Exception as e:
        raise ValueError(f"--device {device!r}: not a device Warp knows ({e}); expected cpu or cuda[:N]") from e


@torch.no_grad()
def rollout(checkpoint: str | os.PathLike, num_envs: int = 1, seconds: float = 5.0, device: str | None = None,
            seed: int = 0, play_goals: dict[str, dict] | None = None) -> dict:
    """Plays the checkpoint's policy deterministically from an evaluation's start times (:func:`start_times`), with
    the episodes ending as in training and :func:`evaluate` but no restart (a world that ended plays on: one that
    fell stays down), and records the simulated and reference body poses at the control rate, for USD export, with
    the task's goals per frame (``goals``). The goals are the task's evaluation goals, or what ``play_goals`` gives
    for the policy's task: task name -> {dest: value} of the task's play flags given (``Task.play_arguments``); a
    task other than the policy's with flags given is refused.

    Returns a dict: ``qpos``, ``xpos``, ``xquat`` and the reference's ``ref_qpos``, ``ref_xpos``, ``ref_xquat``
    (frames, num_envs, ...), frames = the control steps in ``seconds`` plus the initial one (quaternions w, x, y,
    z); ``goals`` (name -> (frames, num_envs, ...)); ``visuals`` (the task's, for wmimic.usd.write_usd) and
    ``visuals_text`` (what they show); ``mjm``, ``character``, ``fps`` [1/s], ``ground`` (the ground height [m]),
    ``ends`` (each world's first :class:`EpisodeEnd`), ``falls`` (how many episodes ended in a fall) and
    ``later_falls`` (per world, a fall after an episode that ended otherwise, as the world played on, or None)."""
    _, env, model = load_policy(checkpoint, device, seed=seed, num_envs=num_envs, time_limit=seconds)
    given = {task: values for task, values in (play_goals or {}).items() if values}
    others = sorted(set(given) - {env.task.name})
    if others:
        from wmimic.tasks import TASKS

        owned = [f"{', '.join(sorted(flag for flag, kw in TASKS[t].play_arguments().items() if kw['dest'] in given[t]))}"
                 f" for policies trained with --task {t}" for t in others]
        raise ValueError(f"{checkpoint}: {'; '.join(owned)}; this policy's task is {env.task.name!r}")
    env.task.play_goals(given.get(env.task.name, {}), seconds)
    obs = env.reset(start_times(env), start_clips(env))
    env.restarts = False  # a world that ended plays on from where it ended
    ends = EndRecorder(env)
    sources = {"qpos": env.d.qpos, "xpos": env.d.xpos, "xquat": env.d.xquat, "ref_qpos": env.d_ref.qpos,
               "ref_xpos": env.d_ref.xpos, "ref_xquat": env.d_ref.xquat}
    # copies: on Warp's CPU device numpy() is a view of the array, which the next step overwrites
    frames = {k: [a.numpy().copy()] for k, a in sources.items()}
    goals = {k: [v.cpu().numpy()] for k, v in env.task.goal_frames().items()}
    nstep = int(round(seconds / env.dt))
    for _ in range(nstep):
        action = model.act(torch.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0), deterministic=True)[0]
        obs, _, done, info = env.step(action)
        ends.update(info, done.cpu().numpy())
        lost = ~np.isfinite(env.d.qpos.numpy()).all(axis=1)
        for k, a in sources.items():
            frame = a.numpy().copy()
            frame[lost] = frames[k][-1][lost]  # a world whose state is not finite stays at its last finite pose
            frames[k].append(frame)
        for k, v in env.task.goal_frames().items():
            goals[k].append(v.cpu().numpy())
    out = {k: np.stack(v) for k, v in frames.items()}
    out.update(mjm=env.mjm, character=env.cfg.character, fps=1.0 / env.dt, ground=env.m.ground_height,
               ends=(episode_ends := ends.finish(np.full(num_envs, nstep))), later_falls=ends.later_falls,
               falls=sum(e.fall for e in episode_ends),
               goals={k: np.stack(v) for k, v in goals.items()})
    out.update(visuals=env.task.visuals(out["goals"], out["xpos"]), visuals_text=env.task.describe_visuals())
    return out


CLIP_COLUMNS = ("clip", "episodes", "falls", "fall_rate", "normalized_return", "body_pos_err_heading",
                "body_pos_err_world", "root_pos_err_final")
"""The columns of :func:`evaluate_clips`' table."""


def evaluate_clips(checkpoint: str | os.PathLike, clips: list[str], episodes: int = 16, device: str | None = None,
                   seconds: float | None = None, physics: str | None = None) -> dict:
    """:func:`evaluate` of the checkpoint's policy on each of ``clips`` in turn (clips of its character; the
    tracking observation follows any clip). Returns ``rows`` (a dict per clip with :data:`CLIP_COLUMNS`) and
    ``mean`` (their means; ``falls`` summed)."""
    rows = []
    for clip in clips:
        res = evaluate(checkpoint, episodes=episodes, device=device, seconds=seconds, physics=physics, motion=clip)
        rows.append({"clip": os.path.basename(clip), "episodes": res["episodes"],
                     "falls": int(round(res["fall_rate"] * res["episodes"])),
                     **{k: res[k] for k in CLIP_COLUMNS[3:]}})
    mean = {"clip": "mean", "episodes": sum(r["episodes"] for r in rows), "falls": sum(r["falls"] for r in rows),
            **{k: float(np.mean([r[k] for r in rows])) for k in CLIP_COLUMNS[3:]}}
    return {"checkpoint": str(checkpoint), "rows": rows, "mean": mean}

"""DeepMimic's target-heading task: walk or run in a direction the user gives, at a target speed.

:class:`HeadingTask` describes the goal, its reward and features, how goals change, how the reference turns to face
the target, and the task's metrics.
"""

from __future__ import annotations

import argparse
import dataclasses
import math

import numpy as np
import torch
import warp as wp

from wmimic import quat
from wmimic.kernels import task as _task
from wmimic.tasks.base import Task, option


def clip_travel(motion) -> tuple[float, float]:
    """Returns (the clip's travel heading [rad], its mean horizontal root speed [m/s]): the heading is the direction
    of its root's displacement from the first frame to the last, or its first frame's heading when it moves less
    than 0.1 m/s on average."""
    disp = motion.qpos[-1, :2] - motion.qpos[0, :2]
    speed = float(np.linalg.norm(disp)) / max(float(motion.duration), 1e-9)
    if speed < 0.1:
        return float(quat.heading(motion.qpos[0, 3:7])), speed
    return float(math.atan2(disp[1], disp[0])), speed


def parse_schedule(text: str) -> list[tuple[float, float, float | None]]:
    """``0:0,4:90,8:180`` (seconds:degrees) or ``0:0@1.0,4:90@3.0`` (with a target speed [m/s] each) as (time [s],
    heading [rad], speed or None) triples, the first at 0; every item gives a speed or none does."""
    items = []
    for item in text.split(","):
        when, _, speed = item.partition("@")
        try:
            t, h = (float(v) for v in when.split(":"))
            v = float(speed) if speed else None
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected SECONDS:DEGREES or SECONDS:DEGREES@SPEED items separated by "
                                             f"commas, like 0:0,4:90 or 0:0@1.0,4:90@3.0; got {item!r} in "
                                             f"{text!r}") from None
        if v is not None and not v >= 0.0:
            raise argparse.ArgumentTypeError(f"speed {speed!r} in {text!r}: expected a speed >= 0 [m/s]")
        items.append((t, math.radians(h), v))
    times = [t for t, _, _ in items]
    if times[0] != 0.0 or any(b <= a for a, b in zip(times, times[1:])):
        raise argparse.ArgumentTypeError(f"the schedule's times {times} must start at 0 and increase")
    if len({v is None for _, _, v in items}) > 1:
        raise argparse.ArgumentTypeError(f"{text!r}: give a speed (@SPEED) with every item or with none")
    return items


@dataclasses.dataclass(frozen=True)
class HeadingOptions:
    """Settings of the heading task (HeadingTask says what each does)."""

    speed: tuple[float, float] | None = option(
        None, "target speeds [m/s] (default: 0.8 to 1 times the clip's root speed)", low=0.0, flag="--target-speed",
        metavar="LOW,HIGH")
    change_seconds: tuple[float, float] = option((2.0, 5.0), "seconds between changes of the goal", above=0.0,
                                                 metavar="LOW,HIGH")
    sharp_prob: float = option(0.3, "probability that a new direction is drawn anywhere (a sharp turn)", low=0.0,
                               high=1.0)
    max_change: float = option(math.pi / 4, "otherwise the largest turn of a new direction [rad]", low=0.0)
    turn_per_step: float = option(0.15, "the reference's largest turn per control step [rad]", above=0.0)
    settle_seconds: float = option(1.0, "seconds after a change before the metrics count", low=0.0)


def _wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(a), torch.cos(a))


class HeadingTask(Task):
    """Walk or run in the target direction at the target speed.

    Goal, per world: a target heading h (the direction d* = (cos h, sin h) in the ground plane, world frame) and a
    target speed v* [m/s]. Reward as the paper: ``r_G = exp(-2.5 max(0, v* - v_com . d*)^2)``, v_com the horizontal
    centre-of-mass velocity. Goal features (3, in the character's heading frame): cos and sin of h minus the root's
    heading, and v*.

    Goals in training: at each restart a heading drawn uniformly and a speed uniformly in ``speed`` (by default 0.8
    to 1 times the clip's own mean root speed, so the clip's motion meets it); then, after ``change_seconds`` (drawn
    uniformly in that range) and again after each change, a new goal: with probability ``sharp_prob`` a direction
    drawn uniformly on the circle (sharp turns and reversals), else the heading turned by at most ``max_change``
    [rad]; the speed is drawn again. :meth:`set_schedule` replaces the random goals by given headings at given
    episode times (``wmimic play --heading-schedule``), and :meth:`evaluation_goals` by a fixed schedule with a turn
    every ``EVAL_CHANGE_S`` that includes a reversal (wmimic eval and training's evaluations).

    The reference is turned to face the target. Each world's reference is the clip turned by a yaw ``ref_yaw`` about
    +z and moved so that its root starts each control step at the simulated root: the clip's travel direction (its
    root's displacement over the clip, or its first heading if it does not move) plus ``ref_yaw`` turns toward the
    target heading by at most ``turn_per_step`` rad per control step (DeepMimic's heading scene turns at most 0.15
    rad per step), and at every step the clip's root at the step's time is anchored on the simulated root. The
    imitation reward then compares the character with the clip's pose and velocities travelling toward the target
    from where the character is, so it does not pull the character back onto the clip's own path; a restart (RSI)
    turns the reference about its own root, so the character starts on it, already facing the target. DeepMimic's
    root-rotation failure is off for this task (a character turning behind the reference is not falling) unless
    ``EnvConfig.root_rot_fail`` turns it on; contact falls are the clip's.

    Over a motion library (``--motion walk,run``, LIBRARY): each clip's travel heading and speed are its own, and the
    task steers by speed: a world's target speed is drawn at a restart within 0.8 to 1 times its clip's speed, and
    at each change of goal anywhere in ``speed`` (by default 0.8 times the slowest clip's speed to the fastest's);
    the world then switches to the clip whose speed is nearest, at that clip's phase-matched frame (the nearest
    joint pose, ImitationEnv.switch_clips), and the reference's yaw is carried over so that it keeps its direction.
    A schedule's speeds (``0:0@1.0,4:90@3.0``) choose the clips the same way.

    Metrics (wmimic eval): ``goal_heading_err``, the angle between v_com and d* [rad], ``goal_within_1rad`` (the
    fraction of time it is within 1 rad), ``goal_speed`` (v_com . d* [m/s]), ``goal_speed_err`` (|v_com . d* - v*|),
    ``goal_speed_shortfall`` (what the reward penalizes, max(0, v* - v_com . d*)) and ``goal_target_speed`` (v*), all
    from ``settle_seconds`` after each change of goal (the turn itself is not counted).
    """

    name = "heading"
    Options = HeadingOptions
    LIBRARY = True
    ROOT_ROT_FAIL = False
    """The reference's heading is turned toward each new target, so a character turning behind it is not failing."""
    METRICS = ("goal_heading_err", "goal_within_1rad", "goal_speed", "goal_speed_err", "goal_speed_shortfall",
               "goal_target_speed")
    EVAL_TURNS = (math.pi, math.pi / 2, -3 * math.pi / 4, -math.pi / 2)
    """Turns of the evaluation schedule, one every EVAL_CHANGE_S, starting from a different one in each world."""
    EVAL_CHANGE_S = 4.0
    """Seconds between the turns of the evaluation schedule."""
    STATE = ("heading", "speed", "timer", "since", "ref_yaw", "_clip_anchor", "_world_anchor", "_anchor_flag")

    def __init__(self, env, options: dict):
        super().__init__(env, options)
        o = self.options
        for clip in env.clips:
            if not clip.free_root:
                raise ValueError(f"task heading: the clip {clip.name!r} has no free root to turn")
        travel = [clip_travel(clip) for clip in env.clips]
        self.clip_heading, self.clip_speed = travel[0]
        """The (first) clip's travel heading [rad] and mean root speed [m/s]."""
        n, td = env.num_envs, env.torch_device
        self.steer = len(env.clips) > 1
        """Over a library: the clip follows the target speed."""
        self._clip_headings = torch.tensor([h for h, _ in travel], device=td)
        self._clip_speeds = torch.tensor([v for _, v in travel], device=td)
        speeds = [v for _, v in travel]
        speed = o.speed if o.speed is not None else (0.8 * min(speeds), max(speeds))
        self.speed_range, self.change_range = speed, o.change_seconds
        z = lambda: torch.zeros(n, device=td)
        self.heading, self.speed, self.timer, self.since = z(), z(), z(), z()
        self.ref_yaw = z()
        self._anchor_flag = torch.zeros(n, dtype=torch.int32, device=td)
        self._clip_anchor = torch.zeros(n, 2, device=td)
        self._world_anchor = torch.zeros(n, 2, device=td)
        self._out = {k: z() for k in ("reward", "heading_err", "along", "shortfall")}
        self._gen = torch.Generator(device=td)
        self.seed(env.base_seed)
        self._schedule = None  # (times (K,), headings (N, K), speeds (N, K) or None) or None: random goals
        self._wp = {k: wp.from_torch(v) for k, v in (
            ("heading", self.heading), ("speed", self.speed), ("ref_yaw", self.ref_yaw),
            ("anchor_flag", self._anchor_flag), *self._out.items())}
        self._wp["clip_anchor"] = wp.from_torch(self._clip_anchor, dtype=wp.vec2)
        self._wp["world_anchor"] = wp.from_torch(self._world_anchor, dtype=wp.vec2)
        m = env.m
        self._mass_sum = float(m.host["body_mass"][1:].sum())

    @property
    def goal_dim(self) -> int:
        return 3

    def describe(self) -> str:
        o = self.options
        clips = (", ".join(f"{c.name} {v:.2f} m/s" for c, v in zip(self.env.clips, self._clip_speeds.tolist()))
                 + "; the clip nearest the target speed is followed") if self.steer else f"clip {self.clip_speed:.2f} m/s"
        return (f"task heading: target speed {self.speed_range[0]:.2f} to {self.speed_range[1]:.2f} m/s ({clips}), a "
                f"new direction every {self.change_range[0]:g} to {self.change_range[1]:g} s ({o.sharp_prob:.0%} "
                f"drawn anywhere, else turned by at most {o.max_change:.2f} rad); the reference turns at most "
                f"{o.turn_per_step:g} rad per step")

    # -- goals ---------------------------------------------------------------------------------------------

    def _uniform(self, lo: float, hi: float) -> torch.Tensor:
        r = torch.rand(self.env.num_envs, generator=self._gen, device=self.env.torch_device)
        return lo + (hi - lo) * r

    def _scheduled(self) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The schedule's heading (N,) and speed (N,) or None at each world's episode time."""
        times, headings, speeds = self._schedule
        idx = torch.searchsorted(times, self.env.episode_time.contiguous() + 1e-6, right=True) - 1
        idx = idx.clamp(min=0)[:, None]
        return headings.gather(1, idx)[:, 0], None if speeds is None else speeds.gather(1, idx)[:, 0]

    def _clip_yaw(self) -> torch.Tensor:
        """Each world's clip's travel heading (N,)."""
        return self._clip_headings[self.env.clip_id.long()]

    def _goal_yaw(self) -> torch.Tensor:
        return _wrap(self.heading - self._clip_yaw())

    def _follow_speed(self, mask: torch.Tensor):
        """Over a library: the worlds of ``mask`` switch to the clip nearest their target speed, keeping the
        reference's direction (its yaw plus its clip's travel heading)."""
        if not self.steer:
            return
        before = self._clip_yaw()
        nearest = torch.argmin(torch.abs(self._clip_speeds[None, :] - self.speed[:, None]), dim=1)
        self.env.switch_clips(mask, nearest)
        self.ref_yaw.copy_(_wrap(self.ref_yaw + before - self._clip_yaw()))

    def reset(self, mask: torch.Tensor):
        # draws for every world (masked below), so that the random stream does not depend on which worlds restart
        heading = self._uniform(-math.pi, math.pi)
        speed = self._uniform(*self.speed_range)
        if self.steer:  # within the drawn clip's own speed
            speed = self._uniform(0.8, 1.0) * self._clip_speeds[self.env.clip_id.long()]
        timer = self._uniform(*self.change_range)
        scheduled_speed = None
        if self._schedule is not None:
            heading, scheduled_speed = self._scheduled()  # the restarting worlds' episode time is 0 here
            if scheduled_speed is not None:
                speed = scheduled_speed
        self.heading.copy_(torch.where(mask, heading, self.heading))
        self.speed.copy_(torch.where(mask, speed, self.speed))
        if scheduled_speed is not None:
            self._follow_speed(mask)
        self.timer.copy_(torch.where(mask, timer, self.timer))
        self.since.masked_fill_(mask, 1e9)  # a restart faces the goal: its first second counts
        self.ref_yaw.copy_(torch.where(mask, self._goal_yaw(), self.ref_yaw))
        self._anchor_flag.masked_fill_(mask, int(_task.ANCHOR_SELF))

    def update(self):
        env, o = self.env, self.options
        dt = env.dt
        self.since += dt
        sharp = self._uniform(0.0, 1.0) < o.sharp_prob
        anywhere = self._uniform(-math.pi, math.pi)
        turn = self._uniform(-o.max_change, o.max_change)
        speed = self._uniform(*self.speed_range)
        timer = self._uniform(*self.change_range)
        if self._schedule is None:
            self.timer -= dt
            change = self.timer <= 0.0
            new = torch.where(sharp, anywhere, _wrap(self.heading + turn))
            self.heading.copy_(torch.where(change, new, self.heading))
            self.speed.copy_(torch.where(change, speed, self.speed))
            self.timer.copy_(torch.where(change, timer, self.timer))
        else:
            new, new_speed = self._scheduled()
            change = torch.abs(_wrap(new - self.heading)) > 1e-6
            self.heading.copy_(new)
            if new_speed is not None:
                change |= torch.abs(new_speed - self.speed) > 1e-6
                self.speed.copy_(new_speed)
        self._follow_speed(change)
        self.since.masked_fill_(change, 0.0)
        step = _wrap(self._goal_yaw() - self.ref_yaw).clamp(-o.turn_per_step, o.turn_per_step)
        self.ref_yaw.copy_(_wrap(self.ref_yaw + step))
        self._anchor_flag.fill_(int(_task.ANCHOR_SIM))

    def seed(self, seed: int):
        self._gen.manual_seed(int(seed) + 104729)

    def set_schedule(self, times, headings, speeds=None):
        """Headings [rad] (N, K) (or (K,), for every world) and, if given, target speeds [m/s] (the same shape)
        taking effect at episode times [s] (K,), the first at 0; replaces the random goals (without speeds, the
        speeds stay as drawn at each restart). Over a library the speeds choose the clips."""
        td = self.env.torch_device
        times = torch.as_tensor(np.asarray(times, dtype=np.float32), device=td)
        if times.ndim != 1 or len(times) == 0 or float(times[0]) != 0.0 or bool((times[1:] <= times[:-1]).any()):
            raise ValueError(f"heading schedule: times {times.tolist()} must start at 0 and increase")
        planned = []
        for what, values in (("headings", headings), ("speeds", speeds)):
            if values is None:
                planned.append(None)
                continue
            values = torch.as_tensor(np.asarray(values, dtype=np.float32), device=td)
            if values.ndim == 1:
                values = values[None].expand(self.env.num_envs, -1)
            if tuple(values.shape) != (self.env.num_envs, len(times)):
                raise ValueError(f"heading schedule: {what} of shape {tuple(values.shape)}, expected "
                                 f"({self.env.num_envs}, {len(times)})")
            planned.append(values.contiguous())
        self._schedule = (times.contiguous(), *planned)

    def evaluation_goals(self, seconds: float):
        """The evaluation's schedule: a turn every EVAL_CHANGE_S from a different heading in each world; over a
        library also a change of speed with each turn, through the clips' speeds in turn (world i starting at its
        evaluation clip's, i mod the clips)."""
        n = self.env.num_envs
        times = np.arange(0.0, max(seconds, 1e-6), self.EVAL_CHANGE_S)
        headings = np.zeros((n, len(times)))
        turns = self.EVAL_TURNS
        for i in range(n):
            h = 2 * math.pi * i / n
            headings[i, 0] = h
            for k in range(1, len(times)):
                h += turns[(i + k - 1) % len(turns)]
                headings[i, k] = math.atan2(math.sin(h), math.cos(h))
        speeds = None
        if self.steer:
            clip_speeds = self._clip_speeds.cpu().numpy()
            nclip = len(clip_speeds)
            speeds = np.array([[clip_speeds[(i + k) % nclip] for k in range(len(times))] for i in range(n)])
        self.set_schedule(times, headings, speeds)

    # -- per step ------------------------------------------------------------------------------------------

    def adjust_reference(self, d, current: bool):
        env = self.env
        w = self._wp
        wp.launch(_task.turn_reference, dim=env.num_envs,
                  inputs=[int(current), w["ref_yaw"], w["anchor_flag"], env.d.qpos],
                  outputs=[w["clip_anchor"], w["world_anchor"], d.qpos, d.qvel], device=env.device)

    def reward(self) -> torch.Tensor:
        env, m, d = self.env, self.env.m, self.env.d
        w = self._wp
        wp.launch(_task.heading_reward, dim=env.num_envs,
                  inputs=[m.nbody, self._mass_sum, m.body_mass, m.body_rootid, d.xipos, d.subtree_com, d.cvel,
                          w["heading"], w["speed"]],
                  outputs=[w["reward"], w["heading_err"], w["along"], w["shortfall"]], device=env.device)
        return self._out["reward"]

    def observe(self, obs: wp.array, col0: int):
        env = self.env
        wp.launch(_task.heading_observation, dim=env.num_envs,
                  inputs=[env.root, col0, env.d.xquat, self._wp["heading"], self._wp["speed"]],
                  outputs=[obs], device=env.device)

    def metrics(self):
        out = self._out
        err = out["heading_err"]
        values = {"goal_heading_err": err, "goal_within_1rad": (err <= 1.0).float(), "goal_speed": out["along"],
                  "goal_speed_err": torch.abs(out["along"] - self.speed), "goal_speed_shortfall": out["shortfall"],
                  "goal_target_speed": self.speed}
        return values, self.since >= self.options.settle_seconds - 1e-6

    def goal_frames(self) -> dict[str, torch.Tensor]:
        return {"target_heading": self.heading.clone(), "target_speed": self.speed.clone()}

    def visuals(self, goals: dict, xpos) -> list:
        from wmimic.usd import Arrow

        return [Arrow(xpos[:, :, 1], goals["target_heading"])]

    def describe_visuals(self) -> str:
        return "the target direction as a green arrow"

    @classmethod
    def play_arguments(cls) -> dict[str, dict]:
        return {
            "--heading": dict(type=float, default=None, metavar="DEGREES", dest="heading",
                              help="heading task: hold this target direction (degrees from +x, counter-clockwise)"),
            "--heading-schedule": dict(type=parse_schedule, default=None, metavar="S:DEG[@SPEED],...",
                                       dest="heading_schedule",
                                       help="heading task: target directions at given seconds, e.g. "
                                            "0:0,4:90,8:180,12:-90, each optionally with a target speed [m/s], "
                                            "0:0@1.0,4:90@3.0 (over a library the speed picks the clip: walk, "
                                            "then turn and run) (default: the evaluation's schedule, a turn every "
                                            "4 s)")}

    def play_goals(self, given: dict, seconds: float):
        if "heading" in given and "heading_schedule" in given:
            raise ValueError("give --heading or --heading-schedule, not both")
        schedule = given.get("heading_schedule")
        if "heading" in given:
            schedule = [(0.0, math.radians(given["heading"]), None)]
        if schedule is None:
            self.evaluation_goals(seconds)
            return
        times, headings, speeds = zip(*schedule)
        self.set_schedule(times, headings, None if speeds[0] is None else speeds)


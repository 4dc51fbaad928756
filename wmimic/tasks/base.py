"""The task interface, its options, and the task ``none`` (imitation alone), which every task extends."""

from __future__ import annotations

import dataclasses
import types
import typing

import torch
import warp as wp


def option(default, help: str, *, low: float | None = None, above: float | None = None, high: float | None = None,
           choices: tuple[str, ...] | None = None, flag: str | None = None, metavar: str | None = None):
    """A field of a task's :attr:`Task.Options` dataclass: its default, its help, its bounds (``low`` <= value,
    ``above`` < value, value <= ``high``; for a (low, high) pair, each end, with low <= high) or ``choices``, and
    the ``wmimic train`` flag that sets it (default ``--<task>-<name>``)."""
    return dataclasses.field(default=default, metadata={"help": help, "low": low, "above": above, "high": high,
                                                        "choices": choices, "flag": flag, "metavar": metavar})


@dataclasses.dataclass(frozen=True)
class NoOptions:
    """The task none has no options."""


def _kind(hint) -> tuple[type, bool]:
    """(float, int, str or tuple, whether None is allowed) of an option's type hint."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _kind(inner[0])[0], True
    if typing.get_origin(hint) is tuple:
        return tuple, False
    return hint, False


def option_fields(options_cls) -> list[tuple[dataclasses.Field, type, bool]]:
    """The fields of an options dataclass with the kind of each (float, int, str, tuple: a (low, high) pair of
    numbers) and whether it may be None."""
    hints = typing.get_type_hints(options_cls)
    return [(f, *_kind(hints[f.name])) for f in dataclasses.fields(options_cls)]


def _expected(f: dataclasses.Field, kind: type, optional: bool) -> str:
    md = f.metadata
    what = {float: "a number", int: "an integer", str: "a name", tuple: "LOW,HIGH (or one value for both)"}[kind]
    bounds = [f">= {md['low']:g}" if md.get("low") is not None else "",
              f"> {md['above']:g}" if md.get("above") is not None else "",
              f"<= {md['high']:g}" if md.get("high") is not None else ""]
    bounds = " and ".join(b for b in bounds if b)
    text = what + (f" {bounds}" if bounds else "") + (f", one of {', '.join(md['choices'])}" if md.get("choices")
                                                      else "") + (", LOW <= HIGH" if kind is tuple else "")
    return text + (", or none" if optional else "")


def convert_option(task: str, f: dataclasses.Field, kind: type, optional: bool, value):
    """Returns ``value`` (as a checkpoint's JSON or a command line's text gives it) as the option's type, checked;
    raises ValueError naming ``task_options.<name>``, the value and what was expected."""
    md = f.metadata

    def fail():
        raise ValueError(f"task {task}: task_options.{f.name}: {value!r}, expected {_expected(f, kind, optional)}")

    if value is None or (isinstance(value, str) and value.strip().lower() == "none"):
        return None if optional else fail()
    try:
        if kind is tuple:
            parts = value.split(",") if isinstance(value, str) else list(value) if isinstance(value, (list, tuple)) \
                else [value]
            nums = [float(v) for v in parts]
            nums = nums * 2 if len(nums) == 1 else nums
            if len(nums) != 2 or nums[0] > nums[1]:
                fail()
            out, numbers = (nums[0], nums[1]), nums
        elif kind is str:
            out, numbers = str(value), []
            if md.get("choices") and out not in md["choices"]:
                fail()
        else:
            if isinstance(value, bool) or (kind is int and isinstance(value, float) and not value.is_integer()):
                fail()
            out = kind(float(value)) if kind is int and not isinstance(value, str) else kind(value)
            numbers = [out]
    except (TypeError, ValueError) as e:
        if str(e).startswith(f"task {task}:"):
            raise
        fail()
    for v in numbers:
        if (v != v or (md.get("low") is not None and v < md["low"]) or (md.get("above") is not None and
                                                                       v <= md["above"])
                or (md.get("high") is not None and v > md["high"])):
            fail()
    return out


def make_options(task: str, options_cls, given: dict):
    """The task's options: ``given`` (EnvConfig.task_options) over the defaults, each converted and checked;
    raises ValueError for a name that is not an option of the task or a value out of its range."""
    fields = option_fields(options_cls)
    names = [f.name for f, _, _ in fields]
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ValueError(f"task_options: {unknown} are not options of the task {task!r}; it has "
                         f"{sorted(names) or 'none'}")
    values = {f.name: convert_option(task, f, kind, optional, given[f.name]) for f, kind, optional in fields
              if f.name in given}
    return options_cls(**values)


class Task:
    """Imitation alone: no goal, no task reward. The base class of every task.

    The environment (wmimic.env.ImitationEnv) calls, per control step: :meth:`adjust_reference` on each reference
    state it computes (before its kinematics), :meth:`reward` after the imitation reward (the simulated state has
    its kinematics, com_pos and com_vel), :meth:`observe` for each observation it writes, :meth:`update` after the
    step's reward and termination, then :meth:`reset` for the worlds that restart. All of them run on the device
    without synchronizing with the host.
    """

    name = "none"
    Options: type = NoOptions
    """The task's settings: a frozen dataclass of :func:`option` fields, with their defaults
    (``EnvConfig.task_options`` overrides them; ``wmimic train`` has a flag for each)."""
    ROOT_ROT_FAIL: bool | None = None
    """The task's setting of DeepMimic's root-rotation failure, over the clip's (None: the clip's);
    ``EnvConfig.root_rot_fail`` overrides both."""
    LIBRARY: bool = False
    """Whether the task trains over a motion library (``--motion DIR``): it then handles each world's clip
    (TaskView.clips, clip_id, switch_clips). Imitation alone (the task none) always does."""
    METRICS: tuple[str, ...] = ()
    """The names of the metrics that :meth:`metrics` returns (averaged over the counted steps)."""
    EVENTS: tuple[str, ...] = ()
    """Metrics of :meth:`metrics` that are events (1 on the step they happen): wmimic eval reports ``<name>_rate``
    (the fraction of episodes in which it happened) and ``<name>_time_s`` (the mean time of its first occurrence,
    over those episodes) instead of a mean."""

    STATE: tuple[str, ...] = ()
    """The attributes (tensors) that hold the task's per-world state; :meth:`state_dict` saves them, with the
    random generator ``_gen`` of a task that draws goals."""

    def __init__(self, env, options: dict):
        self.env = env
        """The environment as tasks see it (wmimic.env.TaskView)."""
        self.options = make_options(self.name, self.Options, options)
        self._gen: torch.Generator | None = None

    @property
    def goal_dim(self) -> int:
        """The number of goal features appended to the observation."""
        return 0

    def describe(self) -> str:
        """Returns one line on what the task asks (wmimic train prints it): by default the first line of the
        class's docstring."""
        if self.name == "none":
            return "task none (imitation alone)"
        return f"task {self.name}: {(type(self).__doc__ or '').strip().splitlines()[0]}"

    def reset(self, mask: torch.Tensor):
        """New goals for the worlds in ``mask`` (N,) bool, which restart; runs before their reference is
        computed."""

    def adjust_reference(self, d, current: bool):
        """Changes the reference state in ``d`` (its qpos and qvel, as wmimic.reference_state wrote them) for the
        goal; ``current``: the reference at the episode's time (else a future target frame, computed after it)."""

    def reward(self) -> torch.Tensor | None:
        """Returns the task reward (N,) in [0, 1] of the state the step reached, or None (no task)."""
        return None

    def observe(self, obs: wp.array, col0: int):
        """Writes the goal features into ``obs`` (N, obs_dim) from column ``col0``."""

    def update(self):
        """Advances the goals by one control step (after the step's reward and termination)."""

    def metrics(self) -> tuple[dict[str, torch.Tensor], torch.Tensor | None]:
        """Returns the task's metrics of the last step, name -> (N,) per world, and the worlds (N,) bool whose step
        counts (None: all); wmimic eval averages them over the counted steps of the living worlds."""
        return {}, None

    def seed(self, seed: int):
        """Reseeds the task's random goals (the environment's ``seed`` calls it)."""

    def start_limit(self) -> float | None:
        """Returns the latest clip time [s] a restart may draw (None: the environment's own limit)."""
        return None

    def evaluation_goals(self, seconds: float):
        """Replaces random goals by a fixed schedule for evaluations of ``seconds`` (the same for every
        evaluation, so that they compare)."""

    def goal_frames(self) -> dict[str, torch.Tensor]:
        """Returns what a viewer should see of the goals now: name -> (N, ...) tensor (wmimic play records it each
        frame)."""
        return {}

    def visuals(self, goals: dict, xpos) -> list:
        """Returns what ``wmimic play`` draws of the goals (wmimic.usd.Arrow, Sphere), from :meth:`goal_frames`
        recorded per frame (``goals``: name -> (T, N, ...) array) and the bodies' positions ``xpos``
        (T, N, nbody, 3) [m]."""
        return []

    def describe_visuals(self) -> str:
        """Returns what :meth:`visuals` draws, for ``wmimic play``'s message (e.g. "the target as a sphere")."""
        return ""

    @classmethod
    def play_arguments(cls) -> dict[str, dict]:
        """``wmimic play``'s flags for this task's goals: flag -> argparse keyword arguments (each with a ``dest``
        of its own)."""
        return {}

    def play_goals(self, given: dict, seconds: float):
        """Sets the goals of a rollout of ``seconds`` from :meth:`play_arguments` given on the command line
        (dest -> value; empty: none given). The default: the evaluation's goals."""
        self.evaluation_goals(seconds)

    def state_dict(self) -> dict:
        """Returns everything that continues the goals exactly (host copies of :attr:`STATE`, and the generator's
        state)."""
        state = {k: getattr(self, k).cpu().clone() for k in self.STATE}
        if self._gen is not None:
            state["generator"] = self._gen.get_state()
        return state

    def load_state_dict(self, state: dict):
        """Restores a :meth:`state_dict`."""
        for k in self.STATE:
            getattr(self, k).copy_(state[k])
        if self._gen is not None:
            self._gen.set_state(state["generator"])

"""The task interface, and the task ``none`` (imitation alone), which every task extends."""

from __future__ import annotations

import torch
import warp as wp


class Task:
    """Imitation alone: no goal, no task reward. The base class of every task.

    The environment (wmimic.env.ImitationEnv) calls, per control step: :meth:`adjust_reference` on each reference
    state it computes (before its kinematics), :meth:`reward` after the imitation reward (the simulated state has
    its kinematics, com_pos and com_vel), :meth:`observe` for each observation it writes, :meth:`update` after the
    step's reward and termination, then :meth:`reset` for the worlds that restart. All of them run on the device
    without synchronizing with the host.
    """

    name = "none"
    OPTIONS: dict = {}
    """The task's settings and their defaults (``EnvConfig.task_options`` overrides them)."""
    ROOT_ROT_FAIL: bool | None = None
    """The task's setting of DeepMimic's root-rotation failure, over the clip's (None: the clip's);
    ``EnvConfig.root_rot_fail`` overrides both."""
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
        unknown = sorted(set(options) - set(self.OPTIONS))
        if unknown:
            raise ValueError(f"task_options: {unknown} are not options of the task {self.name!r}; it has "
                             f"{sorted(self.OPTIONS) or 'none'}")
        self.env = env
        self.options = {**self.OPTIONS, **options}
        self._gen: torch.Generator | None = None

    @property
    def goal_dim(self) -> int:
        """The number of goal features appended to the observation."""
        return 0

    def describe(self) -> str:
        """Returns one line on what the task asks (wmimic train prints it)."""
        return "task none (imitation alone)"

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

"""Tasks: goals that a policy pursues while it imitates a clip (DeepMimic's section 7, "task adaptation").

A task owns its per-world goal state, the goal features appended to the observation, its reward (a Warp kernel),
its metrics and its share of the checkpoint (:class:`wmimic.tasks.base.Task` lists the hooks and when the
environment calls them). The reward of a step is DeepMimic's blend ``w_I r_imitation + w_G r_task``
(``EnvConfig.imitation_weight`` and ``task_weight``, 0.7 and 0.3); the task ``none`` is imitation alone.

Adding a task is one module (a subclass of Task with its Options dataclass) and one entry in :data:`TASKS`: the
command line's ``--task`` choices and option flags, evaluation metrics and play's visuals come from the class.
"""

from __future__ import annotations

from wmimic.tasks.base import Task
from wmimic.tasks.heading import HeadingTask
from wmimic.tasks.strike import StrikeTask

TASKS: dict[str, type[Task]] = {"none": Task, "heading": HeadingTask, "strike": StrikeTask}
"""Task name (``wmimic train --task NAME``) -> its class."""


def make_task(name: str, env, options: dict | None = None) -> Task:
    """Returns the task ``name`` of ``env`` (an ImitationEnv whose worlds and reference are allocated) with
    ``options`` (the task class's settings; see its ``Options``); raises ValueError for an unknown name."""
    if name not in TASKS:
        raise ValueError(f"task: {name!r} is not a task; expected one of {sorted(TASKS)}")
    return TASKS[name](env, dict(options or {}))


__all__ = ["TASKS", "HeadingTask", "StrikeTask", "Task", "make_task"]

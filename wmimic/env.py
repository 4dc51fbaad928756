"""The batched imitation environment: DeepMimic's motion imitation task for all worlds at once, on the device.

:class:`ImitationEnv` is a ``VecEnv``-style environment over torch tensors on its device (its docstring gives the
interface, observation, action and termination); :class:`EnvConfig` holds its settings. Reference State
Initialization draws each episode's start time from the clip; Early Termination ends it on a fall. On CUDA the
substep loop is one captured graph and a step never synchronizes with the host; on the CPU MuJoCo C may step the
physics while PD control, the reference, reward, observation and resets stay Warp kernels.
"""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np
import torch
import warp as wp
from mujoco import rollout as _rollout

from wmimic.collision_driver import collision
from wmimic.control import control_step, pd_control
from wmimic.character import character_file
from wmimic.io import make_data, put_model
from wmimic.mjcf import load_mjcf
from wmimic.kernels import env as _env
from wmimic.motion import Motion, MotionLibrary, Termination, load_clips
from wmimic.terrain import add_terrain, parse_terrain, scan_points, terrain_boxes, terrain_struct
from wmimic.reference import reference_state
from wmimic.reward import REWARD_TERMS, imitation_reward, reward_buffers, root_body
from wmimic.smooth import com_pos, com_vel, kinematics
from wmimic.tasks import TASKS, make_task

TILE = (6.0, 3.0)
"""The terrain's tile size along x (a level) and y (a sub-terrain's row) [m]."""


@dataclasses.dataclass
class EnvConfig:
    """Settings of :class:`ImitationEnv`."""

    motion: str = "walk"
    """Clip: a shipped name or a path (.npz, or a DeepMimic .txt/.json)."""
    character: str = ""
    """MJCF file of the character, or a shipped character's name (wmimic.character.character_file); the shipped humanoid
    when empty."""
    num_envs: int = 16
    """Number of worlds."""
    control_hz: float = 30.0
    """Policy rate [Hz] (DeepMimic's 30 Hz); the substeps per control step follow from the MJCF timestep."""
    time_limit: float = 20.0
    """Longest episode [s] (DeepMimic anneals from 0.5 s to 20 s; the learner may change it between iterations)."""
    reward_preset: str = "deepmimic"
    """Imitation reward preset: deepmimic or paper (wmimic.reward)."""
    fall_contacts: tuple[str, ...] | None = None
    """Bodies whose ground contact is a fall, overriding the clip's setting (``()``: contact never ends an episode);
    None: the clip's (wmimic.motion.Termination)."""
    root_rot_fail: bool | None = None
    """DeepMimic's root-rotation failure, overriding the clip's setting; None: the clip's."""
    obs: str = "tracking"
    """Observation: ``tracking`` (DeepMimic's plus future reference frames as targets) or ``deepmimic``."""
    target_steps: tuple[int, ...] = (1, 10)
    """Control steps ahead of each target frame of the ``tracking`` observation."""
    action_scale: float = 1.0
    """PD target [rad] per unit of normalized action."""
    residual: bool = True
    """Targets relative to the reference pose of the step (target = reference + scale action); False gives
    DeepMimic's absolute targets (target = scale action). Residual targets start from the reference's PD tracking,
    so early learning starts from tracking the clip (bench/env_cpu.py compares the two)."""
    task: str = "none"
    """Goal on top of imitation, a name in ``wmimic.tasks.TASKS``: ``none`` (imitation alone), ``heading``
    (DeepMimic's target-heading task) or ``strike`` (hit a target)."""
    task_options: dict = dataclasses.field(default_factory=dict)
    """Settings of the task (fields of its ``Options``, e.g. ``{"speed": [1.0, 1.4]}`` for heading)."""
    imitation_weight: float = 0.7
    """w_I of DeepMimic's blend r = w_I r_imitation + w_G r_task, with a task (the task none uses r_imitation)."""
    task_weight: float = 0.3
    """w_G of the blend."""
    terrain: str = ""
    """Sub-terrains to imitate over (wmimic.terrain.SUBTERRAINS, comma-separated: a row of tiles each, along +x by
    rising difficulty from the clip's start); empty: the flat floor. The reference root follows the terrain's
    height, and the observation gains the height scan (wmimic.terrain.scan_points)."""
    terrain_levels: int = 5
    """Tiles per sub-terrain, difficulty 0 to 1."""
    terrain_curriculum: bool = False
    """Each world starts on a tile of its row (world i on sub-terrain i mod their number): False, a level drawn at
    random at every restart; True, level 0 first, then one harder after an episode that walked more than half its
    tile (Isaac Lab's promotion rule) and one easier after a fall (:meth:`ImitationEnv.terrain_levels`)."""
    physics: str = "auto"
    """Who integrates the substeps: "warp" (wmimic's kernels, any device), "mujoco" (MuJoCo C through
    mujoco.rollout on all CPU cores, CPU device only: the same MJCF, PD kernel and substeps, the simulator wmimic is
    checked against, faster on the CPU than Warp's single-threaded CPU kernels, bench/env_cpu.py), or "auto": warp
    on CUDA, mujoco on the CPU."""


class TaskView:
    """What a task (wmimic.tasks) sees of its environment, read-only: the sizes and devices, the character and its
    clip, the simulated Data ``d`` (whose kinematics, com_pos and com_vel are current when the task's reward runs)
    and the episode clocks."""

    def __init__(self, env: ImitationEnv):
        self._env = env

    num_envs = property(lambda self: self._env.num_envs, doc="Worlds N.")
    device = property(lambda self: self._env.device, doc="The Warp device.")
    torch_device = property(lambda self: self._env.torch_device, doc="The torch device of the tensors.")
    dt = property(lambda self: self._env.dt, doc="The control step [s].")
    base_seed = property(lambda self: self._env.base_seed, doc="The environment's seed, for the task's own draws.")
    mjm = property(lambda self: self._env.mjm, doc="The character's MjModel.")
    m = property(lambda self: self._env.m, doc="The character's Model.")
    d = property(lambda self: self._env.d, doc="The simulated Data (N worlds).")
    motion = property(lambda self: self._env.motion, doc="The reference clip (wmimic.motion.Motion).")
    root = property(lambda self: self._env._root, doc="The root body's index.")
    episode_time = property(lambda self: self._env._episode_time, doc="Seconds since each world's restart (N,).")
    clip_time = property(lambda self: self._env._wp["clip_time"],
                         doc="Each world's time in the clip [s] (N,), a Warp array (for kernels).")
    clips = property(lambda self: self._env.clips.clips, doc="The clips (one, or a library's).")
    clip_id = property(lambda self: self._env._clip_id, doc="Each world's clip in ``clips`` (N,) int32 (read it).")

    def switch_clips(self, mask: torch.Tensor, clips: torch.Tensor):
        """Moves the worlds of ``mask`` onto ``clips`` at their phase-matched frames (ImitationEnv.switch_clips)."""
        self._env.switch_clips(mask, clips)


class ImitationEnv:
    """DeepMimic's imitation task over ``cfg.num_envs`` worlds on ``device`` (a Warp device name).

    Interface (``VecEnv`` style, torch tensors on the env's device, ``N = num_envs``):

    - ``reset() -> obs``: every world restarts (Reference State Initialization); ``obs`` is (N, obs_dim).
    - ``step(actions) -> obs, reward, done, info``: ``actions`` (N, action_dim) in normalized units (see below);
      ``reward`` (N,) the imitation reward (with a task, DeepMimic's blend ``w_I r_imitation + w_G r_task``), 0 for a
      world that fell this step; ``done`` (N,) bool. Finished worlds restart at once, so ``obs`` is their new first
      observation; ``info["final_obs"]`` (N, obs_dim) holds the last observation before any restart (to bootstrap
      timeouts), ``info["fall"]`` and ``info["timeout"]`` (N,) bool tell why a world finished,
      ``info["episode_length"]`` (N,) its length in steps, ``info["terms"]`` the reward terms (N,) each (pose, vel,
      end_eff, root, com; ``imitation``, their weighted total; ``task``, the task reward, with a task);
      ``info["clip_done"]`` (N,) bool marks worlds that reached the end of a clip that does not loop (a terminal state:
      no bootstrap, no fall); ``info["end_kind"]`` (N,) int says why a world finished (``kernels.env.EndKind``),
      ``info["end_body"]`` the first fall-set body touching the ground (or -1), ``info["root_angle"]`` [rad] the
      root's rotation from the reference root's (see :func:`wmimic.evaluation.describe_end`).
    - ``state_dict()`` / ``load_state_dict(state)``: everything a run needs to continue exactly (physics state, episode
      clocks, the random generator); ``obs`` the current observations.

    Observation (``EnvConfig.obs``). ``deepmimic`` (obs_dim = 2 + 15 (nbody - 1), 227 for the humanoid): the clip phase
    in [0, 1), the root height, then per body (in body order, world body excluded) its position relative to the root,
    its rotation as two axes (x and z of its frame) and its linear and angular velocities, all in the root's heading
    frame. ``tracking`` appends, for each of ``EnvConfig.target_steps`` (control steps ahead, 1 and 10 by default), the
    reference at that time as a target (9 nbody values, 144 for the humanoid): the reference root's position and
    rotation relative to the simulated root in its heading frame, which shows the policy how far the clip has drifted
    from it, and the reference pose relative to its own root (kernels/env.py). 515 values in all. A task appends its
    goal features (wmimic.tasks; 3 for heading).

    Action (action_dim = m.nact, 28 for the humanoid): PD targets (a rotation vector per ball joint, an angle per hinge,
    in joint order) in normalized units: by default (``residual``) the reference pose at the step's start plus
    ``action_scale`` * action, ``action_scale`` = 1 rad; with ``residual=False`` DeepMimic's absolute targets, target =
    ``action_scale`` * action. PD control (wmimic.control) runs every physics substep of the control step.

    Physics (``EnvConfig.physics``): on CUDA wmimic's Warp kernels; on the CPU by default MuJoCo C itself (the reference
    wmimic's step matches, tests/test_contact.py), which steps all worlds on all cores while the PD control, reference
    motion, reward, observation and resets stay Warp kernels. Both run the same MJCF, PD torques and 600 Hz substeps;
    the ground-contact flag for termination comes from the state at the end of the control step.

    Episodes start at a clip time drawn uniformly (RSI; ``reset(start_times)`` gives fixed ones, for evaluation) and end
    on a fall, at the time limit, or at the end of a clip that does not loop. A fall is a ground contact of a body in
    the fall set, a root rotation more than 90 degrees from the reference root's (DeepMimic's root-rotation failure), or
    a non-finite state; the fall set and the root-rotation failure come from the clip (wmimic.motion.Termination:
    DeepMimic's per-skill settings) unless EnvConfig overrides them, and a clip that names no set uses the bodies the
    character flags with ``fall_contact`` (the humanoid's: every body but the feet). Falls and timeouts are told apart
    so that the learner bootstraps timeouts. On CUDA the substep loop is one captured graph and a step never
    synchronizes with the host.
    """

    def __init__(self, cfg: EnvConfig, device: str | None = None, seed: int = 0):
        self.cfg = cfg
        self.base_seed = seed
        """The seed the environment was built with (tasks derive their generators' seeds from it)."""
        mjm = load_mjcf(character_file(cfg.character))
        self.terrain_boxes = []
        """The terrain's boxes (wmimic.terrain.Box), none on the flat floor."""
        kinds = parse_terrain(cfg.terrain) if cfg.terrain else ()
        if kinds:
            self.terrain_boxes = terrain_boxes(kinds, cfg.terrain_levels, TILE)
            mjm = add_terrain(character_file(cfg.character), self.terrain_boxes)
        self.mjm = mjm
        self.m = m = put_model(mjm, device=device)
        self.device = m.device
        self.torch_device = wp.device_to_torch(m.device)
        self.clips: Motion | MotionLibrary = load_clips(cfg.motion, m)
        """The reference: one clip, or a library of clips each world draws one of (:meth:`clip_weights`)."""
        self.nclip = len(self.clips.clips)
        if m.nact == 0 or m.pd_missing:
            raise ValueError(f"{mjm.names[:40]!r}...: the character needs PD-driven joints ({m.pd_missing})")
        n = self.num_envs = cfg.num_envs
        self.nsubstep = max(1, round(1.0 / (cfg.control_hz * m.opt_timestep)))
        self.dt = self.nsubstep * m.opt_timestep
        self.d = make_data(m, n)
        self.d_ref = make_data(m, n)
        if cfg.obs not in ("tracking", "deepmimic"):
            raise ValueError(f"obs: {cfg.obs!r}, expected tracking or deepmimic")
        if cfg.obs == "tracking" and (not cfg.target_steps or min(cfg.target_steps) < 1):
            raise ValueError(f"target_steps: {cfg.target_steps}, expected one or more positive step counts")
        targets = cfg.target_steps if cfg.obs == "tracking" else ()
        self._base_dim = 2 + 15 * (m.nbody - 1)
        self._scan_col = self._base_dim + 9 * m.nbody * len(targets)
        self._terrain = None
        npoint = 0
        if cfg.terrain:
            if not all(c.free_root for c in self.clips.clips):
                raise ValueError(f"terrain {cfg.terrain}: the reference follows the terrain through a free root; "
                                 f"the clip has none")
            points = scan_points()
            npoint = len(points)
            self._terrain = terrain_struct(self.terrain_boxes, m.device, float(m.ground_height))
            self._scan_points = wp.array(points, dtype=wp.vec2, device=m.device)
            if cfg.task != "none" and cfg.terrain_curriculum:
                raise ValueError(f"task {cfg.task}: the terrain curriculum promotes a world that walked half its tile "
                                 "along the clip's way, which a task's goals do not keep to; give a task terrain "
                                 "without --terrain-curriculum")
        self._nrow = max(len(kinds), 1)
        td = self.torch_device
        self._row = torch.arange(n, device=td) % self._nrow
        """Per world: its sub-terrain (row of tiles)."""
        self._level = torch.zeros(n, dtype=torch.int64, device=td)
        """Per world: its tile's difficulty level (column)."""
        self._offset = torch.zeros(n, 2, device=td)
        """Per world: where its reference is moved to, the near middle of its tile [m] (from its row and level,
        :meth:`_place_worlds`)."""
        self._goal_col = self._scan_col + npoint
        self.action_dim = m.nact
        self.d_target = [make_data(m, n) for _ in targets]
        self._target_steps = tuple(targets)
        self._root = root_body(m)
        self._gen = torch.Generator(device=self.torch_device).manual_seed(seed)
        self._clip_dur = torch.tensor([c.duration for c in self.clips.clips], dtype=torch.float32, device=td)
        self._clip_loops = torch.tensor([c.loop == "wrap" for c in self.clips.clips], device=td)
        self._clip_id = torch.zeros(n, dtype=torch.int32, device=td)
        self._clip_end = torch.zeros(n, device=td)
        """Per world: the clip time its episode ends at (its clip's duration), 0 for a looping clip (from its clip,
        :meth:`_place_worlds`)."""
        self._cell = torch.zeros(n, dtype=torch.int64, device=td)
        """Per world: its clip and start phase bin, clip * PHASE_BINS + bin (a library's draw)."""
        self._clip_episodes = torch.zeros(self.nclip * self.PHASE_BINS, dtype=torch.float64, device=td)
        self._clip_falls = torch.zeros(self.nclip * self.PHASE_BINS, dtype=torch.float64, device=td)
        base = torch.tensor(getattr(self.clips, "weights", (1.0,)), dtype=torch.float64, device=td)
        self._clip_base = (base / base.sum()).repeat_interleave(self.PHASE_BINS)
        self._t0 = torch.zeros(n, device=td)
        self._episode_time = torch.zeros(n, device=td)
        if min(cfg.imitation_weight, cfg.task_weight) < 0 or not cfg.imitation_weight + cfg.task_weight > 0:
            raise ValueError(f"imitation_weight {cfg.imitation_weight} and task_weight {cfg.task_weight} must not be "
                             f"negative, and not both 0")
        if self.nclip > 1 and cfg.obs != "tracking":
            raise ValueError(f"obs {cfg.obs}: a library of {self.nclip} clips needs the tracking observation, whose "
                             f"targets tell the policy which clip to follow")
        if self.nclip > 1 and cfg.task != "none" and cfg.task in TASKS and not TASKS[cfg.task].LIBRARY:
            raise ValueError(f"task {cfg.task}: it trains on one clip; --motion {cfg.motion} is a library of "
                             f"{self.nclip} clips (the tasks that steer over a library: "
                             f"{', '.join(k for k, t in TASKS.items() if t.LIBRARY)})")
        self._match = None
        """A library's phase-matched frames, (nclip, nclip, most frames) long: made by :meth:`switch_clips`."""
        self.task = make_task(cfg.task, TaskView(self), cfg.task_options)
        """The goal (wmimic.tasks); the task ``none`` is imitation alone."""
        self.obs_dim = self._goal_col + self.task.goal_dim
        self.reward_max = 1.0 if cfg.task == "none" else cfg.imitation_weight + cfg.task_weight
        """The largest reward of a step (normalized returns divide by it)."""
        self.terminations = tuple(self._termination(cfg, m, c.termination) for c in self.clips.clips)
        """Each clip's termination (a library's clips may differ: a cartwheel's hands may touch the ground)."""
        self.termination = self.terminations[0]
        """The clip's termination (a library's first clip's; ``terminations`` has each clip's)."""
        names = m.body_names
        falls = np.array([[b > 0 and names[b] in t.fall_contacts for b in range(m.nbody)] for t in self.terminations])
        self.fall_bodies = falls[0]
        """Bodies whose ground contact is a fall (nbody,) bool (a library's first clip's)."""
        self._fall = wp.array(falls.astype(np.int32), dtype=int, device=m.device)
        self._root_rot = wp.array([int(t.root_rot_fail) for t in self.terminations], dtype=int, device=m.device)
        self._clip_time = torch.zeros(n, device=td)
        self._phase = torch.zeros(n, device=td)
        self._steps = torch.zeros(n, dtype=torch.int64, device=td)
        self._action = torch.zeros(n, m.nact, device=td)
        self._policy_action = torch.zeros(n, m.nact, device=td)
        self._obs = torch.zeros(n, self.obs_dim, device=td)
        self._final_obs = torch.zeros(n, self.obs_dim, device=td)
        self._done = torch.zeros(n, dtype=torch.int32, device=td)
        self._fall_flag = torch.zeros(n, dtype=torch.int32, device=td)
        self._timeout = torch.zeros(n, dtype=torch.int32, device=td)
        self._clip_done = torch.zeros(n, dtype=torch.int32, device=td)
        self._end_kind = torch.zeros(n, dtype=torch.int32, device=td)
        self._end_body = torch.zeros(n, dtype=torch.int32, device=td)
        self._root_angle = torch.zeros(n, device=td)
        self._target_time = torch.zeros(n, device=td)
        self._wp = {k: wp.from_torch(v) for k, v in (
            ("episode_time", self._episode_time), ("clip_time", self._clip_time), ("phase", self._phase),
            ("action", self._action), ("policy_action", self._policy_action), ("obs", self._obs),
            ("final_obs", self._final_obs), ("done", self._done), ("fall", self._fall_flag),
            ("timeout", self._timeout), ("clip_done", self._clip_done), ("target_time", self._target_time),
            ("end_kind", self._end_kind), ("end_body", self._end_body), ("root_angle", self._root_angle),
            ("clip_id", self._clip_id), ("clip_end", self._clip_end))}
        self._wp["offset"] = wp.from_torch(self._offset, dtype=wp.vec2)
        self.restarts = True
        """Finished worlds restart (RSI) at once; False: they play on from where they ended (``wmimic play``)."""
        self._reward = reward_buffers(m, n)
        self._reward_t = {k: wp.to_torch(v) for k, v in self._reward.items() if k != "com_delta"}
        self._graph = None
        if cfg.physics not in ("auto", "warp", "mujoco"):
            raise ValueError(f"physics: {cfg.physics!r}, expected auto, warp or mujoco")
        cpu = not wp.get_device(self.device).is_cuda
        self.physics = ("mujoco" if cpu else "warp") if cfg.physics == "auto" else cfg.physics
        if self.physics == "mujoco":
            if not cpu:
                raise ValueError(f"physics='mujoco' steps on the CPU; the env's device is {self.device}")
            self._mj_init()

    @property
    def motion(self) -> Motion:
        """The reference clip; for a library, an error (its clips are ``clips.clips``)."""
        if self.nclip > 1:
            raise ValueError(f"--motion {self.cfg.motion} is a library of {self.nclip} clips "
                             f"({', '.join(self.clips.names)}), not one clip")
        return self.clips.clips[0]

    def cell_weights(self) -> torch.Tensor:
        """The chance of each (clip, start phase bin) being drawn at a restart of a library (nclip * PHASE_BINS,):
        half the clips' base weights (a manifest's ``weight``, else equal) spread over their bins, half in
        proportion to the base weight times the failure rate of the episodes that started there, (falls + 1) /
        (episodes + 2) (each count decaying by ``CLIP_DECAY`` per control step), so that the clips and phases
        which fail more are drawn more (adaptive sampling, as mjlab's tracking command and PHC's hard-negative
        mining do)."""
        rate = self._clip_base * (self._clip_falls + 1.0) / (self._clip_episodes + 2.0)
        return 0.5 * self._clip_base / self.PHASE_BINS + 0.5 * rate / rate.sum()

    def clip_weights(self) -> torch.Tensor:
        """The chance of each clip being drawn at a restart (nclip,): :meth:`cell_weights` summed over its bins."""
        return self.cell_weights().reshape(self.nclip, self.PHASE_BINS).sum(1)

    PHASE_BINS = 8
    """Start phase bins per clip of a library's adaptive draw."""

    CLIP_DECAY = 0.99
    """Decay of the clips' episode and fall counts per control step (about the last hundred steps' episode ends
    count: a few iterations)."""

    def sampling_metrics(self) -> dict:
        """What the adaptive starts are doing, for the training log: a library's clip chances
        (``clip_weight/<clip>``) and the worlds' mean terrain level (``terrain_level``); empty for neither."""
        out = {}
        if self.nclip > 1:
            out.update({f"clip_weight/{name}": float(w) for name, w in zip(self.clips.names,
                                                                          self.clip_weights().tolist())})
        if self._terrain is not None:
            out["terrain_level"] = float(self._level.double().mean())  # the tile index, 0 to levels - 1
        return out

    def switch_clips(self, mask: torch.Tensor, clips: torch.Tensor):
        """Moves each world of ``mask`` (N,) bool whose clip differs from ``clips`` (N,) onto that clip, at the frame
        of it whose joint pose is nearest the frame its clip is at now (wmimic.motion.phase_match; the tables are made
        on the first call), keeping its episode clock: the reference goes on from a matching pose, so a steering task
        can change gait mid-stride. Nothing for one clip."""
        if self.nclip == 1:
            return
        td = self.torch_device
        if self._match is None:
            from wmimic.motion import phase_match

            most = max(c.nframe for c in self.clips.clips)
            match = np.zeros((self.nclip, self.nclip, most), dtype=np.int64)
            times = np.full((self.nclip, most), np.inf)
            for a, ca in enumerate(self.clips.clips):
                times[a, :ca.nframe] = ca.frame_times
                for b, cb in enumerate(self.clips.clips):
                    match[a, b, :ca.nframe] = phase_match(ca, cb, self.m)
            self._match = torch.as_tensor(match, device=td)
            self._frame_times = torch.as_tensor(times, dtype=torch.float32, device=td)
        cur = self._clip_id.long()
        new = clips.to(td).long()
        change = mask.to(td) & (new != cur)
        now = self._t0 + self._episode_time  # the clip time (also of a world restarting, before its reference)
        dur = self._clip_dur[cur]
        t = torch.where(self._clip_loops[cur], torch.remainder(now, dur), torch.minimum(now.clamp(min=0.0), dur))
        frame = torch.argmin(torch.abs(self._frame_times[cur] - t[:, None]), dim=1)  # the nearest frame now
        start = self._frame_times[new, self._match[cur, new, frame]]
        self._t0.copy_(torch.where(change, start - self._episode_time, self._t0))
        self._clip_id.copy_(torch.where(change, new, cur).to(torch.int32))
        self._place_worlds()

    def clip_of_worlds(self) -> torch.Tensor:
        """Each world's clip in ``clips.clips`` (num_envs,) int32, a copy."""
        return self._clip_id.clone()

    # -- helpers -------------------------------------------------------------------------------------------

    def _termination(self, cfg: EnvConfig, m, clip: Termination) -> Termination:
        """A clip's termination settings (``clip``) with the task's and the config's overrides, fall bodies
        resolved to names."""
        contacts = cfg.fall_contacts if cfg.fall_contacts is not None else clip.fall_contacts
        names = m.body_names
        if contacts is None:
            flags = m.body_fallcontact.numpy()
            contacts = tuple(names[b] for b in range(1, m.nbody) if flags[b])
        unknown = [b for b in contacts if b not in names[1:]]
        if unknown:
            raise ValueError(f"fall_contacts: no bodies {unknown} in the character; it has {names[1:]}")
        rot = cfg.root_rot_fail
        if rot is None:
            rot = clip.root_rot_fail if self.task.ROOT_ROT_FAIL is None else self.task.ROOT_ROT_FAIL
        return Termination(fall_contacts=tuple(contacts), root_rot_fail=bool(rot))

    def _set_clip_time(self):
        self._clip_time.copy_(self._t0 + self._episode_time)
        if self.nclip == 1:
            dur = float(self.motion.duration)
            if self.motion.loop == "wrap":
                self._phase.copy_(torch.remainder(self._clip_time, dur) / dur)
            else:
                self._phase.copy_(torch.clamp(self._clip_time / dur, 0.0, 1.0))
        else:
            dur = self._clip_dur[self._clip_id]
            self._phase.copy_(torch.where(self._clip_loops[self._clip_id], torch.remainder(self._clip_time, dur) / dur,
                                          torch.clamp(self._clip_time / dur, 0.0, 1.0)))
        self._reference(self.d_ref, "clip_time", current=True)
        for k, d_target in zip(self._target_steps, self.d_target):
            torch.add(self._clip_time, k * self.dt, out=self._target_time)
            self._reference(d_target, "target_time", current=False)

    def _reference(self, d, time: str, current: bool):
        """The reference at the clip times ``self._wp[time]`` into ``d``: the clip's state, moved onto the world's
        tile, turned by the task (``current``: the step's own reference, which resets the task's anchors), raised
        onto the terrain, and its kinematics."""
        reference_state(self.m, d, self.clips, self._wp[time], self._wp["clip_id"])
        self._over_terrain(d, lift=False)
        self.task.adjust_reference(d, current=current)
        self._over_terrain(d, lift=True)
        kinematics(self.m, d)

    def _place_worlds(self):
        """Each world's clip end (from its clip) and its tile's offset (from its row and level)."""
        dur = self._clip_dur[self._clip_id]
        self._clip_end.copy_(torch.where(self._clip_loops[self._clip_id], torch.zeros_like(dur), dur))
        if self._terrain is not None:
            self._offset[:, 0] = self._level * TILE[0]
            self._offset[:, 1] = (self._row - self._nrow / 2) * TILE[1] + TILE[1] / 2

    def _over_terrain(self, d, lift: bool):
        """The reference in ``d`` over terrain, in two parts around the task's turn of it: first moved onto the
        world's tile (kernels/env.onto_tile), so that a task anchors it where the world is, then (``lift``) raised
        onto the terrain under its root (kernels/env.terrain_reference); nothing on a flat floor."""
        if self._terrain is None:
            return
        if lift:
            wp.launch(_env.terrain_reference, dim=self.num_envs, inputs=[self._terrain], outputs=[d.qpos],
                      device=self.m.device)
        else:
            wp.launch(_env.onto_tile, dim=self.num_envs, inputs=[self._wp["offset"]], outputs=[d.qpos],
                      device=self.m.device)

    def terrain_levels(self, done: torch.Tensor, fell: torch.Tensor, root_x: torch.Tensor) -> torch.Tensor:
        """The worlds' next tile levels (num_envs,) under the curriculum: one harder where an episode ended
        (``done``) without a fall having walked more than half a tile's length from the tile's near edge (root x;
        Isaac Lab's promotion rule), one easier where it ended in a fall (in place of Isaac Lab's "less than half
        the commanded distance": a clip commands none), within [0, levels - 1]."""
        crossed = done & ~fell & (root_x - self._level.double() * TILE[0] >= TILE[0] / 2)
        step = crossed.long() - (done & fell).long()
        return (self._level + step).clamp(0, self.cfg.terrain_levels - 1)

    def _observe(self, out: str, fresh: bool = False):
        """The observation into ``out``; ``fresh``: d's kinematics, com_pos and com_vel are of its current state
        already (as after the reward), else they are computed first."""
        m, d = self.m, self.d
        if not fresh:
            kinematics(m, d)
            com_pos(m, d)
            com_vel(m, d)
        wp.launch(_env.observation, dim=self.num_envs,
                  inputs=[m.nbody, self._root, m.ground_height, m.body_rootid, d.xpos, d.xquat, d.subtree_com,
                          d.cvel, self._wp["phase"]],
                  outputs=[self._wp[out]], device=m.device)
        for i, d_target in enumerate(self.d_target):
            wp.launch(_env.target_observation, dim=self.num_envs,
                      inputs=[m.nbody, self._root, self._base_dim + 9 * m.nbody * i, d.xpos, d.xquat,
                              d_target.xpos, d_target.xquat],
                      outputs=[self._wp[out]], device=m.device)
        if self._terrain is not None:
            wp.launch(_env.scan_observation, dim=(self.num_envs, self._scan_points.shape[0]),
                      inputs=[self._terrain, self._root, self._scan_col, self._scan_points, d.xpos, d.xquat],
                      outputs=[self._wp[out]], device=m.device)
        self.task.observe(self._wp[out], self._goal_col)

    def _restart(self, mask: torch.Tensor, start_times: torch.Tensor | None = None, clips: torch.Tensor | None = None):
        """RSI for the worlds in ``mask`` (N,) bool; ``start_times`` (N,) [s] replaces the random draw, and for a
        library ``clips`` (N,) the draw of each world's clip (:meth:`clip_weights`)."""
        bins = None
        if self.nclip > 1:
            if clips is None:
                cells = torch.multinomial(self.cell_weights(), self.num_envs, replacement=True, generator=self._gen)
                clips, bins = cells // self.PHASE_BINS, cells % self.PHASE_BINS
            self._clip_id.copy_(torch.where(mask, clips.to(self.torch_device, torch.int32), self._clip_id))
        self._place_worlds()  # the clip ends (the tiles again below, once their levels are drawn)
        dur = self._clip_dur[self._clip_id]
        if start_times is None:
            draw = torch.rand(self.num_envs, generator=self._gen, device=self.torch_device)
            if self.nclip == 1:
                draw *= float(self.motion.duration)
            elif bins is None:  # the clips were given
                draw *= dur
            else:  # within the drawn phase bin
                draw = (draw + bins) / self.PHASE_BINS * dur
        else:
            draw = start_times.to(self.torch_device, torch.float32)
        # a clip that does not loop: leave at least one control step
        if self.nclip == 1:
            if self.motion.loop != "wrap":
                draw = draw.clamp(max=max(0.0, float(self.motion.duration) - self.dt))
        else:
            draw = torch.where(self._clip_end > 0.0, torch.minimum(draw, (self._clip_end - self.dt).clamp(min=0.0)),
                               draw)
        limit = self.task.start_limit()
        if limit is not None:
            draw = draw.clamp(max=limit)
        self._t0.copy_(torch.where(mask, draw, self._t0))
        if self._terrain is not None:
            if start_times is not None:  # an evaluation: rows, then levels, one after another over the worlds
                level = torch.arange(self.num_envs, device=self.torch_device) // self._nrow % self.cfg.terrain_levels
            elif self.cfg.terrain_curriculum:
                level = self._level
            else:
                level = torch.randint(self.cfg.terrain_levels, (self.num_envs,), generator=self._gen,
                                      device=self.torch_device)
            self._level.copy_(torch.where(mask, level, self._level))
            self._place_worlds()
        if self.nclip > 1:
            phase = torch.clamp(self._t0 / self._clip_dur[self._clip_id], 0.0, 1.0)
            start_bin = torch.clamp((phase * self.PHASE_BINS).long(), max=self.PHASE_BINS - 1)
            self._cell.copy_(self._clip_id.long() * self.PHASE_BINS + start_bin)
        self._episode_time.masked_fill_(mask, 0.0)
        self._steps.masked_fill_(mask, 0)
        self.task.reset(mask)
        self._set_clip_time()
        self._done.copy_(mask.to(torch.int32))
        m, d = self.m, self.d
        wp.launch(_env.reset_worlds, dim=self.num_envs,
                  inputs=[m.nq, m.nv, self._wp["done"], self.d_ref.qpos, self.d_ref.qvel],
                  outputs=[d.qpos, d.qvel, d.qacc_warmstart], device=m.device)

    def _mj_init(self):
        mjm, n = self.mjm, self.num_envs
        ns = mujoco.mj_stateSize(mjm, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        nthread = max(1, min(cores, n))
        self._mj_rollout = _rollout.Rollout(nthread=nthread)
        self._mj_models = [mjm] * n
        self._mj_datas = [mujoco.MjData(mjm) for _ in range(nthread)]
        self._mj_state0 = np.zeros((n, ns))
        self._mj_state = np.zeros((n, 1, ns))
        self._mj_ctrl = np.zeros((n, 1, mjm.nu))
        self._mj_sensor = np.zeros((n, 1, mjm.nsensordata))
        self._mj_warm = np.zeros((n, mjm.nv))
        # mjSTATE_FULLPHYSICS starts with time, qpos, qvel
        self._mj_q = slice(1, 1 + mjm.nq)
        self._mj_v = slice(1 + mjm.nq, 1 + mjm.nq + mjm.nv)

    def _mj_substeps(self):
        """The control step's substeps in MuJoCo C: PD torques from wmimic's kernel, then one mj_step per world."""
        m, d = self.m, self.d
        qpos, qvel, ctrl = d.qpos.numpy(), d.qvel.numpy(), d.ctrl.numpy()  # views of the CPU arrays
        s0 = self._mj_state0
        s0[:, self._mj_q] = qpos
        s0[:, self._mj_v] = qvel
        warm, h = self._mj_warm, self.m.opt_timestep
        warm[:] = d.qacc_warmstart.numpy()
        for _ in range(self.nsubstep):
            pd_control(m, d, self._wp["action"])
            self._mj_ctrl[:, 0] = ctrl
            self._mj_rollout.rollout(self._mj_models, self._mj_datas, s0, self._mj_ctrl, nstep=1,
                                     initial_warmstart=warm, skip_checks=True, state=self._mj_state,
                                     sensordata=self._mj_sensor)
            # the next warm start: this substep's acceleration, from the velocity change (every world gets its
            # own, whichever thread steps it, so runs are reproducible)
            np.subtract(self._mj_state[:, 0, self._mj_v], s0[:, self._mj_v], out=warm)
            warm /= h
            s0[:] = self._mj_state[:, 0]
            qpos[:] = s0[:, self._mj_q]
        qvel[:] = s0[:, self._mj_v]
        d.qacc_warmstart.numpy()[:] = warm

    def _substeps(self):
        if self.physics == "mujoco":
            self._mj_substeps()
            return
        if self._graph is not None:
            wp.capture_launch(self._graph)
            return
        if wp.get_device(self.device).is_cuda:
            control_step(self.m, self.d, self._wp["action"], self.nsubstep)  # loads the modules
            with wp.ScopedCapture(device=self.device) as capture:
                control_step(self.m, self.d, self._wp["action"], self.nsubstep)
            self._graph = capture.graph
            return  # the eager call above did this step's substeps
        control_step(self.m, self.d, self._wp["action"], self.nsubstep)

    # -- interface -----------------------------------------------------------------------------------------

    def reset(self, start_times: torch.Tensor | None = None, clips: torch.Tensor | None = None) -> torch.Tensor:
        """Restarts every world, at random clip times or at ``start_times`` (N,) [s], on a library's clips drawn
        or given (``clips`` (N,)); returns the observations (N, obs_dim). Later restarts (after a fall or a
        timeout) draw at random."""
        self._restart(torch.ones(self.num_envs, dtype=torch.bool, device=self.torch_device), start_times, clips)
        self._observe("obs")
        return self._obs.clone()

    @property
    def obs(self) -> torch.Tensor:
        """The current observations (N, obs_dim), a copy."""
        return self._obs.clone()

    def seed(self, seed: int):
        """Reseeds the generator of the start times, and the task's."""
        self._gen.manual_seed(seed)
        self.task.seed(seed)

    def disable_falls(self):
        """Nothing ends an episode but the time limit (playback that keeps going after a fall)."""
        self._fall.zero_()
        self._root_rot.zero_()
        self.termination = Termination(fall_contacts=(), root_rot_fail=False)
        self.terminations = (self.termination,) * self.nclip

    def state_dict(self) -> dict:
        """The state that continues the worlds exactly (host copies)."""
        d = self.d
        # copies: on the CPU, numpy() and cpu() return views of memory that the next step overwrites
        return {"qpos": d.qpos.numpy().copy(), "qvel": d.qvel.numpy().copy(),
                "qacc_warmstart": d.qacc_warmstart.numpy().copy(), "time": d.time.numpy().copy(),
                "t0": self._t0.cpu().clone(), "episode_time": self._episode_time.cpu().clone(),
                "steps": self._steps.cpu().clone(), "generator": self._gen.get_state(),
                "task": self.task.state_dict(), "clip_id": self._clip_id.cpu().clone(),
                "cell": self._cell.cpu().clone(), "level": self._level.cpu().clone(),
                "clip_episodes": self._clip_episodes.cpu().clone(), "clip_falls": self._clip_falls.cpu().clone()}

    def load_state_dict(self, state: dict):
        """Restores a :meth:`state_dict` of an environment of the same configuration."""
        if tuple(state["qpos"].shape) != tuple(self.d.qpos.shape):
            raise ValueError(f"environment state: qpos of shape {tuple(state['qpos'].shape)}, this environment has "
                             f"{tuple(self.d.qpos.shape)} (num_envs, nq)")
        d = self.d
        d.qpos.assign(state["qpos"])
        d.qvel.assign(state["qvel"])
        d.qacc_warmstart.assign(state["qacc_warmstart"])
        d.time.assign(state["time"])
        self._t0.copy_(state["t0"])
        self._episode_time.copy_(state["episode_time"])
        self._steps.copy_(state["steps"])
        self._gen.set_state(state["generator"])
        self.task.load_state_dict(state.get("task", {}))
        if "clip_id" in state:
            if tuple(state["clip_episodes"].shape) != tuple(self._clip_episodes.shape):
                raise ValueError(f"environment state: {state['clip_episodes'].shape[0] // self.PHASE_BINS} clips, this "
                                 f"environment has {self.nclip}")
            self._clip_id.copy_(state["clip_id"])
            self._cell.copy_(state["cell"])
            self._clip_episodes.copy_(state["clip_episodes"])
            self._clip_falls.copy_(state["clip_falls"])
        if "level" in state:
            self._level.copy_(state["level"])
        self._place_worlds()
        self._set_clip_time()
        self._observe("obs")

    def step(self, actions: torch.Tensor):
        """One control step for all worlds; see the module docstring."""
        if tuple(actions.shape) != (self.num_envs, self.action_dim):
            raise ValueError(f"actions: shape {tuple(actions.shape)}, expected ({self.num_envs}, {self.action_dim})")
        if self.cfg.residual:
            self._policy_action.copy_(actions.to(self._action.device))
            m = self.m
            wp.launch(_env.pose_targets, dim=(self.num_envs, m.njnt),
                      inputs=[m.jnt_type, m.jnt_qposadr, m.jnt_actadr, self.d_ref.qpos, self._wp["policy_action"],
                              float(self.cfg.action_scale)],
                      outputs=[self._wp["action"]], device=m.device)
        else:
            self._action.copy_(actions.to(self._action.device) * self.cfg.action_scale)
        self._substeps()
        self._episode_time += self.dt
        self._steps += 1
        self._set_clip_time()
        m, d = self.m, self.d
        kinematics(m, d)
        if self.physics == "mujoco":
            collision(m, d)  # body_contact of the final state, for the termination
        imitation_reward(m, d, self.d_ref, self.cfg.reward_preset, self._reward)
        r_imitation = self._reward_t["total"]
        r_task = self.task.reward()
        wp.launch(_env.termination, dim=self.num_envs,
                  inputs=[m.nbody, m.nq, self._root, float(self.cfg.time_limit), self._wp["clip_end"],
                          self._root_rot, self._fall, self._wp["clip_id"], d.body_contact, d.qpos, d.xquat,
                          self.d_ref.xquat, self._wp["episode_time"], self._wp["clip_time"]],
                  outputs=[self._wp["fall"], self._wp["timeout"], self._wp["clip_done"], self._wp["end_kind"],
                           self._wp["end_body"], self._wp["root_angle"]], device=m.device)
        fall = self._fall_flag.bool()
        timeout = self._timeout.bool()
        clip_done = self._clip_done.bool()
        done = fall | timeout | clip_done
        if r_task is None:
            reward = r_imitation
        else:
            reward = self.cfg.imitation_weight * r_imitation + self.cfg.task_weight * r_task
        reward = torch.where(fall, torch.zeros_like(reward), reward)
        reward = torch.nan_to_num(reward, nan=0.0)
        self._observe("final_obs", fresh=True)  # imitation_reward ran com_pos and com_vel on this state
        terms = {k: self._reward_t[k].clone() for k in REWARD_TERMS}
        terms["imitation"] = r_imitation.clone()
        if r_task is not None:
            terms["task"] = r_task.clone()
        info = {
            "final_obs": self._final_obs.clone(),
            "fall": fall,
            "timeout": timeout,
            "clip_done": clip_done,
            "end_kind": self._end_kind.clone(),
            "end_body": self._end_body.clone(),
            "root_angle": self._root_angle.clone(),
            "episode_length": self._steps.clone(),
            "terms": terms,
        }
        self.task.update()
        if self.nclip > 1:  # the library's failure counts, for the clips' weights (sums of 0 and 1: exact in any
            # order, and no host synchronization)
            self._clip_episodes.mul_(self.CLIP_DECAY).scatter_add_(0, self._cell, done.double())
            self._clip_falls.mul_(self.CLIP_DECAY).scatter_add_(0, self._cell, fall.double())
        if self._terrain is not None and self.cfg.terrain_curriculum:
            self._level.copy_(self.terrain_levels(done, fall, wp.to_torch(d.qpos)[:, 0].double()))
        if self.restarts:
            self._restart(done)
        self._observe("obs")
        return self._obs.clone(), reward, done, info

"""DeepMimic's strike task: hit a target sphere with a chosen hand or foot while imitating a punch or a kick.

:func:`strike_table` finds the clip's strike; :class:`StrikeTask` describes the goal, its reward and features,
where targets are placed, and the task's metrics.
"""

from __future__ import annotations

import argparse
import dataclasses

import math

import mujoco
import numpy as np
import torch
import warp as wp

from wmimic import quat
from wmimic.kernels import task as _task
from wmimic.tasks.base import Task, option


def strike_table(mjm: mujoco.MjModel, endeff: np.ndarray, motion, body: str | None) -> dict:
    """Returns the clip's strike as a dict: the effector body ``body`` and its ``name`` (``body``, or of the end
    effectors flagged in ``endeff`` (nbody,) the one reaching farthest from the root), its first ``geom``, the strike
    ``frame`` and ``time`` [s], its horizontal ``reach`` from the root [m], and ``rel`` (nframe, 3): for a restart
    at each frame, the next strike point in that frame's root heading frame (forward, left [m], and height [m] above
    the plane z = 0)."""
    mjd = mujoco.MjData(mjm)
    qpos = motion.qpos
    nframe = len(qpos)
    candidates = [b for b in range(1, mjm.nbody) if endeff[b]] if body is None else []
    if body is not None:
        bid = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, mjm.nbody)]
            raise ValueError(f"task_options.effector: no body {body!r} in the character; it has {names}")
        candidates = [bid]
    geoms = {b: [g for g in range(mjm.ngeom) if mjm.geom_bodyid[g] == b] for b in candidates}
    candidates = [b for b in candidates if geoms[b]]
    if not candidates:
        raise ValueError(f"task strike: no end effector with a geom to strike with ({body or 'none flagged'})")
    pos = {b: np.zeros((nframe, 3)) for b in candidates}
    root = np.zeros((nframe, 3))
    for k in range(nframe):
        mjd.qpos[:] = qpos[k]
        mujoco.mj_kinematics(mjm, mjd)
        root[k] = qpos[k, :3]
        for b in candidates:
            pos[b][k] = mjd.geom_xpos[geoms[b][0]]
    reach = {b: np.linalg.norm(pos[b][:, :2] - root[:, :2], axis=1) for b in candidates}
    bid = max(candidates, key=lambda b: reach[b].max())
    k_star = int(np.argmax(reach[bid]))
    strike = pos[bid][k_star]
    dyaw, trans = motion.cycle_transform()
    c, s = math.cos(dyaw), math.sin(dyaw)
    next_cycle = np.array([c * strike[0] - s * strike[1] + trans[0], s * strike[0] + c * strike[1] + trans[1],
                           strike[2]])
    heading = quat.heading(qpos[:, 3:7])
    rel = np.zeros((nframe, 3))
    for k in range(nframe):
        point = strike if k <= k_star or motion.loop != "wrap" else next_cycle
        d = point[:2] - root[k, :2]
        ch, sh = math.cos(-heading[k]), math.sin(-heading[k])
        rel[k] = (ch * d[0] - sh * d[1], sh * d[0] + ch * d[1], point[2])
    return {"body": bid, "name": mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, bid), "geom": geoms[bid][0],
            "frame": k_star, "time": float(motion.frame_times[k_star]), "rel": rel, "reach": float(reach[bid].max())}


@dataclasses.dataclass(frozen=True)
class StrikeOptions:
    """Settings of the strike task (StrikeTask says what each does)."""

    effector: str | None = option(None, "the striking body (default: the wrist or ankle reaching farthest in "
                                  "the clip)", flag="--effector", metavar="BODY")
    radius: float = option(0.2, "the target sphere's radius [m]", above=0.0)
    after_hit: str = option("stay", "a hit target stays hit for the episode (stay, DeepMimic's) or a new one "
                            "appears (new)", choices=("stay", "new"), flag="--after-hit")
    distance_offset: float = option(0.2, "largest move of a target toward or away from the root [m]", low=0.0)
    bearing_offset: float = option(0.3, "largest turn of a target about the root [rad]", low=0.0)
    height_offset: float = option(0.15, "largest raise or drop of a target [m]", low=0.0)
    placement: str = option("clip", "where targets appear: near the clip's strike point, moved by the offsets above "
                            "(clip), or anywhere in the ranges below around the character (around)",
                            choices=("clip", "around"))
    around_distance: tuple[float, float] = option((0.5, 1.2), "with placement around: the target's distance from "
                                                  "the root [m]", low=0.0, metavar="LOW,HIGH")
    around_bearing: float = option(math.pi / 2, "with placement around: the largest bearing of a target from the "
                                   "root's heading, either side [rad]", low=0.0, high=math.pi)
    around_height: tuple[float, float] | None = option(
        None, "with placement around: the target's height [m] (default: 0.3 to 1.6 for a hand, 0.1 to 1.2 for a "
        "foot; a target is never lower than its radius, so that the sphere does not sink into the floor)", low=0.0,
        metavar="LOW,HIGH")


def _parse_target(text: str) -> tuple[float, float, float]:
    """``0.8,0.3,1.2`` as (forward, left, up) [m]."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values) or values[2] < 0:
        raise argparse.ArgumentTypeError(f"expected FWD,LEFT,UP in metres (UP not negative), like 0.8,0.3,1.2; "
                                         f"got {text!r}")
    return values


def _is_foot(mjm: mujoco.MjModel, body: int) -> bool:
    """Whether ``body`` is in the lower half of the root's height in the model's rest pose (qpos0): a foot (a
    hanging hand is higher)."""
    d = mujoco.MjData(mjm)
    mujoco.mj_kinematics(mjm, d)
    root = next(b for b in range(1, mjm.nbody) if mjm.body_parentid[b] == 0)
    return bool(d.xpos[body, 2] < 0.5 * d.xpos[root, 2])


class StrikeTask(Task):
    """Strike the target sphere with the effector.

    Goal, per world: a sphere of radius ``radius`` (0.2 m) and the striking body (``effector``; by default the end
    effector, a wrist or an ankle, that reaches farthest from the root in the clip: for DeepMimic's clips the right
    wrist for punch, the right ankle for kick and the left ankle for spinkick). Reward as the paper: 1 when the
    effector's geom touches the sphere, otherwise ``exp(-4 |p_target - p_effector|^2)`` with p_effector the geom's
    centre. ``after_hit``: ``stay`` (DeepMimic's scene: the target stays hit, and the task reward is 1, for the rest
    of the episode) or ``new`` (a new target appears at the next step). The touch is geometric (the distance from
    the sphere's centre to the effector's sphere, capsule or box), on the device; the target is not a physical
    obstacle. Goal features (4, in the character's heading frame): the target's position relative to the root and
    the hit flag.

    Where targets are. The clip's strike point is where the effector is when it reaches farthest from the root
    horizontally. For a restart at clip time t the next strike point (the clip's cycles included) is tabulated in
    the frame of the reference root at t (its position and heading); the target is that point moved by up to
    ``distance_offset`` (0.2 m) toward or away from the root, turned about the root by up to ``bearing_offset``
    (0.3 rad) and raised or lowered by up to ``height_offset`` (0.15 m), drawn uniformly, so that the clip's own
    motion comes near it and the policy adapts the rest. With ``placement`` ``around`` the target is anywhere
    around the reference root instead: at a distance drawn in ``around_distance``, a bearing from the root's heading
    within ``around_bearing`` either side and a height in ``around_height``, so that the character must turn and step
    to it. ``wmimic play --target FWD,LEFT,UP`` puts every world's target at one such point. A clip that does not
    loop restarts only before its strike, at a clip time drawn in [0, strike time - 0.2 s].

    Metrics (wmimic eval): ``goal_hit_rate``, the fraction of episodes with a hit; ``goal_hit_time_s``, the mean
    time of the first hit in those episodes; ``goal_distance``, the mean gap between the effector and the sphere
    over the steps before the first hit [m].
    """

    name = "strike"
    Options = StrikeOptions
    METRICS = ("goal_distance",)
    EVENTS = ("goal_hit",)
    STATE = ("target", "hit", "_offset", "_place")

    def __init__(self, env, options: dict):
        super().__init__(env, options)
        o = self.options
        if not env.motion.free_root:
            raise ValueError(f"task strike: the clip {env.motion.name!r} has no free root")
        self.table = table = strike_table(env.mjm, env.m.body_endeff.numpy(), env.motion, o.effector)
        self.effector = table["name"]
        self.foot = _is_foot(env.mjm, table["body"])
        """Whether the effector is a foot (low in the MJCF pose): it sets the default heights."""
        self.around_height = o.around_height or ((0.1, 1.2) if self.foot else (0.3, 1.6))
        self._fixed: torch.Tensor | None = None  # wmimic play --target: (distance, bearing, height) for every world
        n, td = env.num_envs, env.torch_device
        self.target = torch.zeros(n, 3, device=td)
        self.hit = torch.zeros(n, dtype=torch.int32, device=td)
        self._offset = torch.zeros(n, 3, device=td)  # distance, bearing, height offsets of the next placement
        self._offset_scale = torch.tensor([o.distance_offset, o.bearing_offset, o.height_offset], device=td)
        self._place = torch.zeros(n, dtype=torch.int32, device=td)  # 1: place the target at the next reference
        self._out = {k: torch.zeros(n, device=td) for k in ("reward", "distance")}
        self._hit_now = torch.zeros(n, dtype=torch.int32, device=td)
        self._gen = torch.Generator(device=td)
        self.seed(env.base_seed)
        self._wp = {"target": wp.from_torch(self.target, dtype=wp.vec3), "hit": wp.from_torch(self.hit),
                    "hit_now": wp.from_torch(self._hit_now), "place": wp.from_torch(self._place),
                    "offset": wp.from_torch(self._offset, dtype=wp.vec3),
                    "rel": wp.array(table["rel"], dtype=wp.vec3, device=env.device),
                    "frame_times": wp.array(env.motion.frame_times, dtype=float, device=env.device),
                    **{k: wp.from_torch(v) for k, v in self._out.items()}}

    @property
    def goal_dim(self) -> int:
        return 4

    def describe(self) -> str:
        o = self.options
        if o.placement == "around":
            (d0, d1), (h0, h1) = o.around_distance, self.around_height
            where = (f"anywhere around the character ({d0:g} to {d1:g} m away, within {o.around_bearing:.2f} rad of "
                     f"its heading, {h0:g} to {h1:g} m high)")
        else:
            where = (f"near the clip's strike point (at {self.table['time']:.2f} s, {self.table['reach']:.2f} m from "
                     f"the root), moved by up to {o.distance_offset:g} m, {o.bearing_offset:g} rad and "
                     f"{o.height_offset:g} m")
        return f"task strike: {self.effector} hits a {o.radius:g} m sphere {where}; after a hit: {o.after_hit}"

    def start_limit(self) -> float | None:
        if self.env.motion.loop == "wrap":
            return None
        return max(0.0, self.table["time"] - 0.2)

    # -- goals ---------------------------------------------------------------------------------------------

    @property
    def _around(self) -> bool:
        return self.options.placement == "around" or self._fixed is not None

    def _draw_offsets(self, mask: torch.Tensor):
        n, td = self.env.num_envs, self.env.torch_device
        r = torch.rand(n, 3, generator=self._gen, device=td)
        if self._fixed is not None:
            draw = self._fixed.expand(n, 3)
        elif self._around:
            (d0, d1), b, (h0, h1) = self.options.around_distance, self.options.around_bearing, self.around_height
            draw = torch.stack([d0 + (d1 - d0) * r[:, 0], b * (2.0 * r[:, 1] - 1.0), h0 + (h1 - h0) * r[:, 2]], 1)
        else:
            draw = (r * 2.0 - 1.0) * self._offset_scale
        self._offset.copy_(torch.where(mask[:, None], draw, self._offset))
        self._place.masked_fill_(mask, 1)

    def reset(self, mask: torch.Tensor):
        self._draw_offsets(mask)
        self.hit.masked_fill_(mask, 0)

    def update(self):
        if self.options.after_hit == "new":
            done = self.hit != 0
            self._draw_offsets(done)
            self.hit.masked_fill_(done, 0)

    def adjust_reference(self, d, current: bool):
        """Places the targets flagged for it, relative to the reference root at this time (the reference itself
        is not changed)."""
        if not current:
            return
        env, w = self.env, self._wp
        wp.launch(_task.place_strike_targets, dim=env.num_envs,
                  inputs=[int(env.motion.loop == "wrap"), int(self._around), float(self.options.radius),
                          w["frame_times"], w["rel"],
                          w["offset"], env.clip_time, d.qpos],
                  outputs=[w["place"], w["target"]], device=env.device)

    # -- per step ------------------------------------------------------------------------------------------

    def reward(self) -> torch.Tensor:
        env, m, d, w = self.env, self.env.m, self.env.d, self._wp
        wp.launch(_task.strike_reward, dim=env.num_envs,
                  inputs=[self.table["geom"], m.geom_type, m.geom_size, d.geom_xpos, d.geom_xmat, w["target"],
                          float(self.options.radius), int(self.options.after_hit == "stay")],
                  outputs=[w["hit"], w["reward"], w["distance"], w["hit_now"]], device=env.device)
        return self._out["reward"]

    def observe(self, obs: wp.array, col0: int):
        env = self.env
        wp.launch(_task.strike_observation, dim=env.num_envs,
                  inputs=[env.root, col0, env.d.xpos, env.d.xquat, self._wp["target"], self._wp["hit"]],
                  outputs=[obs], device=env.device)

    def metrics(self):
        before = (self.hit == 0) | (self._hit_now != 0)  # the steps up to the first hit
        return {"goal_distance": self._out["distance"], "goal_hit": self._hit_now.float()}, before

    def seed(self, seed: int):
        self._gen.manual_seed(int(seed) + 130363)

    def goal_frames(self) -> dict[str, torch.Tensor]:
        return {"target_pos": self.target.clone(), "target_hit": self.hit.clone()}

    def visuals(self, goals: dict, xpos) -> list:
        from wmimic.usd import Sphere

        return [Sphere(goals["target_pos"], goals["target_hit"], self.options.radius)]

    def describe_visuals(self) -> str:
        return "the target as a sphere, red until hit, then green"

    @classmethod
    def play_arguments(cls) -> dict[str, dict]:
        return {"--target": dict(type=_parse_target, default=None, metavar="FWD,LEFT,UP", dest="target",
                                 help="strike task: one target for every world, FWD m ahead of the character's start, "
                                      "LEFT m to its left and UP m above the ground (at least the target's radius; "
                                      "with after_hit new, placed so again from where the reference is after each "
                                      "hit; default: the evaluation's targets)")}

    def play_goals(self, given: dict, seconds: float):
        self.evaluation_goals(seconds)
        if "target" in given:
            fwd, left, up = given["target"]
            self._fixed = torch.tensor([math.hypot(fwd, left), math.atan2(left, fwd), up],
                                       device=self.env.torch_device)

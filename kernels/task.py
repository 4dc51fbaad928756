"""Kernels of the tasks that sit on top of imitation (wmimic.tasks): the target-heading task's reward, goal
features and turned reference; the strike task's hit test and reward, goal features and target placement."""

from __future__ import annotations

import warp as wp

from .math import (
    GEOM_BOX,
    GEOM_CAPSULE,
    GEOM_SPHERE,
    heading,
    heading_quat_inv,
    qpos_quat,
    quat_from_wxyz,
    rotate2,
    store_qpos_quat,
    wrap_angle,
)
from .reward import body_com_vel

ANCHOR_KEEP = wp.constant(0)
"""turn_reference: the world keeps its anchors."""
ANCHOR_SELF = wp.constant(1)
"""turn_reference: the reference is turned about its own root (a restart: the character starts on it)."""
ANCHOR_SIM = wp.constant(2)
"""turn_reference: the reference's root is moved to the simulated root (every control step)."""


@wp.kernel
def turn_reference(
    # Task:
    update_anchor: int,
    yaw: wp.array[float],
    anchor_flag: wp.array[int],
    # Data in:
    sim_qpos: wp.array2d[float],
    # In and out:
    clip_anchor: wp.array[wp.vec2],
    world_anchor: wp.array[wp.vec2],
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
):
    """Turns the reference state of a free-root clip (``qpos``, ``qvel`` as reference_state wrote them) by
    ``yaw`` about +z and moves it so that the clip's root at ``clip_anchor`` lands on ``world_anchor``: root
    position p -> R(yaw) (p - clip_anchor) + world_anchor, root rotation q -> yaw q, root world linear velocity
    v -> R(yaw) v (the angular velocity is in the root's own frame and does not change).

    With ``update_anchor`` (the reference at the current time, before the future targets) the anchors are reset
    first for worlds flagged in ``anchor_flag`` (ANCHOR_SELF: both anchors become this frame's clip root;
    ANCHOR_SIM: the clip root and the simulated root), and the flag is cleared. Launch dim: nworld."""
    worldid = wp.tid()
    p = wp.vec2(qpos[worldid, 0], qpos[worldid, 1])
    if update_anchor != 0:
        f = anchor_flag[worldid]
        if f == ANCHOR_SELF:
            clip_anchor[worldid] = p
            world_anchor[worldid] = p
        elif f == ANCHOR_SIM:
            clip_anchor[worldid] = p
            world_anchor[worldid] = wp.vec2(sim_qpos[worldid, 0], sim_qpos[worldid, 1])
        anchor_flag[worldid] = ANCHOR_KEEP
    a = yaw[worldid]
    c = wp.cos(a)
    s = wp.sin(a)
    p = rotate2(c, s, p - clip_anchor[worldid]) + world_anchor[worldid]
    qpos[worldid, 0] = p[0]
    qpos[worldid, 1] = p[1]
    v = rotate2(c, s, wp.vec2(qvel[worldid, 0], qvel[worldid, 1]))
    qvel[worldid, 0] = v[0]
    qvel[worldid, 1] = v[1]
    q = wp.mul(wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), a), qpos_quat(qpos, worldid, 3))
    store_qpos_quat(qpos, worldid, 3, q)


@wp.func
def com_velocity(nbody: int, mass_sum: float, body_mass: wp.array[float], body_rootid: wp.array[int],
                 xipos: wp.array2d[wp.vec3], subtree_com: wp.array2d[wp.vec3], cvel: wp.array2d[wp.spatial_vector],
                 worldid: int) -> wp.vec3:
    """The character's centre-of-mass velocity (as MuJoCo's subtree_linvel of the root), from cvel."""
    v = wp.vec3(0.0)
    for b in range(1, nbody):
        v += body_mass[b] * body_com_vel(cvel[worldid, b], xipos[worldid, b], subtree_com[worldid, body_rootid[b]])
    return v / mass_sum


@wp.kernel
def heading_reward(
    # Model:
    nbody: int,
    mass_sum: float,
    body_mass: wp.array[float],
    body_rootid: wp.array[int],
    # Data in:
    xipos: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
    cvel: wp.array2d[wp.spatial_vector],
    # Task:
    target_heading: wp.array[float],
    target_speed: wp.array[float],
    # Out:
    reward: wp.array[float],
    heading_err: wp.array[float],
    speed: wp.array[float],
    shortfall: wp.array[float],
):
    """DeepMimic's target-heading reward, r = exp(-2.5 max(0, v* - v_com . d*)^2), with d* the unit vector of
    ``target_heading`` in the ground plane, v* ``target_speed`` and v_com the horizontal centre-of-mass velocity;
    and the task's metrics: the angle between v_com and d* [rad] (pi when v_com is zero), the speed along d* and
    the shortfall max(0, v* - v_com . d*) [m/s]. Launch dim: nworld."""
    worldid = wp.tid()
    v = com_velocity(nbody, mass_sum, body_mass, body_rootid, xipos, subtree_com, cvel, worldid)
    h = target_heading[worldid]
    along = v[0] * wp.cos(h) + v[1] * wp.sin(h)
    short = wp.max(0.0, target_speed[worldid] - along)
    reward[worldid] = wp.exp(-2.5 * short * short)
    err = float(wp.pi)
    if v[0] * v[0] + v[1] * v[1] > 0.0:
        err = wp.abs(wrap_angle(wp.atan2(v[1], v[0]) - h))
    heading_err[worldid] = err
    speed[worldid] = along
    shortfall[worldid] = short


@wp.kernel
def heading_observation(
    # Model:
    root: int,
    col0: int,
    # Data in:
    xquat: wp.array2d[wp.vec4],
    # Task:
    target_heading: wp.array[float],
    target_speed: wp.array[float],
    # Out:
    obs: wp.array2d[float],
):
    """The heading task's goal features from column ``col0``: the target direction in the character's heading
    frame, (cos, sin) of the target heading minus the root's heading, and the target speed [m/s].
    Launch dim: nworld."""
    worldid = wp.tid()
    rel = target_heading[worldid] - heading(quat_from_wxyz(xquat[worldid, root]))
    obs[worldid, col0] = wp.cos(rel)
    obs[worldid, col0 + 1] = wp.sin(rel)
    obs[worldid, col0 + 2] = target_speed[worldid]


@wp.func
def point_geom_distance(gtype: int, size: wp.vec3, pos: wp.vec3, mat: wp.mat33, p: wp.vec3) -> float:
    """Distance [m] from the point ``p`` to a sphere, capsule or box geom (0 inside it; another type counts as
    its centre point)."""
    local = wp.transpose(mat) @ (p - pos)
    if gtype == GEOM_SPHERE:
        return wp.max(0.0, wp.length(local) - size[0])
    if gtype == GEOM_CAPSULE:
        z = wp.clamp(local[2], -size[1], size[1])
        return wp.max(0.0, wp.length(local - wp.vec3(0.0, 0.0, z)) - size[0])
    if gtype == GEOM_BOX:
        q = wp.vec3(wp.max(wp.abs(local[0]) - size[0], 0.0), wp.max(wp.abs(local[1]) - size[1], 0.0),
                    wp.max(wp.abs(local[2]) - size[2], 0.0))
        return wp.length(q)
    return wp.length(local)


@wp.kernel
def strike_reward(
    # Model:
    geomid: int,
    geom_type: wp.array[int],
    geom_size: wp.array[wp.vec3],
    # Data in:
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
    # Task:
    target: wp.array[wp.vec3],
    radius: float,
    stay: int,
    # In and out:
    hit: wp.array[int],
    # Out:
    reward: wp.array[float],
    distance: wp.array[float],
    hit_now: wp.array[int],
):
    """DeepMimic's strike reward: 1 when the effector's geom ``geomid`` touches the target sphere (centre
    ``target``, ``radius``), otherwise exp(-4 |p_target - p_effector|^2) with p_effector the geom's centre. With
    ``stay`` a target once hit stays hit (reward 1 from then on). ``hit`` is set on a touch; ``distance`` is the
    gap between the geom and the sphere [m] (0 when touching) and ``hit_now`` the touch of this step.
    Launch dim: nworld."""
    worldid = wp.tid()
    p = geom_xpos[worldid, geomid]
    c = target[worldid]
    gap = point_geom_distance(geom_type[geomid], geom_size[geomid], p, geom_xmat[worldid, geomid], c) - radius
    touch = int(0)
    if gap <= 0.0:
        touch = 1
    r = wp.exp(-4.0 * wp.length_sq(c - p))
    if touch != 0 or (stay != 0 and hit[worldid] != 0):
        r = 1.0
    if touch != 0:
        hit[worldid] = 1
    reward[worldid] = r
    distance[worldid] = wp.max(gap, 0.0)
    hit_now[worldid] = touch


@wp.kernel
def strike_observation(
    # Model:
    root: int,
    col0: int,
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    # Task:
    target: wp.array[wp.vec3],
    hit: wp.array[int],
    # Out:
    obs: wp.array2d[float],
):
    """The strike task's goal features from column ``col0``: the target's position relative to the root in the
    root's heading frame (3) and the hit flag (1). Launch dim: nworld."""
    worldid = wp.tid()
    hinv = heading_quat_inv(quat_from_wxyz(xquat[worldid, root]))
    p = wp.quat_rotate(hinv, target[worldid] - xpos[worldid, root])
    for k in range(3):
        obs[worldid, col0 + k] = p[k]
    obs[worldid, col0 + 3] = float(hit[worldid])


@wp.kernel
def place_strike_targets(
    # Task:
    wrap: int,
    around: int,
    radius: float,
    frame_times: wp.array[float],
    strike_rel: wp.array[wp.vec3],
    offset: wp.array[wp.vec3],
    # Data in:
    clip_time: wp.array[float],
    qpos: wp.array2d[float],
    # In and out:
    place: wp.array[int],
    # Out:
    target: wp.array[wp.vec3],
):
    """Places the strike target of each world flagged in ``place`` (and clears the flag): the clip's next strike
    point from the frame at ``clip_time`` (``strike_rel``: forward, left and height in that frame's root heading
    frame; the first frame at or after the time), its distance from the root and bearing moved by ``offset``
    [0] [m] and [1] [rad] and its height by [2] [m] (at least ``radius``), about the root of ``qpos`` (the
    reference, as reference_state wrote it). With ``around``, ``offset`` is the target itself: its distance from
    the root [m], its bearing from the root's heading [rad] and its height [m]. Launch dim: nworld."""
    worldid = wp.tid()
    if place[worldid] == 0:
        return
    nframe = frame_times.shape[0]
    duration = frame_times[nframe - 1]
    t = clip_time[worldid]
    if wrap != 0:
        t = t - wp.floor(t / duration) * duration
    else:
        t = wp.clamp(t, 0.0, duration)
    k = int(0)
    while k < nframe - 1 and frame_times[k] < t:
        k += 1
    rel = strike_rel[k]
    off = offset[worldid]
    dist = wp.max(wp.sqrt(rel[0] * rel[0] + rel[1] * rel[1]) + off[0], 0.0)
    bearing = wp.atan2(rel[1], rel[0]) + off[1]
    height = rel[2] + off[2]
    if around != 0:
        dist = off[0]
        bearing = off[1]
        height = off[2]
    bearing += heading(qpos_quat(qpos, worldid, 3))
    target[worldid] = wp.vec3(qpos[worldid, 0] + dist * wp.cos(bearing), qpos[worldid, 1] + dist * wp.sin(bearing),
                              wp.max(height, radius))
    place[worldid] = 0

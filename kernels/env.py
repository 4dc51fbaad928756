"""Kernels of the imitation environment: DeepMimic's observation, the tracking observation of future reference
frames, termination and resets of finished worlds."""

from __future__ import annotations

import enum

import warp as wp

from .geom import Terrain, terrain_height
from .math import (
    JNT_BALL, heading, heading_quat_inv, qpos_quat, quat_angle, quat_diff, quat_from_wxyz, quat_log, quat_normalize,
    rotate2,
)


@wp.kernel
def observation(
    # Model:
    nbody: int,
    root: int,
    ground: float,
    body_rootid: wp.array[int],
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    subtree_com: wp.array2d[wp.vec3],
    cvel: wp.array2d[wp.spatial_vector],
    phase: wp.array[float],
    # Data out:
    obs: wp.array2d[float],
):
    """DeepMimic's state, in the root's heading frame (the yaw of the root removed): [phase, root height, then for
    each body 1..nbody-1: position relative to the root (3), rotation as its frame's x and z axes (6, the
    tangent-normal encoding), linear velocity (3), angular velocity (3)]. Launch dim: nworld."""
    worldid = wp.tid()
    rq = quat_from_wxyz(xquat[worldid, root])
    hinv = heading_quat_inv(rq)
    r0 = xpos[worldid, root]
    obs[worldid, 0] = phase[worldid]
    obs[worldid, 1] = r0[2] - ground
    for b in range(1, nbody):
        base = 2 + 15 * (b - 1)
        p = wp.quat_rotate(hinv, xpos[worldid, b] - r0)
        q = wp.mul(hinv, quat_from_wxyz(xquat[worldid, b]))
        tan = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
        nrm = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
        cv = cvel[worldid, b]
        ang = wp.vec3(cv[0], cv[1], cv[2])
        lin = wp.vec3(cv[3], cv[4], cv[5]) + wp.cross(ang, xpos[worldid, b] - subtree_com[worldid, body_rootid[b]])
        v = wp.quat_rotate(hinv, lin)
        w = wp.quat_rotate(hinv, ang)
        for k in range(3):
            obs[worldid, base + k] = p[k]
            obs[worldid, base + 3 + k] = tan[k]
            obs[worldid, base + 6 + k] = nrm[k]
            obs[worldid, base + 9 + k] = v[k]
            obs[worldid, base + 12 + k] = w[k]


@wp.func
def _tan_norm(q: wp.quat, obs: wp.array2d[float], worldid: int, col: int):
    """Writes a rotation as its frame's x and z axes (6 values) from column ``col``."""
    tan = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    nrm = wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
    for k in range(3):
        obs[worldid, col + k] = tan[k]
        obs[worldid, col + 3 + k] = nrm[k]


@wp.kernel
def target_observation(
    # Model:
    nbody: int,
    root: int,
    col0: int,
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    ref_xpos: wp.array2d[wp.vec3],
    ref_xquat: wp.array2d[wp.vec4],
    # Data out:
    obs: wp.array2d[float],
):
    """One future reference frame as a target, from column ``col0``: the reference root's position relative to the
    simulated root and its rotation (6, tangent-normal), both in the simulated root's heading frame, so that the
    policy sees how far and in which direction the clip has drifted from it; then for each body 1..nbody-1 the
    reference body's position relative to the reference root and its rotation, in the reference root's heading
    frame (9 per body). 9 nbody values in all. Launch dim: nworld."""
    worldid = wp.tid()
    hinv = heading_quat_inv(quat_from_wxyz(xquat[worldid, root]))
    r0 = xpos[worldid, root]
    rq = quat_from_wxyz(ref_xquat[worldid, root])
    rp = ref_xpos[worldid, root]
    p = wp.quat_rotate(hinv, rp - r0)
    for k in range(3):
        obs[worldid, col0 + k] = p[k]
    _tan_norm(wp.mul(hinv, rq), obs, worldid, col0 + 3)
    rinv = heading_quat_inv(rq)
    for b in range(1, nbody):
        col = col0 + 9 * b
        pb = wp.quat_rotate(rinv, ref_xpos[worldid, b] - rp)
        for k in range(3):
            obs[worldid, col + k] = pb[k]
        _tan_norm(wp.mul(rinv, quat_from_wxyz(ref_xquat[worldid, b])), obs, worldid, col + 3)


class EndKind(enum.IntEnum):
    """Why a world's episode ended (``end_kind``): it has not; a fall (a ground contact of a body in the fall set,
    the root-rotation failure, a state that is not finite); the end of a clip that does not loop; the time limit."""

    NONE = 0
    CONTACT = 1
    ROOT_ROTATION = 2
    NOT_FINITE = 3
    CLIP_END = 4
    TIME_LIMIT = 5


END_NONE = wp.constant(int(EndKind.NONE))
END_CONTACT = wp.constant(int(EndKind.CONTACT))
END_ROOT_ROTATION = wp.constant(int(EndKind.ROOT_ROTATION))
END_NOT_FINITE = wp.constant(int(EndKind.NOT_FINITE))
END_CLIP = wp.constant(int(EndKind.CLIP_END))
END_TIME_LIMIT = wp.constant(int(EndKind.TIME_LIMIT))


@wp.kernel
def termination(
    # Model:
    nbody: int,
    nq: int,
    root: int,
    time_limit: float,
    clip_end: wp.array[float],
    root_rot_fail: wp.array[int],
    body_fall: wp.array2d[int],
    # Data in:
    clip: wp.array[int],
    body_contact: wp.array2d[int],
    qpos: wp.array2d[float],
    xquat: wp.array2d[wp.vec4],
    ref_xquat: wp.array2d[wp.vec4],
    episode_time: wp.array[float],
    clip_time: wp.array[float],
    # Data out:
    fall: wp.array[int],
    timeout: wp.array[int],
    clip_done: wp.array[int],
    end_kind: wp.array[int],
    end_body: wp.array[int],
    root_angle: wp.array[float],
):
    """A world falls when its state is not finite, when a body flagged in its clip's row of ``body_fall`` (a
    library's clips each have theirs; ``clip`` is each world's) touches the ground (the first such body is
    ``end_body``), or when (its clip's ``root_rot_fail``) its root's rotation is more than pi/2 from the
    reference root's (DeepMimic's CheckRootRotFail; ``root_angle`` [rad] is that angle, in every world). Otherwise
    it times out at ``time_limit`` (the learner bootstraps it), or, for clips that do not loop (the world's
    ``clip_end`` > 0), it
    ends at the clip's end (``clip_done``: a terminal state, as in DeepMimic, where nothing follows). ``end_kind``
    says which, by precedence: a state not finite, a contact, the root rotation, the clip's end, the time limit.
    Launch dim: nworld."""
    worldid = wp.tid()
    cid = clip[worldid]
    kind = int(END_NONE)
    body = int(-1)
    for b in range(nbody):
        if body_fall[cid, b] != 0 and body_contact[worldid, b] != 0 and body < 0:
            body = b
    q0 = quat_from_wxyz(xquat[worldid, root])
    q1 = quat_from_wxyz(ref_xquat[worldid, root])
    angle = quat_angle(quat_diff(q0, q1))
    if body >= 0:
        kind = END_CONTACT
    elif root_rot_fail[cid] != 0 and angle > 0.5 * wp.pi:
        kind = END_ROOT_ROTATION
    for i in range(nq):
        if not wp.isfinite(qpos[worldid, i]):
            kind = END_NOT_FINITE
    end = clip_end[worldid]
    if kind == END_NONE and end > 0.0 and clip_time[worldid] >= end - 1.0e-6:
        kind = END_CLIP
    if kind == END_NONE and episode_time[worldid] >= time_limit - 1.0e-6:
        kind = END_TIME_LIMIT
    fall[worldid] = wp.where(kind == END_CONTACT or kind == END_ROOT_ROTATION or kind == END_NOT_FINITE, 1, 0)
    clip_done[worldid] = wp.where(kind == END_CLIP, 1, 0)
    timeout[worldid] = wp.where(kind == END_TIME_LIMIT, 1, 0)
    end_kind[worldid] = kind
    end_body[worldid] = body
    root_angle[worldid] = angle


@wp.kernel
def reset_worlds(
    # Model:
    nq: int,
    nv: int,
    # Data in:
    done: wp.array[int],
    ref_qpos: wp.array2d[float],
    ref_qvel: wp.array2d[float],
    # Data out:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    qacc_warmstart: wp.array2d[float],
):
    """Reference State Initialization of the finished worlds: the simulated state becomes the reference state.
    Launch dim: nworld."""
    worldid = wp.tid()
    if done[worldid] == 0:
        return
    for i in range(nq):
        qpos[worldid, i] = ref_qpos[worldid, i]
    for i in range(nv):
        qvel[worldid, i] = ref_qvel[worldid, i]
        qacc_warmstart[worldid, i] = 0.0


@wp.kernel
def pose_targets(
    # Model:
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_actadr: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    action: wp.array2d[float],
    scale: float,
    # Data out:
    target: wp.array2d[float],
):
    """PD targets = the pose ``qpos`` in action layout (a ball joint's rotation vector, a hinge's angle) plus
    ``scale`` times ``action``. Launch dim: (nworld, njnt)."""
    worldid, jntid = wp.tid()
    adr = jnt_actadr[jntid]
    if adr < 0:
        return
    if jnt_type[jntid] == JNT_BALL:
        r = quat_log(quat_normalize(qpos_quat(qpos, worldid, jnt_qposadr[jntid])))
        for k in range(3):
            target[worldid, adr + k] = r[k] + scale * action[worldid, adr + k]
    else:
        target[worldid, adr] = qpos[worldid, jnt_qposadr[jntid]] + scale * action[worldid, adr]


@wp.kernel
def onto_tile(
    # Data in:
    offset: wp.array[wp.vec2],
    # Data in/out:
    qpos: wp.array2d[float],
):
    """The reference root moved by the world's ``offset`` (x, y) [m] onto its tile. Launch dim: nworld."""
    worldid = wp.tid()
    qpos[worldid, 0] = qpos[worldid, 0] + offset[worldid][0]
    qpos[worldid, 1] = qpos[worldid, 1] + offset[worldid][1]


@wp.kernel
def terrain_reference(
    terrain: Terrain,
    # Data in/out:
    qpos: wp.array2d[float],
):
    """The reference root's height (qpos[2], above the flat floor in the clip) raised by the terrain's height above
    the floor under it: the highest :func:`terrain_height` of a 0.5 m square of 9 points about the root, the ground
    the feet can stand on (over a gap between platforms, the platforms'). Launch dim: nworld."""
    worldid = wp.tid()
    x = qpos[worldid, 0]
    y = qpos[worldid, 1]
    h = terrain.ground
    for i in range(3):
        for j in range(3):
            h = wp.max(h, terrain_height(terrain, x + 0.25 * float(i - 1), y + 0.25 * float(j - 1)))
    qpos[worldid, 2] = qpos[worldid, 2] + (h - terrain.ground)


@wp.kernel
def scan_observation(
    terrain: Terrain,
    # Model:
    root: int,
    col: int,
    scan_points: wp.array[wp.vec2],
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    # Out:
    obs: wp.array2d[float],
):
    """The height scan: at each of ``scan_points`` (x forward, y left [m], in the root's heading frame, about the
    root), the root's height above the terrain there (:func:`terrain_height`), into ``obs[:, col + k]``. Launch
    dim: (nworld, npoint)."""
    worldid, k = wp.tid()
    r = xpos[worldid, root]
    yaw = heading(quat_from_wxyz(xquat[worldid, root]))
    off = rotate2(wp.cos(yaw), wp.sin(yaw), scan_points[k])
    h = terrain_height(terrain, r[0] + off[0], r[1] + off[1])
    obs[worldid, col + k] = r[2] - h

"""Kernels of the imitation environment: DeepMimic's observation, termination and resets of finished worlds."""

from __future__ import annotations

import warp as wp

from .math import JNT_BALL, heading_quat_inv, qpos_quat, quat_from_wxyz, quat_log, quat_normalize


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


@wp.kernel
def termination(
    # Model:
    nbody: int,
    nq: int,
    time_limit: float,
    clip_end: float,
    body_fall: wp.array[int],
    # Data in:
    body_contact: wp.array2d[int],
    qpos: wp.array2d[float],
    episode_time: wp.array[float],
    clip_time: wp.array[float],
    # Data out:
    fall: wp.array[int],
    timeout: wp.array[int],
):
    """A world falls when a body flagged in ``body_fall`` touches the ground or its state is not finite; it times
    out at ``time_limit`` or, for clips that do not loop, at the clip's end (``clip_end`` > 0). Launch dim: nworld."""
    worldid = wp.tid()
    f = int(0)
    for b in range(nbody):
        if body_fall[b] != 0 and body_contact[worldid, b] != 0:
            f = 1
    for i in range(nq):
        if not wp.isfinite(qpos[worldid, i]):
            f = 1
    fall[worldid] = f
    t = int(0)
    if episode_time[worldid] >= time_limit - 1.0e-6:
        t = 1
    if clip_end > 0.0 and clip_time[worldid] >= clip_end - 1.0e-6:
        t = 1
    timeout[worldid] = wp.where(f != 0, 0, t)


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

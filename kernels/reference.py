"""Reference-motion interpolation: the reference qpos and qvel of a clip at per-world times."""

from __future__ import annotations

import warp as wp

from .math import JNT_BALL, JNT_FREE, qpos_quat, quat_normalize, quat_slerp, rotate2, store_qpos_quat


@wp.kernel
def reference_state(
    # Model:
    njnt: int,
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Clips (one after another: a library, or one clip):
    clip_adr: wp.array[int],
    clip_nframe: wp.array[int],
    clip_wrap: wp.array[int],
    clip_free_root: wp.array[int],
    clip_cycle: wp.array[wp.vec4],
    all_qpos: wp.array2d[float],
    all_qvel: wp.array2d[float],
    all_times: wp.array[float],
    # Data in:
    clip: wp.array[int],
    time: wp.array[float],
    # Data out:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
):
    """Reference state of clip ``clip[worldid]`` at ``time[worldid]``. Launch dim: nworld.

    The clips' frames lie one after another in ``all_*``: clip c's are rows ``clip_adr[c]`` on, ``clip_nframe[c]``
    of them, their times from 0. Positions and hinge/slide angles are interpolated linearly, quaternions by slerp on
    the short arc, velocities linearly between per-frame values. ``wrap`` clips repeat with the cycle transform
    ``clip_cycle`` = (cos yaw, sin yaw, tx, ty) applied once per cycle to the root's horizontal position, heading
    and world linear velocity; other clips hold their first or last frame outside [0, duration] with zero velocity.
    """
    worldid = wp.tid()
    cid = clip[worldid]
    adr = clip_adr[cid]
    nframe = clip_nframe[cid]
    wrap = clip_wrap[cid]
    free_root = clip_free_root[cid]
    cycle = clip_cycle[cid]
    duration = all_times[adr + nframe - 1]
    t = time[worldid]
    ncycle = int(0)
    vscale = float(1.0)
    if wrap != 0:
        ncycle = int(wp.floor(t / duration))
        t = t - float(ncycle) * duration
        t = wp.clamp(t, 0.0, duration)
    else:
        if t < 0.0 or t > duration:
            vscale = 0.0
        t = wp.clamp(t, 0.0, duration)
    # Segment [i, i + 1] holding t (binary search), and the fraction alpha of the way through it.
    lo = int(0)
    hi = nframe - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if all_times[adr + mid] <= t:
            lo = mid
        else:
            hi = mid
    alpha = float(0.0)
    if wp.min(lo + 1, nframe - 1) > lo:
        alpha = wp.clamp((t - all_times[adr + lo]) / (all_times[adr + lo + 1] - all_times[adr + lo]), 0.0, 1.0)
    i0 = adr + lo  # rows of all_*
    i1 = adr + wp.min(lo + 1, nframe - 1)

    for jid in range(njnt):
        jtype = jnt_type[jid]
        qadr = jnt_qposadr[jid]
        dadr = jnt_dofadr[jid]
        nqj = 1
        nvj = 1
        if jtype == JNT_FREE:
            nqj = 3
            nvj = 6
            qa = quat_normalize(qpos_quat(all_qpos, i0, qadr + 3))
            qb = quat_normalize(qpos_quat(all_qpos, i1, qadr + 3))
            store_qpos_quat(qpos, worldid, qadr + 3, quat_slerp(qa, qb, alpha))
        elif jtype == JNT_BALL:
            nqj = 0
            nvj = 3
            qa = quat_normalize(qpos_quat(all_qpos, i0, qadr))
            qb = quat_normalize(qpos_quat(all_qpos, i1, qadr))
            store_qpos_quat(qpos, worldid, qadr, quat_slerp(qa, qb, alpha))
        for k in range(nqj):
            qpos[worldid, qadr + k] = (1.0 - alpha) * all_qpos[i0, qadr + k] + alpha * all_qpos[i1, qadr + k]
        for k in range(nvj):
            vk = (1.0 - alpha) * all_qvel[i0, dadr + k] + alpha * all_qvel[i1, dadr + k]
            qvel[worldid, dadr + k] = vscale * vk

    if free_root != 0 and ncycle != 0:
        c = cycle[0]
        s = cycle[1]
        tr = wp.vec2(cycle[2], cycle[3])
        p = wp.vec2(qpos[worldid, 0], qpos[worldid, 1])
        v = wp.vec2(qvel[worldid, 0], qvel[worldid, 1])
        nrep = wp.abs(ncycle)
        for _ in range(nrep):
            if ncycle > 0:
                p = rotate2(c, s, p) + tr
                v = rotate2(c, s, v)
            else:
                p = p - tr
                p = rotate2(c, -s, p)
                v = rotate2(c, -s, v)
        qpos[worldid, 0] = p[0]
        qpos[worldid, 1] = p[1]
        qvel[worldid, 0] = v[0]
        qvel[worldid, 1] = v[1]
        yaw = float(ncycle) * wp.atan2(s, c)
        q = wp.mul(wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw), qpos_quat(qpos, worldid, 3))
        store_qpos_quat(qpos, worldid, 3, q)

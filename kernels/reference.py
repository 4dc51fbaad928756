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
    # Motion:
    nframe: int,
    wrap: int,
    free_root: int,
    frame_qpos: wp.array2d[float],
    frame_qvel: wp.array2d[float],
    frame_times: wp.array[float],
    cycle: wp.vec4,
    # Data in:
    time: wp.array[float],
    # Data out:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
):
    """Reference state at ``time[worldid]``. Launch dim: nworld.

    Positions and hinge/slide angles are interpolated linearly, quaternions by slerp on the short arc, velocities
    linearly between per-frame values. ``wrap`` clips repeat with the cycle transform ``cycle`` = (cos yaw, sin yaw,
    tx, ty) applied once per cycle to the root's horizontal position, heading and world linear velocity; other
    clips hold their first or last frame outside [0, duration] with zero velocity.
    """
    worldid = wp.tid()
    duration = frame_times[nframe - 1]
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
        if frame_times[mid] <= t:
            lo = mid
        else:
            hi = mid
    i0 = lo
    i1 = wp.min(lo + 1, nframe - 1)
    alpha = float(0.0)
    if i1 > i0:
        alpha = wp.clamp((t - frame_times[i0]) / (frame_times[i1] - frame_times[i0]), 0.0, 1.0)

    for jid in range(njnt):
        jtype = jnt_type[jid]
        qadr = jnt_qposadr[jid]
        dadr = jnt_dofadr[jid]
        nqj = 1
        nvj = 1
        if jtype == JNT_FREE:
            nqj = 3
            nvj = 6
            qa = quat_normalize(qpos_quat(frame_qpos, i0, qadr + 3))
            qb = quat_normalize(qpos_quat(frame_qpos, i1, qadr + 3))
            store_qpos_quat(qpos, worldid, qadr + 3, quat_slerp(qa, qb, alpha))
        elif jtype == JNT_BALL:
            nqj = 0
            nvj = 3
            qa = quat_normalize(qpos_quat(frame_qpos, i0, qadr))
            qb = quat_normalize(qpos_quat(frame_qpos, i1, qadr))
            store_qpos_quat(qpos, worldid, qadr, quat_slerp(qa, qb, alpha))
        for k in range(nqj):
            qpos[worldid, qadr + k] = (1.0 - alpha) * frame_qpos[i0, qadr + k] + alpha * frame_qpos[i1, qadr + k]
        for k in range(nvj):
            vk = (1.0 - alpha) * frame_qvel[i0, dadr + k] + alpha * frame_qvel[i1, dadr + k]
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

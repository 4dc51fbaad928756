"""The retargeting refinement's objective: joint offsets applied to a clip's frames, and the terms that
``wmimic.refine`` differentiates with ``wp.Tape`` through the forward kinematics (every frame is a world); the floor
term reads each geom's lowest point from ``kernels/geom.py``.

Every term adds ``weight * value / nframe`` into ``loss[0]`` with ``wp.atomic_add``, so the objective is a mean
over frames.
"""

from __future__ import annotations


import warp as wp

from .geom import geom_lowest
from .math import (
    JNT_BALL,
    JNT_FREE,
    JNT_HINGE,
    qpos_quat,
    quat_exp,
    quat_normalize,
    store_qpos_quat,
)


@wp.kernel
def apply_offsets(
    # Model:
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Data in:
    qpos_init: wp.array2d[float],
    delta: wp.array2d[float],
    # Data out:
    qpos: wp.array2d[float],
):
    """``qpos = qpos_init (+) delta`` per joint, ``delta`` in the velocity layout (as mj_integratePos over one
    second): positions add, quaternions turn by ``exp(delta)`` in the joint's own frame. Launch dim:
    (nframe, njnt)."""
    f, j = wp.tid()
    jtype = jnt_type[j]
    qadr = jnt_qposadr[j]
    dadr = jnt_dofadr[j]
    if jtype == JNT_FREE:
        for i in range(3):
            qpos[f, qadr + i] = qpos_init[f, qadr + i] + delta[f, dadr + i]
        rot = wp.vec3(delta[f, dadr + 3], delta[f, dadr + 4], delta[f, dadr + 5])
        store_qpos_quat(qpos, f, qadr + 3, wp.mul(qpos_quat(qpos_init, f, qadr + 3), quat_exp(rot)))
    elif jtype == JNT_BALL:
        rot = wp.vec3(delta[f, dadr], delta[f, dadr + 1], delta[f, dadr + 2])
        store_qpos_quat(qpos, f, qadr, wp.mul(qpos_quat(qpos_init, f, qadr), quat_exp(rot)))
    else:
        qpos[f, qadr] = qpos_init[f, qadr] + delta[f, dadr]


@wp.kernel
def keypoint_loss(
    # Model:
    kp_body: wp.array[int],
    kp_offset: wp.array[wp.vec3],
    kp_weight: wp.array[float],
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xmat: wp.array2d[wp.mat33],
    target: wp.array2d[wp.vec3],
    # Out:
    loss: wp.array[float],
):
    """Squared distance of each keypoint of the character from its target. Launch dim: (nframe, nkeypoint)."""
    f, k = wp.tid()
    b = kp_body[k]
    e = xpos[f, b] + xmat[f, b] @ kp_offset[k] - target[f, k]
    wp.atomic_add(loss, 0, kp_weight[k] * wp.dot(e, e) / float(xpos.shape[0]))


@wp.kernel
def floor_loss(
    # Model:
    geom_type: wp.array[int],
    geom_bodyid: wp.array[int],
    geom_size: wp.array[wp.vec3],
    weight: float,
    # Data in:
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
    # Out:
    loss: wp.array[float],
):
    """Squared depth below the floor (z = 0) of each body geom's lowest point. Launch dim: (nframe, ngeom)."""
    f, g = wp.tid()
    if geom_bodyid[g] == 0:
        return
    z = geom_lowest(geom_type[g], geom_size[g], geom_xpos[f, g], geom_xmat[f, g])
    if z < 0.0:
        wp.atomic_add(loss, 0, weight * z * z / float(geom_xpos.shape[0]))


@wp.kernel
def limit_loss(
    # Model:
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_limited: wp.array[int],
    jnt_range: wp.array[wp.vec2],
    weight: float,
    # Data in:
    qpos: wp.array2d[float],
    # Out:
    loss: wp.array[float],
):
    """Squared excess of each limited ball joint's angle over its cone and of each hinge outside its range.
    Launch dim: (nframe, njnt)."""
    f, j = wp.tid()
    if jnt_limited[j] == 0:
        return
    jtype = jnt_type[j]
    qadr = jnt_qposadr[j]
    excess = float(0.0)
    if jtype == JNT_BALL:
        q = quat_normalize(qpos_quat(qpos, f, qadr))
        c = wp.abs(q[3])
        # angle > range  <=>  |cos(angle / 2)| < cos(range / 2); acos only where it is away from its pole.
        if c < wp.cos(0.5 * jnt_range[j][1]):
            excess = 2.0 * wp.acos(c) - jnt_range[j][1]
    elif jtype == JNT_HINGE:
        v = qpos[f, qadr]
        if v < jnt_range[j][0]:
            excess = jnt_range[j][0] - v
        elif v > jnt_range[j][1]:
            excess = v - jnt_range[j][1]
    if excess > 0.0:
        wp.atomic_add(loss, 0, weight * excess * excess / float(qpos.shape[0]))


@wp.kernel
def offset_loss(
    weight: float,
    smooth_weight: float,
    # Data in:
    delta: wp.array2d[float],
    # Out:
    loss: wp.array[float],
):
    """The pull towards the direct solution (squared offsets) and towards smoothness in time (squared change of
    the offsets from one frame to the next). Launch dim: (nframe, nv)."""
    f, i = wp.tid()
    n = float(delta.shape[0])
    v = delta[f, i]
    total = weight * v * v
    if f + 1 < delta.shape[0]:
        dv = delta[f + 1, i] - v
        total += smooth_weight * dv * dv
    wp.atomic_add(loss, 0, total / n)


@wp.kernel
def foot_lock_loss(
    lock_body: wp.array[int],
    weight: float,
    stance: wp.array2d[float],
    anchor: wp.array2d[wp.vec3],
    # Data in:
    xpos: wp.array2d[wp.vec3],
    # Out:
    loss: wp.array[float],
):
    """The pull of each locked foot, in the frames where it stands (``stance`` 1), towards its stance's anchor in
    the ground plane: weight |xy - anchor_xy|^2, over the frames. Launch dim: (nframe, nfoot)."""
    f, k = wp.tid()
    if stance[f, k] == 0.0:
        return
    p = xpos[f, lock_body[k]]
    a = anchor[f, k]
    dx = p[0] - a[0]
    dy = p[1] - a[1]
    wp.atomic_add(loss, 0, weight * stance[f, k] * (dx * dx + dy * dy) / float(stance.shape[0]))

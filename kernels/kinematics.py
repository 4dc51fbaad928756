"""Forward kinematics and the com-based quantities derived from it (MuJoCo's engine_core_smooth).

Recursions from parent to child run one launch per tree level (``Model.body_levels``), one thread per (world,
body of the level), reading the parents' results of the launch before. Per-body joint loops are unrolled to
``MAX_BODY_JNT``. Subtree sums use the contiguity of a subtree in depth-first order (``body_treeend``) and
accumulate into zeroed outputs, never into loop-carried locals, so that ``wp.Tape`` differentiates them.
"""

from __future__ import annotations

import warp as wp

from .math import (
    JNT_BALL,
    JNT_FREE,
    JNT_HINGE,
    JNT_SLIDE,
    MINVAL,
    motion_cross,
    qpos_quat,
    quat_from_wxyz,
    quat_normalize,
    quat_to_wxyz,
    vec10,
)

MAX_BODY_JNT = 4
"""The most joints one body may carry (checked by ``wmimic.support.check_model``)."""



@wp.kernel
def kinematics(
    # Model:
    level_start: int,
    body_level: wp.array[int],
    qpos0: wp.array[float],
    body_parentid: wp.array[int],
    body_jntadr: wp.array[int],
    body_jntnum: wp.array[int],
    body_pos: wp.array[wp.vec3],
    body_quat: wp.array[wp.quat],
    body_ipos: wp.array[wp.vec3],
    body_iquat: wp.array[wp.quat],
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_pos: wp.array[wp.vec3],
    jnt_axis: wp.array[wp.vec3],
    # Data in:
    qpos: wp.array2d[float],
    # Data out:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    xmat: wp.array2d[wp.mat33],
    xipos: wp.array2d[wp.vec3],
    ximat: wp.array2d[wp.mat33],
    xanchor: wp.array2d[wp.vec3],
    xaxis: wp.array2d[wp.vec3],
):
    """As mj_kinematics for the bodies of one tree level (``body_level[level_start + i]``), from their parents'
    poses: body, inertial-frame and joint-axis poses from ``qpos``. Launch dim: (nworld, bodies in the level)."""
    worldid, i = wp.tid()
    bodyid = body_level[level_start + i]
    if bodyid == 0:
        xpos[worldid, 0] = wp.vec3(0.0)
        xquat[worldid, 0] = wp.vec4(1.0, 0.0, 0.0, 0.0)
        xmat[worldid, 0] = wp.identity(3, float)
        xipos[worldid, 0] = wp.vec3(0.0)
        ximat[worldid, 0] = wp.identity(3, float)
        return
    pid = body_parentid[bodyid]
    ppos = xpos[worldid, pid]
    pquat = quat_from_wxyz(xquat[worldid, pid])
    pos = ppos + wp.quat_rotate(pquat, body_pos[bodyid])
    quat = wp.mul(pquat, body_quat[bodyid])
    jntadr = body_jntadr[bodyid]
    jntnum = body_jntnum[bodyid]
    for k in range(wp.static(MAX_BODY_JNT)):
        if k < jntnum:
            jid = jntadr + k
            jtype = jnt_type[jid]
            qadr = jnt_qposadr[jid]
            if jtype == JNT_FREE:
                pos = wp.vec3(qpos[worldid, qadr], qpos[worldid, qadr + 1], qpos[worldid, qadr + 2])
                quat = quat_normalize(qpos_quat(qpos, worldid, qadr + 3))
                xanchor[worldid, jid] = pos
                xaxis[worldid, jid] = jnt_axis[jid]
            else:
                anchor = wp.quat_rotate(quat, jnt_pos[jid]) + pos
                axis = wp.quat_rotate(quat, jnt_axis[jid])
                xanchor[worldid, jid] = anchor
                xaxis[worldid, jid] = axis
                if jtype == JNT_SLIDE:
                    pos = pos + axis * (qpos[worldid, qadr] - qpos0[qadr])
                else:
                    if jtype == JNT_BALL:
                        quat = wp.mul(quat, quat_normalize(qpos_quat(qpos, worldid, qadr)))
                    else:
                        angle = qpos[worldid, qadr] - qpos0[qadr]
                        quat = wp.mul(quat, wp.quat_from_axis_angle(jnt_axis[jid], angle))
                    pos = anchor - wp.quat_rotate(quat, jnt_pos[jid])
    quat = quat_normalize(quat)
    rot = wp.quat_to_matrix(quat)
    xpos[worldid, bodyid] = pos
    xquat[worldid, bodyid] = quat_to_wxyz(quat)
    xmat[worldid, bodyid] = rot
    xipos[worldid, bodyid] = pos + rot @ body_ipos[bodyid]
    ximat[worldid, bodyid] = wp.quat_to_matrix(wp.mul(quat, body_iquat[bodyid]))


@wp.kernel
def geom_pose(
    # Model:
    geom_bodyid: wp.array[int],
    geom_pos: wp.array[wp.vec3],
    geom_quat: wp.array[wp.quat],
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    # Data out:
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
):
    """Geom poses from their bodies' (the end of mj_kinematics). Launch dim: (nworld, ngeom)."""
    worldid, geomid = wp.tid()
    bodyid = geom_bodyid[geomid]
    bquat = quat_from_wxyz(xquat[worldid, bodyid])
    geom_xpos[worldid, geomid] = xpos[worldid, bodyid] + wp.quat_rotate(bquat, geom_pos[geomid])
    geom_xmat[worldid, geomid] = wp.quat_to_matrix(wp.mul(bquat, geom_quat[geomid]))


@wp.kernel
def subtree_com(
    # Model:
    body_treeend: wp.array[int],
    body_mass: wp.array[float],
    body_subtreemass: wp.array[float],
    # Data in:
    xipos: wp.array2d[wp.vec3],
    # Data out:
    subtree_com: wp.array2d[wp.vec3],
):
    """As mj_comPos's first pass: each body's subtree centre of mass, summed over the subtree's contiguous range
    in depth-first order into the zeroed output. Launch dim: (nworld, nbody)."""
    worldid, bodyid = wp.tid()
    msum = body_subtreemass[bodyid]
    if msum < MINVAL:
        subtree_com[worldid, bodyid] = xipos[worldid, bodyid]
        return
    for k in range(bodyid, body_treeend[bodyid]):
        subtree_com[worldid, bodyid] += (body_mass[k] / msum) * xipos[worldid, k]


@wp.kernel
def com_pos(
    # Model:
    body_rootid: wp.array[int],
    body_jntadr: wp.array[int],
    body_jntnum: wp.array[int],
    body_mass: wp.array[float],
    body_inertia: wp.array[wp.vec3],
    jnt_type: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Data in:
    xmat: wp.array2d[wp.mat33],
    xipos: wp.array2d[wp.vec3],
    ximat: wp.array2d[wp.mat33],
    xanchor: wp.array2d[wp.vec3],
    xaxis: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
    # Data out:
    cinert: wp.array2d[vec10],
    cdof: wp.array2d[wp.spatial_vector],
):
    """As mj_comPos's second pass: a body's composite-frame inertia and its joints' motion subspaces.
    Launch dim: (nworld, nbody).

    Spatial quantities are expressed at ``subtree_com`` of each body's kinematic-tree root, axes of the world.
    """
    worldid, bodyid = wp.tid()
    if bodyid == 0:
        cinert[worldid, 0] = vec10(0.0)
        return
    # Rotated inertia R diag(I) R^T, then the parallel-axis shift to the tree's com.
    rot = ximat[worldid, bodyid]
    inertia = rot @ wp.diag(body_inertia[bodyid]) @ wp.transpose(rot)
    mass = body_mass[bodyid]
    com = subtree_com[worldid, body_rootid[bodyid]]
    dif = xipos[worldid, bodyid] - com
    cinert[worldid, bodyid] = vec10(
        inertia[0, 0] + mass * (dif[1] * dif[1] + dif[2] * dif[2]),
        inertia[1, 1] + mass * (dif[0] * dif[0] + dif[2] * dif[2]),
        inertia[2, 2] + mass * (dif[0] * dif[0] + dif[1] * dif[1]),
        inertia[0, 1] - mass * dif[0] * dif[1],
        inertia[0, 2] - mass * dif[0] * dif[2],
        inertia[1, 2] - mass * dif[1] * dif[2],
        mass * dif[0],
        mass * dif[1],
        mass * dif[2],
        mass,
    )
    for k in range(body_jntnum[bodyid]):
        jid = body_jntadr[bodyid] + k
        dadr = jnt_dofadr[jid]
        jtype = jnt_type[jid]
        offset = com - xanchor[worldid, jid]
        if jtype == JNT_FREE or jtype == JNT_BALL:
            rot_dofadr = dadr
            if jtype == JNT_FREE:
                rot_dofadr = dadr + 3
                cdof[worldid, dadr + 0] = wp.spatial_vector(0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
                cdof[worldid, dadr + 1] = wp.spatial_vector(0.0, 0.0, 0.0, 0.0, 1.0, 0.0)
                cdof[worldid, dadr + 2] = wp.spatial_vector(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
            bmat = xmat[worldid, bodyid]
            for i in range(3):
                axis = wp.vec3(bmat[0, i], bmat[1, i], bmat[2, i])
                cdof[worldid, rot_dofadr + i] = wp.spatial_vector(axis, wp.cross(axis, offset))
        elif jtype == JNT_SLIDE:
            cdof[worldid, dadr] = wp.spatial_vector(wp.vec3(0.0), xaxis[worldid, jid])
        elif jtype == JNT_HINGE:
            axis = xaxis[worldid, jid]
            cdof[worldid, dadr] = wp.spatial_vector(axis, wp.cross(axis, offset))


@wp.kernel
def com_vel(
    # Model:
    level_start: int,
    body_level: wp.array[int],
    body_parentid: wp.array[int],
    body_jntadr: wp.array[int],
    body_jntnum: wp.array[int],
    jnt_type: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Data in:
    qvel: wp.array2d[float],
    cdof: wp.array2d[wp.spatial_vector],
    # Data out:
    cvel: wp.array2d[wp.spatial_vector],
    cdof_dot: wp.array2d[wp.spatial_vector],
):
    """As mj_comVel for the bodies of one tree level, from their parents': spatial velocities ``cvel`` and
    ``cdof_dot`` = cvel x cdof. Launch dim: (nworld, bodies in the level)."""
    worldid, i = wp.tid()
    bodyid = body_level[level_start + i]
    if bodyid == 0:
        cvel[worldid, 0] = wp.spatial_vector()
        return
    vel = cvel[worldid, body_parentid[bodyid]]
    jntadr = body_jntadr[bodyid]
    for k in range(wp.static(MAX_BODY_JNT)):
        if k < body_jntnum[bodyid]:
            jid = jntadr + k
            jtype = jnt_type[jid]
            dadr = jnt_dofadr[jid]
            if jtype == JNT_FREE or jtype == JNT_BALL:
                rot_dofadr = dadr
                if jtype == JNT_FREE:
                    # Translations: their cdof is constant, cdof_dot = 0; the rotations see the moving frame.
                    rot_dofadr = dadr + 3
                    for j in range(3):
                        cdof_dot[worldid, dadr + j] = wp.spatial_vector()
                        vel = vel + cdof[worldid, dadr + j] * qvel[worldid, dadr + j]
                for j in range(3):
                    cdof_dot[worldid, rot_dofadr + j] = motion_cross(vel, cdof[worldid, rot_dofadr + j])
                for j in range(3):
                    vel = vel + cdof[worldid, rot_dofadr + j] * qvel[worldid, rot_dofadr + j]
            else:
                cdof_dot[worldid, dadr] = motion_cross(vel, cdof[worldid, dadr])
                vel = vel + cdof[worldid, dadr] * qvel[worldid, dadr]
    cvel[worldid, bodyid] = vel

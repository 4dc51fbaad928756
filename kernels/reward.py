"""The DeepMimic imitation reward, differentiable: per-joint and per-body error terms, then their exponentials.

Inputs are a simulated state (``sim``, DeepMimic's 0) and a reference state (``ref_``, DeepMimic's 1) after
kinematics, com_pos and com_vel. Error sums are accumulated with atomic adds into zeroed per-world arrays, one thread
per world adding its terms in a fixed order (so a sum is the same in every run), and ``wp.Tape`` differentiates
them.
"""

from __future__ import annotations

import warp as wp

from .math import JNT_BALL, JNT_FREE, heading_quat_inv, qpos_quat, quat_angle_sq, quat_diff, quat_from_wxyz

PRESET_DEEPMIMIC = wp.constant(0)
PRESET_PAPER = wp.constant(1)


@wp.func
def body_com_vel(cvel: wp.spatial_vector, xipos: wp.vec3, com: wp.vec3) -> wp.vec3:
    """Linear velocity of a body's centre of mass from its com-based spatial velocity."""
    return wp.spatial_bottom(cvel) + wp.cross(wp.spatial_top(cvel), xipos - com)


@wp.kernel
def joint_errors(
    # Model:
    preset: int,
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    jnt_bodyid: wp.array[int],
    body_diffweight: wp.array[float],
    diffweight_sum: float,
    # Data in:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    ref_qpos: wp.array2d[float],
    ref_qvel: wp.array2d[float],
    # Data out:
    pose_err: wp.array[float],
    vel_err: wp.array[float],
    root_err: wp.array[float],
):
    """Pose, velocity and (for the free root) root errors of the joints, summed in joint order by one thread per
    world (the same sum in every run, on CUDA too). Launch dim: nworld."""
    worldid = wp.tid()
    for jid in range(jnt_type.shape[0]):
        jtype = jnt_type[jid]
        qadr = jnt_qposadr[jid]
        dadr = jnt_dofadr[jid]
        w = float(1.0)
        if preset == PRESET_DEEPMIMIC:
            w = body_diffweight[jnt_bodyid[jid]] / diffweight_sum
        if jtype == JNT_FREE:
            q0 = qpos_quat(qpos, worldid, qadr + 3)
            q1 = qpos_quat(ref_qpos, worldid, qadr + 3)
            q0 = q0 / wp.length(q0)
            q1 = q1 / wp.length(q1)
            ang2 = quat_angle_sq(quat_diff(q0, q1))
            w0 = wp.quat_rotate(
                q0, wp.vec3(qvel[worldid, dadr + 3], qvel[worldid, dadr + 4], qvel[worldid, dadr + 5])
            )
            w1 = wp.quat_rotate(
                q1, wp.vec3(ref_qvel[worldid, dadr + 3], ref_qvel[worldid, dadr + 4], ref_qvel[worldid, dadr + 5])
            )
            dw2 = wp.length_sq(w0 - w1)
            wp.atomic_add(pose_err, worldid, w * ang2)
            wp.atomic_add(vel_err, worldid, w * dw2)
            if preset == PRESET_DEEPMIMIC:
                dp = wp.vec3(
                    qpos[worldid, qadr] - ref_qpos[worldid, qadr],
                    qpos[worldid, qadr + 1] - ref_qpos[worldid, qadr + 1],
                    qpos[worldid, qadr + 2] - ref_qpos[worldid, qadr + 2],
                )
                dv = wp.vec3(
                    qvel[worldid, dadr] - ref_qvel[worldid, dadr],
                    qvel[worldid, dadr + 1] - ref_qvel[worldid, dadr + 1],
                    qvel[worldid, dadr + 2] - ref_qvel[worldid, dadr + 2],
                )
                wp.atomic_add(root_err, worldid, wp.length_sq(dp) + 0.1 * ang2 + 0.01 * wp.length_sq(dv) + 0.001 * dw2)
        elif jtype == JNT_BALL:
            q0 = qpos_quat(qpos, worldid, qadr)
            q1 = qpos_quat(ref_qpos, worldid, qadr)
            q0 = q0 / wp.length(q0)
            q1 = q1 / wp.length(q1)
            dv = wp.vec3(
                qvel[worldid, dadr] - ref_qvel[worldid, dadr],
                qvel[worldid, dadr + 1] - ref_qvel[worldid, dadr + 1],
                qvel[worldid, dadr + 2] - ref_qvel[worldid, dadr + 2],
            )
            wp.atomic_add(pose_err, worldid, w * quat_angle_sq(quat_diff(q0, q1)))
            wp.atomic_add(vel_err, worldid, w * wp.length_sq(dv))
        else:
            da = qpos[worldid, qadr] - ref_qpos[worldid, qadr]
            dv1 = qvel[worldid, dadr] - ref_qvel[worldid, dadr]
            wp.atomic_add(pose_err, worldid, w * da * da)
            wp.atomic_add(vel_err, worldid, w * dv1 * dv1)


@wp.kernel
def body_errors(
    # Model:
    preset: int,
    root_body: int,
    ground_height: float,
    body_rootid: wp.array[int],
    body_mass: wp.array[float],
    body_endeff: wp.array[int],
    mass_sum: float,
    # Data in:
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    xipos: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
    cvel: wp.array2d[wp.spatial_vector],
    ref_xpos: wp.array2d[wp.vec3],
    ref_xquat: wp.array2d[wp.vec4],
    ref_xipos: wp.array2d[wp.vec3],
    ref_subtree_com: wp.array2d[wp.vec3],
    ref_cvel: wp.array2d[wp.spatial_vector],
    # Data out:
    end_eff_err: wp.array[float],
    com_delta: wp.array[wp.vec3],
):
    """End-effector errors of the bodies and their shares of the centre-of-mass difference, summed in body order by
    one thread per world (the same sum in every run). Launch dim: nworld.

    ``com_delta`` accumulates the difference of the centre-of-mass velocities (preset deepmimic) or positions
    (preset paper).
    """
    worldid = wp.tid()
    for bodyid in range(1, body_mass.shape[0]):
        if body_endeff[bodyid] != 0:
            p0 = xpos[worldid, bodyid]
            p1 = ref_xpos[worldid, bodyid]
            if preset == PRESET_DEEPMIMIC:
                r0 = xpos[worldid, root_body]
                r1 = ref_xpos[worldid, root_body]
                h0 = heading_quat_inv(quat_from_wxyz(xquat[worldid, root_body]))
                h1 = heading_quat_inv(quat_from_wxyz(ref_xquat[worldid, root_body]))
                rel0 = wp.quat_rotate(h0, wp.vec3(p0[0] - r0[0], p0[1] - r0[1], 0.0))
                rel1 = wp.quat_rotate(h1, wp.vec3(p1[0] - r1[0], p1[1] - r1[1], 0.0))
                rel0 = wp.vec3(rel0[0], rel0[1], p0[2] - ground_height)
                rel1 = wp.vec3(rel1[0], rel1[1], p1[2] - ground_height)
                wp.atomic_add(end_eff_err, worldid, wp.length_sq(rel0 - rel1))
            else:
                wp.atomic_add(end_eff_err, worldid, wp.length_sq(p0 - p1))
        share = body_mass[bodyid] / mass_sum
        rootid = body_rootid[bodyid]
        if preset == PRESET_DEEPMIMIC:
            v0 = body_com_vel(cvel[worldid, bodyid], xipos[worldid, bodyid], subtree_com[worldid, rootid])
            v1 = body_com_vel(ref_cvel[worldid, bodyid], ref_xipos[worldid, bodyid], ref_subtree_com[worldid, rootid])
            wp.atomic_add(com_delta, worldid, share * (v0 - v1))
        else:
            wp.atomic_add(com_delta, worldid, share * (xipos[worldid, bodyid] - ref_xipos[worldid, bodyid]))


@wp.kernel
def reward_total(
    # Model:
    preset: int,
    # Data in:
    pose_err: wp.array[float],
    vel_err: wp.array[float],
    end_eff_err: wp.array[float],
    root_err: wp.array[float],
    com_delta: wp.array[wp.vec3],
    # Data out:
    com_err: wp.array[float],
    pose: wp.array[float],
    vel: wp.array[float],
    end_eff: wp.array[float],
    root: wp.array[float],
    com: wp.array[float],
    total: wp.array[float],
):
    """Per-term rewards and their weighted total. Launch dim: nworld.

    deepmimic (DeepMimic's released code, J = 15 joints):
      0.5 exp(-2/15 J pose) + 0.05 exp(-0.1/15 J vel) + 0.15 exp(-10 end_eff) + 0.2 exp(-5 root) + 0.1 exp(-10 com)
      with com = 0.1 |com velocity difference|^2.
    paper (Peng et al. 2018, eq. 3-7):
      0.65 exp(-2 pose) + 0.1 exp(-0.1 vel) + 0.15 exp(-40 end_eff) + 0.1 exp(-10 com)
      with com = |com position difference|^2 and world-frame end effectors.
    """
    worldid = wp.tid()
    dc = com_delta[worldid]
    if preset == PRESET_DEEPMIMIC:
        nj = 15.0
        ce = 0.1 * wp.length_sq(dc)
        r_pose = wp.exp(-2.0 / 15.0 * nj * pose_err[worldid])
        r_vel = wp.exp(-0.1 / 15.0 * nj * vel_err[worldid])
        r_end = wp.exp(-10.0 * end_eff_err[worldid])
        r_root = wp.exp(-5.0 * root_err[worldid])
        r_com = wp.exp(-10.0 * ce)
        r_total = 0.5 * r_pose + 0.05 * r_vel + 0.15 * r_end + 0.2 * r_root + 0.1 * r_com
    else:
        ce = wp.length_sq(dc)
        r_pose = wp.exp(-2.0 * pose_err[worldid])
        r_vel = wp.exp(-0.1 * vel_err[worldid])
        r_end = wp.exp(-40.0 * end_eff_err[worldid])
        r_root = 0.0
        r_com = wp.exp(-10.0 * ce)
        r_total = 0.65 * r_pose + 0.1 * r_vel + 0.15 * r_end + 0.1 * r_com
    com_err[worldid] = ce
    pose[worldid] = r_pose
    vel[worldid] = r_vel
    end_eff[worldid] = r_end
    root[worldid] = r_root
    com[worldid] = r_com
    total[worldid] = r_total

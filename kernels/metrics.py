"""Pose-difference metrics between a simulated and a reference state (after kinematics): the numbers papers
report for imitation quality. Not differentiated."""

from __future__ import annotations

import warp as wp

from .math import (
    JNT_BALL, JNT_FREE, heading, heading_quat_inv, qpos_quat, quat_angle, quat_diff, quat_from_wxyz, wrap_angle,
)


@wp.kernel(enable_backward=False)
def pose_metrics(
    # Model:
    nbody: int,
    njnt: int,
    root_body: int,
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    body_mass: wp.array[float],
    body_endeff: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    xipos: wp.array2d[wp.vec3],
    ref_qpos: wp.array2d[float],
    ref_xpos: wp.array2d[wp.vec3],
    ref_xquat: wp.array2d[wp.vec4],
    ref_xipos: wp.array2d[wp.vec3],
    # Data out:
    joint_rot_err: wp.array2d[float],
    body_pos_err: wp.array[float],
    body_pos_err_local: wp.array[float],
    body_pos_err_heading: wp.array[float],
    end_eff_err: wp.array[float],
    end_eff_err_local: wp.array[float],
    com_err: wp.array[float],
    root_pos_err: wp.array[float],
    root_height_err: wp.array[float],
    heading_err: wp.array[float],
):
    """Launch dim: nworld. Positions [m], angles [rad]; see wmimic.pose_metrics for the definitions."""
    worldid = wp.tid()
    for jid in range(njnt):
        jtype = jnt_type[jid]
        qadr = jnt_qposadr[jid]
        if jtype == JNT_FREE or jtype == JNT_BALL:
            a = qadr
            if jtype == JNT_FREE:
                a = qadr + 3
            q0 = wp.normalize(qpos_quat(qpos, worldid, a))
            q1 = wp.normalize(qpos_quat(ref_qpos, worldid, a))
            joint_rot_err[worldid, jid] = quat_angle(quat_diff(q0, q1))
        else:
            joint_rot_err[worldid, jid] = wp.abs(qpos[worldid, qadr] - ref_qpos[worldid, qadr])
    r0 = xpos[worldid, root_body]
    r1 = ref_xpos[worldid, root_body]
    pos_sum = float(0.0)
    local_sum = float(0.0)
    heading_sum = float(0.0)
    rq0 = quat_from_wxyz(xquat[worldid, root_body])
    rq1 = quat_from_wxyz(ref_xquat[worldid, root_body])
    hq0 = heading_quat_inv(rq0)
    hq1 = heading_quat_inv(rq1)
    eff_sum = float(0.0)
    eff_local_sum = float(0.0)
    neff = int(0)
    com0 = wp.vec3(0.0)
    com1 = wp.vec3(0.0)
    msum = float(0.0)
    for bodyid in range(1, nbody):
        p0 = xpos[worldid, bodyid]
        p1 = ref_xpos[worldid, bodyid]
        pos_sum += wp.length(p0 - p1)
        local = wp.length((p0 - r0) - (p1 - r1))
        local_sum += local
        heading_sum += wp.length(wp.quat_rotate(hq0, p0 - r0) - wp.quat_rotate(hq1, p1 - r1))
        if body_endeff[bodyid] != 0:
            eff_sum += wp.length(p0 - p1)
            eff_local_sum += local
            neff += 1
        mass = body_mass[bodyid]
        com0 += mass * xipos[worldid, bodyid]
        com1 += mass * ref_xipos[worldid, bodyid]
        msum += mass
    nb = float(wp.max(nbody - 1, 1))
    body_pos_err[worldid] = pos_sum / nb
    body_pos_err_local[worldid] = local_sum / nb
    body_pos_err_heading[worldid] = heading_sum / nb
    end_eff_err[worldid] = eff_sum / float(wp.max(neff, 1))
    end_eff_err_local[worldid] = eff_local_sum / float(wp.max(neff, 1))
    com_err[worldid] = wp.length(com0 / msum - com1 / msum)
    root_pos_err[worldid] = wp.length(r0 - r1)
    root_height_err[worldid] = wp.abs(r0[2] - r1[2])
    heading_err[worldid] = wp.abs(wrap_angle(heading(rq0) - heading(rq1)))

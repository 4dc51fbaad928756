"""Smooth dynamics without constraints: composite inertia, mass matrix, bias forces, passive forces,
actuation, the dense mass-matrix factorization and solve, and Euler integration (MuJoCo's engine_core_smooth,
engine_passive, engine_forward).

Subtree sums use host-built (body, ancestor) and (dof, ancestor dof) pair lists with atomic adds into zeroed
outputs, so that the differentiable kernels carry no loop-carried locals. The factorization and solves are not
differentiated kernel by kernel; wmimic.forward.solve_m records their adjoint (x = M^-1 b gives adj_b = M^-1 adj_x
and adj_M = -adj_b x^T) on the tape instead.
"""

from __future__ import annotations

import functools
import types

import warp as wp

from .math import JNT_BALL, JNT_FREE, force_cross, inert_mul, qpos_quat, quat_diff, quat_exp, quat_log, \
    quat_normalize, store_qpos_quat, vec10

MAX_BODY_DOF = 12
"""The most dofs one body may carry (checked by ``wmimic.support.check_model``)."""


@wp.kernel
def subtree_inertia(
    # Model:
    body_subtree_num: wp.array[int],
    body_subtree_adr: wp.array[int],
    body_subtree: wp.array[int],
    # Data in:
    cinert: wp.array2d[vec10],
    # Data out:
    crb: wp.array2d[vec10],
):
    """Composite rigid-body inertias: crb[body] = the sum of cinert over its subtree, added in ascending body order
    by one thread (so the sum is the same in every run, on CUDA too). Launch dim: (nworld, nbody); crb zeroed."""
    worldid, bodyid = wp.tid()
    adr = body_subtree_adr[bodyid]
    for k in range(adr, adr + body_subtree_num[bodyid]):
        wp.atomic_add(crb, worldid, bodyid, cinert[worldid, body_subtree[k]])


@wp.kernel
def mass_matrix(
    # Model:
    mpair_i: wp.array[int],
    mpair_j: wp.array[int],
    dof_bodyid: wp.array[int],
    dof_armature: wp.array[float],
    # Data in:
    cdof: wp.array2d[wp.spatial_vector],
    crb: wp.array2d[vec10],
    # Data out:
    qM: wp.array3d[float],
):
    """As mj_crb: M[i, j] = cdof_j . (crb_body(i) cdof_i) for j = i and its ancestor dofs, armature on the diagonal.
    Launch dim: (nworld, npair); qM zeroed."""
    worldid, pairid = wp.tid()
    i = mpair_i[pairid]
    j = mpair_j[pairid]
    f = inert_mul(crb[worldid, dof_bodyid[i]], cdof[worldid, i])
    val = wp.dot(cdof[worldid, j], f)
    if i == j:
        qM[worldid, i, i] = val + dof_armature[i]
    else:
        qM[worldid, i, j] = val
        qM[worldid, j, i] = val


@wp.kernel
def body_acc(
    # Model:
    level_start: int,
    body_level: wp.array[int],
    body_parentid: wp.array[int],
    body_dofadr: wp.array[int],
    body_dofnum: wp.array[int],
    gravity: wp.vec3,
    # Data in:
    qvel: wp.array2d[float],
    cdof_dot: wp.array2d[wp.spatial_vector],
    # Data out:
    cacc: wp.array2d[wp.spatial_vector],
):
    """Bias accelerations of rne (qacc = 0) for the bodies of one tree level, from their parents'; gravity as an
    upward acceleration of the world. Launch dim: (nworld, bodies in the level)."""
    worldid, i = wp.tid()
    bodyid = body_level[level_start + i]
    if bodyid == 0:
        cacc[worldid, 0] = wp.spatial_vector(wp.vec3(0.0), -gravity)
        return
    acc = cacc[worldid, body_parentid[bodyid]]
    dofadr = body_dofadr[bodyid]
    for k in range(wp.static(MAX_BODY_DOF)):
        if k < body_dofnum[bodyid]:
            acc = acc + cdof_dot[worldid, dofadr + k] * qvel[worldid, dofadr + k]
    cacc[worldid, bodyid] = acc


@wp.kernel
def body_force(
    # Model:
    body_rootid: wp.array[int],
    # Data in:
    cinert: wp.array2d[vec10],
    cvel: wp.array2d[wp.spatial_vector],
    cacc: wp.array2d[wp.spatial_vector],
    xipos: wp.array2d[wp.vec3],
    subtree_com: wp.array2d[wp.vec3],
    xfrc_applied: wp.array2d[wp.spatial_vector],
    # Data out:
    cfrc_body: wp.array2d[wp.spatial_vector],
    cfrc_ext: wp.array2d[wp.spatial_vector],
):
    """Per body: the rne force I a + v x* I v, and the applied force-torque (xfrc_applied = force, torque at xipos)
    as a spatial force at the tree's com. Launch dim: (nworld, nbody)."""
    worldid, bodyid = wp.tid()
    if bodyid == 0:
        cfrc_body[worldid, 0] = wp.spatial_vector()
        cfrc_ext[worldid, 0] = wp.spatial_vector()
        return
    inert = cinert[worldid, bodyid]
    v = cvel[worldid, bodyid]
    cfrc_body[worldid, bodyid] = inert_mul(inert, cacc[worldid, bodyid]) + force_cross(v, inert_mul(inert, v))
    fx = xfrc_applied[worldid, bodyid]
    force = wp.spatial_top(fx)
    torque = wp.spatial_bottom(fx)
    arm = xipos[worldid, bodyid] - subtree_com[worldid, body_rootid[bodyid]]
    cfrc_ext[worldid, bodyid] = wp.spatial_vector(torque + wp.cross(arm, force), force)


@wp.kernel
def subtree_force(
    # Model:
    body_subtree_num: wp.array[int],
    body_subtree_adr: wp.array[int],
    body_subtree: wp.array[int],
    # Data in:
    cfrc_body: wp.array2d[wp.spatial_vector],
    cfrc_ext: wp.array2d[wp.spatial_vector],
    # Data out:
    cfrc_int: wp.array2d[wp.spatial_vector],
    cfrc_xfrc: wp.array2d[wp.spatial_vector],
):
    """Subtree sums of body forces, in ascending body order by one thread per body (the same in every run).
    Launch dim: (nworld, nbody); outputs zeroed."""
    worldid, bodyid = wp.tid()
    adr = body_subtree_adr[bodyid]
    for k in range(adr, adr + body_subtree_num[bodyid]):
        b = body_subtree[k]
        wp.atomic_add(cfrc_int, worldid, bodyid, cfrc_body[worldid, b])
        wp.atomic_add(cfrc_xfrc, worldid, bodyid, cfrc_ext[worldid, b])


@wp.kernel
def dof_force(
    # Model:
    dof_bodyid: wp.array[int],
    # Data in:
    cdof: wp.array2d[wp.spatial_vector],
    cfrc_int: wp.array2d[wp.spatial_vector],
    cfrc_xfrc: wp.array2d[wp.spatial_vector],
    # Data out:
    qfrc_bias: wp.array2d[float],
    qfrc_xfrc: wp.array2d[float],
):
    """As the end of mj_rne: qfrc_bias = cdof . cfrc; likewise the generalized applied body forces.
    Launch dim: (nworld, nv)."""
    worldid, dofid = wp.tid()
    b = dof_bodyid[dofid]
    qfrc_bias[worldid, dofid] = wp.dot(cdof[worldid, dofid], cfrc_int[worldid, b])
    qfrc_xfrc[worldid, dofid] = wp.dot(cdof[worldid, dofid], cfrc_xfrc[worldid, b])


@wp.kernel
def passive(
    # Model:
    spring: int,
    damper: int,
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    jnt_stiffness: wp.array[float],
    qpos_spring: wp.array[float],
    dof_damping: wp.array[float],
    # Data in:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    # Data out:
    qfrc_passive: wp.array2d[float],
):
    """As mj_passive's springs and dampers: -stiffness (q - springref) (quaternion difference for ball and free
    rotations) - damping qvel. Launch dim: (nworld, njnt)."""
    worldid, jid = wp.tid()
    jtype = jnt_type[jid]
    qadr = jnt_qposadr[jid]
    dadr = jnt_dofadr[jid]
    k = jnt_stiffness[jid] * float(spring)
    nrot = int(0)
    nlin = int(1)
    radr = qadr
    rdof = dadr
    if jtype == JNT_FREE:
        nrot = 3
        nlin = 3
        radr = qadr + 3
        rdof = dadr + 3
    elif jtype == JNT_BALL:
        nrot = 3
        nlin = 0
    for i in range(nlin):
        qfrc_passive[worldid, dadr + i] = -k * (qpos[worldid, qadr + i] - qpos_spring[qadr + i]) - float(
            damper
        ) * dof_damping[dadr + i] * qvel[worldid, dadr + i]
    if nrot == 3:
        q = quat_normalize(qpos_quat(qpos, worldid, radr))
        q0 = wp.quat(qpos_spring[radr + 1], qpos_spring[radr + 2], qpos_spring[radr + 3], qpos_spring[radr])
        dif = quat_log(quat_diff(q0, q))
        for i in range(3):
            qfrc_passive[worldid, rdof + i] = -k * dif[i] - float(damper) * dof_damping[rdof + i] * qvel[
                worldid, rdof + i
            ]


@wp.kernel
def actuation(
    # Model:
    clampctrl: int,
    actuator_trnid: wp.array[int],
    actuator_gear: wp.array[wp.vec3],
    actuator_gain: wp.array[float],
    actuator_bias: wp.array[wp.vec3],
    actuator_ctrlrange: wp.array[wp.vec2],
    actuator_forcerange: wp.array[wp.vec2],
    actuator_ctrllimited: wp.array[int],
    actuator_forcelimited: wp.array[int],
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    ctrl: wp.array2d[float],
    # Data out:
    actuator_force: wp.array2d[float],
    qfrc_actuator: wp.array2d[float],
):
    """As mj_fwdActuation for joint transmissions with fixed gain and affine bias (motor, position, velocity):
    force = gain ctrl + b0 + b1 length + b2 velocity, clamped to forcerange, applied through the gear.
    Launch dim: (nworld, nu); qfrc_actuator zeroed."""
    worldid, actid = wp.tid()
    jid = actuator_trnid[actid]
    gear = actuator_gear[actid]
    dadr = jnt_dofadr[jid]
    u = ctrl[worldid, actid]
    if clampctrl != 0 and actuator_ctrllimited[actid] != 0:
        r = actuator_ctrlrange[actid]
        u = wp.clamp(u, r[0], r[1])
    length = float(0.0)
    velocity = float(0.0)
    if jnt_type[jid] == JNT_BALL:
        rot = quat_log(quat_normalize(qpos_quat(qpos, worldid, jnt_qposadr[jid])))
        length = wp.dot(gear, rot)
        velocity = wp.dot(gear, wp.vec3(qvel[worldid, dadr], qvel[worldid, dadr + 1], qvel[worldid, dadr + 2]))
    else:
        length = gear[0] * qpos[worldid, jnt_qposadr[jid]]
        velocity = gear[0] * qvel[worldid, dadr]
    b = actuator_bias[actid]
    force = actuator_gain[actid] * u + b[0] + b[1] * length + b[2] * velocity
    if actuator_forcelimited[actid] != 0:
        r = actuator_forcerange[actid]
        force = wp.clamp(force, r[0], r[1])
    actuator_force[worldid, actid] = force
    if jnt_type[jid] == JNT_BALL:
        for i in range(3):
            wp.atomic_add(qfrc_actuator, worldid, dadr + i, gear[i] * force)
    else:
        wp.atomic_add(qfrc_actuator, worldid, dadr, gear[0] * force)


@wp.kernel
def clamp_joint_actuation(
    # Model:
    dof_actfrclimited: wp.array[int],
    dof_actfrcrange: wp.array[wp.vec2],
    # Data out:
    qfrc_actuator: wp.array2d[float],
):
    """As mj_fwdActuation's last step: the total actuator force on each hinge or slide joint with
    ``actuatorfrcrange`` clamped to it. Launch dim: (nworld, nv)."""
    worldid, dof = wp.tid()
    if dof_actfrclimited[dof] != 0:
        r = dof_actfrcrange[dof]
        qfrc_actuator[worldid, dof] = wp.clamp(qfrc_actuator[worldid, dof], r[0], r[1])


@wp.kernel
def smooth_force(
    # Data in:
    qfrc_passive: wp.array2d[float],
    qfrc_bias: wp.array2d[float],
    qfrc_applied: wp.array2d[float],
    qfrc_actuator: wp.array2d[float],
    qfrc_xfrc: wp.array2d[float],
    # Data out:
    qfrc_smooth: wp.array2d[float],
):
    """qfrc_smooth = passive - bias + applied + actuator + J^T xfrc_applied. Launch dim: (nworld, nv)."""
    worldid, dofid = wp.tid()
    qfrc_smooth[worldid, dofid] = (
        qfrc_passive[worldid, dofid] - qfrc_bias[worldid, dofid] + qfrc_applied[worldid, dofid]
        + qfrc_actuator[worldid, dofid] + qfrc_xfrc[worldid, dofid]
    )


TILE_BLOCK_DIM = 32
"""Threads per world of the tiled (one block per world) factorization and solve kernels on CUDA."""


@functools.cache
def cholesky_kernels(nv: int) -> types.SimpleNamespace:
    """The dense Cholesky kernels for ``nv`` dofs, one block of threads per world (Warp tiles, cuSolverDx on CUDA;
    the tile shape is a compile-time constant, hence a kernel set per ``nv``). Launch with ``wp.launch_tiled``,
    dim nworld, ``block_dim=TILE_BLOCK_DIM``:

    - ``factor_m(dt_damping, dof_damping, qM, qLD)``: the factor L (lower, zeros above) of
      qM + dt_damping diag(dof_damping), float32;
    - ``solve_m(qLD, b, x)``: x = (L L^T)^-1 b, float32;
    - ``factor_solve_m(dt_damping, dof_damping, qM, b, qLD, x)``: both in one launch, the factor kept in qLD.
    """

    @wp.kernel(enable_backward=False, module="unique")
    def factor_m(
        dt_damping: float,
        dof_damping: wp.array[float],
        qM: wp.array3d[float],
        qLD: wp.array3d[float],
    ):
        worldid = wp.tid()
        a = wp.tile_load(qM[worldid], shape=(nv, nv))
        a = wp.tile_diag_add(a, wp.tile_load(dof_damping, shape=nv) * dt_damping)
        wp.tile_cholesky_inplace(a)
        wp.tile_store(qLD[worldid], a)

    @wp.kernel(enable_backward=False, module="unique")
    def solve_m(qLD: wp.array3d[float], b: wp.array2d[float], x: wp.array2d[float]):
        worldid = wp.tid()
        lower = wp.tile_load(qLD[worldid], shape=(nv, nv))
        wp.tile_store(x[worldid], wp.tile_cholesky_solve(lower, wp.tile_load(b[worldid], shape=nv)))

    @wp.kernel(enable_backward=False, module="unique")
    def factor_solve_m(
        dt_damping: float,
        dof_damping: wp.array[float],
        qM: wp.array3d[float],
        b: wp.array2d[float],
        qLD: wp.array3d[float],
        x: wp.array2d[float],
    ):
        worldid = wp.tid()
        a = wp.tile_load(qM[worldid], shape=(nv, nv))
        a = wp.tile_diag_add(a, wp.tile_load(dof_damping, shape=nv) * dt_damping)
        wp.tile_cholesky_inplace(a)
        wp.tile_store(qLD[worldid], a)
        wp.tile_store(x[worldid], wp.tile_cholesky_solve(a, wp.tile_load(b[worldid], shape=nv)))

    return types.SimpleNamespace(factor_m=factor_m, solve_m=solve_m, factor_solve_m=factor_solve_m)


@wp.kernel(enable_backward=False)
def solve_m_adjoint(
    # Data in:
    adj_b: wp.array2d[float],
    x: wp.array2d[float],
    # Data out:
    adj_M: wp.array3d[float],
):
    """adj_M -= adj_b x^T, the matrix part of the adjoint of x = M^-1 b. Launch dim: (nworld, nv, nv)."""
    worldid, i, j = wp.tid()
    adj_M[worldid, i, j] -= adj_b[worldid, i] * x[worldid, j]


@wp.kernel
def implicit_actuators(
    # Model:
    h: float,
    actuator_trnid: wp.array[int],
    actuator_gear: wp.array[wp.vec3],
    actuator_bias: wp.array[wp.vec3],
    actuator_forcerange: wp.array[wp.vec2],
    actuator_forcelimited: wp.array[int],
    jnt_type: wp.array[int],
    jnt_dofadr: wp.array[int],
    dof_actfrclimited: wp.array[int],
    dof_actfrcrange: wp.array[wp.vec2],
    # Data in:
    actuator_force: wp.array2d[float],
    qfrc_actuator: wp.array2d[float],
    # Data out:
    qH: wp.array3d[float],
):
    """implicitfast's matrix, actuator part, as mjd_actuator_vel (qH holds qM; the damping diagonal is added where
    it is factored): qH += h kv gear gear^T for each actuator with a velocity term (kv = -biasprm[2]: position and
    velocity actuators), except where its force is clamped at forcerange or its joint's total at actuatorfrcrange
    (MuJoCo skips those). Launch dim: (nworld, nu)."""
    worldid, actid = wp.tid()
    kv = -actuator_bias[actid][2]
    if kv == 0.0:
        return
    if actuator_forcelimited[actid] != 0:
        r = actuator_forcerange[actid]
        f = actuator_force[worldid, actid]
        if f <= r[0] or f >= r[1]:
            return
    jid = actuator_trnid[actid]
    gear = actuator_gear[actid]
    dadr = jnt_dofadr[jid]
    if dof_actfrclimited[dadr] != 0:
        r = dof_actfrcrange[dadr]
        q = qfrc_actuator[worldid, dadr]
        if q <= r[0] or q >= r[1]:
            return
    if jnt_type[jid] == JNT_BALL:
        for i in range(3):
            for j in range(3):
                wp.atomic_add(qH, worldid, dadr + i, dadr + j, h * kv * gear[i] * gear[j])
    else:
        wp.atomic_add(qH, worldid, dadr, dadr, h * kv * gear[0] * gear[0])


@wp.kernel
def integrate_euler(
    # Model:
    dt: float,
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    qacc: wp.array2d[float],
    # Data out:
    qpos_out: wp.array2d[float],
    qvel_out: wp.array2d[float],
):
    """As mj_Euler's advance: qvel += dt qacc, then qpos integrated with the new qvel as mj_integratePos (body-frame
    angular velocity for free and ball joints, quaternions renormalized). Launch dim: (nworld, njnt)."""
    worldid, jid = wp.tid()
    jtype = jnt_type[jid]
    qadr = jnt_qposadr[jid]
    dadr = jnt_dofadr[jid]
    nlin = int(1)
    if jtype == JNT_FREE:
        nlin = 3
    elif jtype == JNT_BALL:
        nlin = 0
    for i in range(nlin):
        v = qvel[worldid, dadr + i] + dt * qacc[worldid, dadr + i]
        qvel_out[worldid, dadr + i] = v
        qpos_out[worldid, qadr + i] = qpos[worldid, qadr + i] + dt * v
    if jtype == JNT_FREE or jtype == JNT_BALL:
        radr = qadr + nlin
        rdof = dadr + nlin
        w = wp.vec3(
            qvel[worldid, rdof] + dt * qacc[worldid, rdof],
            qvel[worldid, rdof + 1] + dt * qacc[worldid, rdof + 1],
            qvel[worldid, rdof + 2] + dt * qacc[worldid, rdof + 2],
        )
        for i in range(3):
            qvel_out[worldid, rdof + i] = w[i]
        q = quat_normalize(qpos_quat(qpos, worldid, radr))
        store_qpos_quat(qpos_out, worldid, radr, quat_normalize(wp.mul(q, quat_exp(dt * w))))


@wp.kernel
def advance_time(dt: float, time: wp.array[float], time_out: wp.array[float]):
    """time_out = time + dt. Launch dim: nworld."""
    worldid = wp.tid()
    time_out[worldid] = time[worldid] + dt


@wp.kernel
def pd_control(
    # Model:
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    jnt_bodyid: wp.array[int],
    jnt_actadr: wp.array[int],
    dof_motor: wp.array[int],
    dof_servo: wp.array[int],
    body_kp: wp.array[float],
    actuator_ctrlrange: wp.array[wp.vec2],
    # Data in:
    qpos: wp.array2d[float],
    action: wp.array2d[float],
    # Data out:
    ctrl: wp.array2d[float],
):
    """DeepMimic's PD control, stiffness part: the torque kp (target - q) of each actuated joint, clamped to the
    torque limits (the motors' ctrlrange) and written to the motor of each dof. A ball joint's target is the
    rotation vector ``action[actadr:actadr+3]`` relative to the parent and its error the rotation vector of
    ``q^-1 target`` (in the child frame, as the ball's dofs); a hinge or slide target is ``action[actadr]``. The
    damping part, kd, is the joints' ``damping``, which the Euler integrator treats implicitly. A hinge or slide
    driven by a servo (a position actuator) gets the target itself as its ``ctrl``: the actuator applies its own
    kp, kv and limits. Launch dim: (nworld, njnt)."""
    worldid, jntid = wp.tid()
    adr = jnt_actadr[jntid]
    if adr < 0:
        return
    kp = body_kp[jnt_bodyid[jntid]]
    dadr = jnt_dofadr[jntid]
    if jnt_type[jntid] == JNT_BALL:
        q = quat_normalize(qpos_quat(qpos, worldid, jnt_qposadr[jntid]))
        target = quat_exp(wp.vec3(action[worldid, adr], action[worldid, adr + 1], action[worldid, adr + 2]))
        err = quat_log(quat_diff(q, target))
        for i in range(3):
            motor = dof_motor[dadr + i]
            r = actuator_ctrlrange[motor]
            ctrl[worldid, motor] = wp.clamp(kp * err[i], r[0], r[1])
    else:
        motor = dof_motor[dadr]
        if dof_servo[dadr]:
            ctrl[worldid, motor] = action[worldid, adr]
            return
        r = actuator_ctrlrange[motor]
        ctrl[worldid, motor] = wp.clamp(kp * (action[worldid, adr] - qpos[worldid, jnt_qposadr[jntid]]), r[0], r[1])

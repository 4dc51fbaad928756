"""Constraint rows: joint and tendon limits, equality constraints, contacts and friction loss, with their impedance
and reference acceleration (MuJoCo's engine_core_constraint). Collision is kernels/collision.py, the solver
kernels/solver.py; the fixed row layout of every world is :func:`wmimic.constraint.constraint_layout`.

A row that is not instantiated this step (limit not reached, contact slot empty) has ``efc_D = 0`` and adds nothing
to the problem; its Jacobian row is not rewritten (stale), as MuJoCo's efc arrays past nefc. A row's Jacobian is
zero outside the dofs it can touch (``efc_dof``): those entries are never written, and the row loops visit those
dofs only.

Problem (MuJoCo's primal, pyramidal cones): minimize over qacc
    1/2 (qacc - qacc_smooth)' M (qacc - qacc_smooth) + sum_r s_r(J_r qacc - aref_r),
with s(x) = 1/2 D min(0, x)^2 for a limit or contact row and, for a friction-loss row, the Huber function
1/2 D x^2 for |x| < R f, f |x| - 1/2 R f^2 beyond (its force -s'(x) saturates at +-f; an equality row is one with
f = +inf, 1/2 D x^2 everywhere); strictly convex, so Newton's method reaches MuJoCo's solution (kernels/solver.py).
"""

from __future__ import annotations

import warp as wp

from .math import JNT_BALL, MINVAL, qpos_quat, quat_from_wxyz, quat_log, quat_normalize

WRAP_JOINT = wp.constant(1)
WRAP_PULLEY = wp.constant(2)
WRAP_SITE = wp.constant(3)
"""Tendon wrap types, numbered as mjtWrap (those wmimic simulates: wmimic.support.check_model refuses the others)."""
EQ_CONNECT = wp.constant(0)
EQ_WELD = wp.constant(1)
EQ_JOINT = wp.constant(2)
"""Equality types, numbered as mjtEq (those wmimic simulates; wmimic.support._EQ_SIMULATED)."""

vec5 = wp.types.vector(length=5, dtype=wp.float32)


@wp.kernel
def limit_rows(
    # Model:
    lim_jnt: wp.array[int],
    lim_side: wp.array[int],
    jnt_type: wp.array[int],
    jnt_qposadr: wp.array[int],
    jnt_dofadr: wp.array[int],
    jnt_range: wp.array[wp.vec2],
    jnt_margin: wp.array[float],
    # Data in:
    qpos: wp.array2d[float],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Joint-limit rows as mj_instantiateLimit, the first rows of the layout: two per limited hinge or slide (a
    side has dist = side (range[side] - q) and J = -side on its dof), one per limited ball joint (dist =
    max(range) - angle and J = -axis on its three dofs). A row is instantiated when dist < margin. Thread k writes
    the joint's k-th dof. Launch dim: (nworld, nlimit, 3); row = limit slot."""
    worldid, row, k = wp.tid()
    jid = lim_jnt[row]
    dadr = jnt_dofadr[jid]
    isball = jnt_type[jid] == JNT_BALL
    if k > 0 and not isball:
        return
    dofid = dadr + k
    margin = jnt_margin[jid]
    r = jnt_range[jid]
    dist = float(0.0)
    jval = float(0.0)
    if isball:
        rotvec = quat_log(quat_normalize(qpos_quat(qpos, worldid, jnt_qposadr[jid])))
        angle = wp.length(rotvec)
        axis = wp.vec3(1.0, 0.0, 0.0)
        if angle > MINVAL:
            axis = rotvec / angle
        dist = wp.max(r[0], r[1]) - angle
        jval = -axis[k]
    else:
        side = lim_side[row]
        value = qpos[worldid, jnt_qposadr[jid]]
        if side < 0:
            dist = value - r[0]
        else:
            dist = r[1] - value
        jval = -float(side)
    active = dist < margin
    efc_J[worldid, row, dofid] = wp.where(active, jval, 0.0)
    if k == 0:
        efc_pos[worldid, row] = dist
        efc_margin[worldid, row] = margin
        efc_active[worldid, row] = wp.where(active, 1, 0)


@wp.func
def _point_jac(cd: wp.spatial_vector, r: wp.vec3) -> wp.vec3:
    """The velocity of a point at offset r from its tree's centre of mass per unit velocity of a dof (cdof)."""
    return wp.vec3(cd[3], cd[4], cd[5]) + wp.cross(wp.vec3(cd[0], cd[1], cd[2]), r)


@wp.func
def _site_pos(worldid: int, w: int, wrap_body: wp.array[int], wrap_local: wp.array[wp.vec3],
              xpos: wp.array2d[wp.vec3], xmat: wp.array2d[wp.mat33]) -> wp.vec3:
    """The world position of site wrap ``w``'s site."""
    b = wrap_body[w]
    return xpos[worldid, b] + xmat[worldid, b] @ wrap_local[w]


@wp.kernel
def tendon(
    # Model:
    tendon_adr: wp.array[int],
    tendon_num: wp.array[int],
    wrap_type: wp.array[int],
    wrap_qposadr: wp.array[int],
    wrap_dofadr: wp.array[int],
    wrap_body: wp.array[int],
    wrap_local: wp.array[wp.vec3],
    wrap_coef: wp.array[float],
    body_rootid: wp.array[int],
    body_dofmask: wp.array2d[int],
    ten_dofadr: wp.array[int],
    ten_dofnum: wp.array[int],
    ten_dof: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    xpos: wp.array2d[wp.vec3],
    xmat: wp.array2d[wp.mat33],
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    # Data out:
    ten_length: wp.array2d[float],
    ten_J: wp.array3d[float],
):
    """As mj_tendon: each tendon's length and Jacobian. A fixed tendon's length is sum coef q over its joints (J:
    the coefficients, summed where a joint appears twice); a spatial one's the sum of the straight segments between
    consecutive sites, each divided by the divisor of the last pulley before it (a pulley also starts a new
    branch), with J = sum u' (J_next - J_prev) / divisor, u the segment's direction and J the sites' point
    Jacobians. Writes J on the tendon's dofs (``ten_dof``) only. Launch dim: (nworld, ntendon)."""
    worldid, t = wp.tid()
    adr = tendon_adr[t]
    end = adr + tendon_num[t]
    length = float(0.0)
    divisor = float(1.0)
    prev = int(-1)  # the previous site wrap of the current branch
    for w in range(adr, end):
        kind = wrap_type[w]
        if kind == WRAP_JOINT:
            length += wrap_coef[w] * qpos[worldid, wrap_qposadr[w]]
        elif kind == WRAP_PULLEY:
            divisor = wrap_coef[w]
            prev = -1
        elif kind == WRAP_SITE:
            if prev >= 0:
                length += wp.length(_site_pos(worldid, w, wrap_body, wrap_local, xpos, xmat)
                                    - _site_pos(worldid, prev, wrap_body, wrap_local, xpos, xmat)) / divisor
            prev = w
    ten_length[worldid, t] = length
    dadr = ten_dofadr[t]
    for n in range(ten_dofnum[t]):
        dofid = ten_dof[dadr + n]
        cd = cdof[worldid, dofid]
        jval = float(0.0)
        divisor = float(1.0)
        prev = int(-1)
        for w in range(adr, end):
            kind = wrap_type[w]
            if kind == WRAP_JOINT:
                if wrap_dofadr[w] == dofid:
                    jval += wrap_coef[w]
            elif kind == WRAP_PULLEY:
                divisor = wrap_coef[w]
                prev = -1
            elif kind == WRAP_SITE:
                if prev >= 0:
                    p1 = _site_pos(worldid, prev, wrap_body, wrap_local, xpos, xmat)
                    p2 = _site_pos(worldid, w, wrap_body, wrap_local, xpos, xmat)
                    seg = p2 - p1
                    size = wp.length(seg)
                    if size > MINVAL:
                        b1 = wrap_body[prev]
                        b2 = wrap_body[w]
                        dv = wp.vec3(0.0)
                        if body_dofmask[b2, dofid] != 0:
                            dv += _point_jac(cd, p2 - subtree_com[worldid, body_rootid[b2]])
                        if body_dofmask[b1, dofid] != 0:
                            dv -= _point_jac(cd, p1 - subtree_com[worldid, body_rootid[b1]])
                        jval += wp.dot(seg, dv) / (size * divisor)
                prev = w
        ten_J[worldid, t, dofid] = jval


@wp.kernel
def tendon_limit_rows(
    # Model:
    nlimit: int,
    tlim_tendon: wp.array[int],
    tlim_side: wp.array[int],
    tendon_range: wp.array[wp.vec2],
    tendon_margin: wp.array[float],
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    # Data in:
    ten_length: wp.array2d[float],
    ten_J: wp.array3d[float],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Tendon-limit rows as mj_instantiateLimit, two per limited tendon (the length and Jacobian from
    :func:`tendon`: a fixed tendon's coefficients on its joints' dofs, a spatial tendon's segment directions through
    its sites' point Jacobians): dist = L - range[0] on the lower side and range[1] - L on the upper, J = -side
    ten_J, instantiated when dist < margin. Launch dim: (nworld, ntendonlimit); slot k is efc row nlimit + k."""
    worldid, k = wp.tid()
    t = tlim_tendon[k]
    side = tlim_side[k]
    row = nlimit + k
    length = ten_length[worldid, t]
    r = tendon_range[t]
    dist = wp.where(side < 0, length - r[0], r[1] - length)
    margin = tendon_margin[t]
    active = dist < margin
    efc_pos[worldid, row] = dist
    efc_margin[worldid, row] = margin
    efc_active[worldid, row] = wp.where(active, 1, 0)
    if not active:
        return
    adr = efc_dofadr[row]
    for n in range(efc_dofnum[row]):
        dofid = efc_dof[adr + n]
        efc_J[worldid, row, dofid] = -float(side) * ten_J[worldid, t, dofid]


@wp.kernel
def tendon_passive(
    # Model:
    spring: int,
    damper: int,
    tendon_stiffness: wp.array[float],
    tendon_lengthspring: wp.array[wp.vec2],
    tendon_damping: wp.array[float],
    ten_dofadr: wp.array[int],
    ten_dofnum: wp.array[int],
    ten_dof: wp.array[int],
    # Data in:
    qvel: wp.array2d[float],
    ten_length: wp.array2d[float],
    ten_J: wp.array3d[float],
    # Data out:
    qfrc_passive: wp.array2d[float],
):
    """As mj_passive's tendon springs and dampers: the force -stiffness (L - lo) below the spring's dead band
    [lo, hi], -stiffness (L - hi) above it, minus damping times the tendon's velocity J qvel, added to qfrc_passive
    through J, tendon after tendon by one thread per world (the same sums in every run). Launch dim: nworld, after
    the joints' (kernels/dynamics.passive)."""
    worldid = wp.tid()
    for t in range(ten_dofnum.shape[0]):
        adr = ten_dofadr[t]
        n = ten_dofnum[t]
        vel = float(0.0)
        for i in range(n):
            dofid = ten_dof[adr + i]
            vel += ten_J[worldid, t, dofid] * qvel[worldid, dofid]
        length = ten_length[worldid, t]
        band = tendon_lengthspring[t]
        stretch = wp.where(length > band[1], length - band[1], wp.where(length < band[0], length - band[0], 0.0))
        force = -float(spring) * tendon_stiffness[t] * stretch - float(damper) * tendon_damping[t] * vel
        if force == 0.0:
            continue
        for i in range(n):
            dofid = ten_dof[adr + i]
            wp.atomic_add(qfrc_passive, worldid, dofid, ten_J[worldid, t, dofid] * force)


@wp.kernel
def equality_rows(
    # Model:
    eq_type: wp.array[int],
    eq_obj1id: wp.array[int],
    eq_obj2id: wp.array[int],
    eq_efcadr: wp.array[int],
    eq_data: wp.array2d[float],
    eq_qposadr1: wp.array[int],
    eq_dofadr1: wp.array[int],
    eq_qposadr2: wp.array[int],
    eq_dofadr2: wp.array[int],
    eq_ref: wp.array[wp.vec2],
    eq_relpose: wp.array[wp.quat],
    body_rootid: wp.array[int],
    body_dofmask: wp.array2d[int],
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    # Data in:
    qpos: wp.array2d[float],
    qvel: wp.array2d[float],
    xpos: wp.array2d[wp.vec3],
    xquat: wp.array2d[wp.vec4],
    xmat: wp.array2d[wp.mat33],
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    cvel: wp.array2d[wp.spatial_vector],
    cdof_dot: wp.array2d[wp.spatial_vector],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
    efc_jdotv: wp.array2d[float],
):
    """Equality rows as mj_instantiateEquality (body semantics), always instantiated:

    - connect: pos = p1 - p2 for the anchors p1 = x1 + R1 data[0:3] and p2 = x2 + R2 data[3:6], J the difference
      of the two bodies' point Jacobians there (3 rows);
    - weld: the same with the anchors p1 = x1 + R1 data[3:6], p2 = x2 + R2 data[0:3], then the orientation error
      torquescale * vec(conj(q2) q1 relpose) and its Jacobian 0.5 torquescale vec(conj(q2) (w1 - w2) q1 relpose)
      per dof, w the bodies' rotational Jacobian columns (3 + 3 rows);
    - joint: pos = q1 - ref1 - data[0] - poly(q2 - ref2) with poly = data[1] x + ... + data[4] x^4, J = e1 - poly'
      e2 (1 row; without a second joint pos = q1 - ref1 - data[0], J = e1).

    For a connect or weld, ``efc_jdotv`` gets (dJ/dt) qvel of its rows, which MuJoCo 4.0 subtracts from aref
    (mj_Jdotv): the anchors' velocity-product accelerations, sum over the dofs of cdof_dot_lin + cdof_dot_ang x r
    + cdof_ang x v_point, and for a weld's orientation rows the exact derivative of the error's Jacobian along qvel
    (with the orientations' derivatives 0.5 (0, w) q), as MuJoCo's aref carries it.

    Launch dim: (nworld, neq)."""
    worldid, e = wp.tid()
    row = eq_efcadr[e]
    kind = eq_type[e]
    if kind == EQ_JOINT:
        pos = qpos[worldid, eq_qposadr1[e]] - eq_ref[e][0] - eq_data[e, 0]
        deriv = float(0.0)
        if eq_qposadr2[e] >= 0:
            x = qpos[worldid, eq_qposadr2[e]] - eq_ref[e][1]
            pos -= x * (eq_data[e, 1] + x * (eq_data[e, 2] + x * (eq_data[e, 3] + x * eq_data[e, 4])))
            deriv = eq_data[e, 1] + x * (2.0 * eq_data[e, 2] + x * (3.0 * eq_data[e, 3] + x * 4.0 * eq_data[e, 4]))
            efc_J[worldid, row, eq_dofadr2[e]] = -deriv
        efc_J[worldid, row, eq_dofadr1[e]] = 1.0
        efc_pos[worldid, row] = pos
        efc_margin[worldid, row] = 0.0
        efc_active[worldid, row] = 1
        return
    b1 = eq_obj1id[e]
    b2 = eq_obj2id[e]
    weld = kind == EQ_WELD
    a1 = wp.where(weld, 3, 0)  # the eq_data offset of body 1's anchor
    a2 = wp.where(weld, 0, 3)
    p1 = xpos[worldid, b1] + xmat[worldid, b1] @ wp.vec3(eq_data[e, a1], eq_data[e, a1 + 1], eq_data[e, a1 + 2])
    p2 = xpos[worldid, b2] + xmat[worldid, b2] @ wp.vec3(eq_data[e, a2], eq_data[e, a2 + 1], eq_data[e, a2 + 2])
    r1 = p1 - subtree_com[worldid, body_rootid[b1]]
    r2 = p2 - subtree_com[worldid, body_rootid[b2]]
    v1 = cvel[worldid, b1]
    v2 = cvel[worldid, b2]
    w1 = wp.vec3(v1[0], v1[1], v1[2])
    w2 = wp.vec3(v2[0], v2[1], v2[2])
    pv1 = wp.vec3(v1[3], v1[4], v1[5]) + wp.cross(w1, r1)  # the anchors' velocities
    pv2 = wp.vec3(v2[3], v2[4], v2[5]) + wp.cross(w2, r2)
    cpos = p1 - p2
    n = wp.where(weld, 6, 3)
    for k in range(3):
        efc_pos[worldid, row + k] = cpos[k]
    q = wp.quat_identity()  # q1 relpose
    qc2 = wp.quat_identity()  # conj(q2)
    scale = float(0.0)
    if weld:
        scale = eq_data[e, 10]
        q = quat_from_wxyz(xquat[worldid, b1]) * eq_relpose[e]
        qc2 = wp.quat_inverse(quat_from_wxyz(xquat[worldid, b2]))
        err = qc2 * q
        efc_pos[worldid, row + 3] = scale * err[0]
        efc_pos[worldid, row + 4] = scale * err[1]
        efc_pos[worldid, row + 5] = scale * err[2]
    for k in range(n):
        efc_margin[worldid, row + k] = 0.0
        efc_active[worldid, row + k] = 1
    jdv = wp.vec3(0.0)  # (dJ/dt) qvel of the translation rows
    jrdv = wp.vec3(0.0)  # of the rotational Jacobian difference
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        dofid = efc_dof[adr + t]
        cd = cdof[worldid, dofid]
        cdd = cdof_dot[worldid, dofid]
        ang = wp.vec3(cd[0], cd[1], cd[2])
        angd = wp.vec3(cdd[0], cdd[1], cdd[2])
        v = qvel[worldid, dofid]
        jac = wp.vec3(0.0)
        w = wp.vec3(0.0)
        if body_dofmask[b1, dofid] != 0:
            jac += _point_jac(cd, r1)
            w += ang
            jdv += (_point_jac(cdd, r1) + wp.cross(ang, pv1)) * v
            jrdv += angd * v
        if body_dofmask[b2, dofid] != 0:
            jac -= _point_jac(cd, r2)
            w -= ang
            jdv -= (_point_jac(cdd, r2) + wp.cross(ang, pv2)) * v
            jrdv -= angd * v
        for k in range(3):
            efc_J[worldid, row + k, dofid] = jac[k]
        if weld:
            dq = (qc2 * wp.quat(w[0], w[1], w[2], 0.0)) * q
            for k in range(3):
                efc_J[worldid, row + 3 + k, dofid] = 0.5 * scale * dq[k]
    for k in range(3):
        efc_jdotv[worldid, row + k] = jdv[k]
    if weld:
        q2 = quat_from_wxyz(xquat[worldid, b2])
        # the orientations' time derivatives 0.5 (0, w) q for the world-frame angular velocities w
        qd1 = wp.quat(w1[0], w1[1], w1[2], 0.0) * quat_from_wxyz(xquat[worldid, b1]) * 0.5
        qd2c = wp.quat_inverse(wp.quat(w2[0], w2[1], w2[2], 0.0) * q2 * 0.5)  # conj of q2's
        dw = w1 - w2
        qt = (qd2c * wp.quat(dw[0], dw[1], dw[2], 0.0)) * q + (qc2 * wp.quat(jrdv[0], jrdv[1], jrdv[2], 0.0)) * q \
            + (qc2 * wp.quat(dw[0], dw[1], dw[2], 0.0)) * (qd1 * eq_relpose[e])
        for k in range(3):
            efc_jdotv[worldid, row + 3 + k] = 0.5 * scale * qt[k]


@wp.kernel
def friction_rows(
    # Model:
    njmax: int,
    nfriction: int,
    fric_dof: wp.array[int],
    fric_tendon: wp.array[int],
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    # Data in:
    ten_J: wp.array3d[float],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Friction-loss rows as mj_instantiateFriction, the last rows of the layout: one per dof with frictionloss
    (J = 1 on the dof, MuJoCo's mjCNSTR_FRICTION_DOF), then one per tendon with frictionloss (J = the tendon's
    Jacobian); pos and margin 0, always instantiated. Launch dim: (nworld, nfriction); row k is efc row
    njmax - nfriction + k."""
    worldid, k = wp.tid()
    row = njmax - nfriction + k
    t = fric_tendon[k]
    if t < 0:
        efc_J[worldid, row, fric_dof[k]] = 1.0
    else:
        adr = efc_dofadr[row]
        for n in range(efc_dofnum[row]):
            dofid = efc_dof[adr + n]
            efc_J[worldid, row, dofid] = ten_J[worldid, t, dofid]
    efc_pos[worldid, row] = 0.0
    efc_margin[worldid, row] = 0.0
    efc_active[worldid, row] = 1


@wp.kernel
def contact_rows(
    # Model:
    con_geom1: wp.array[int],
    con_geom2: wp.array[int],
    con_efcadr: wp.array[int],
    con_dim: wp.array[int],
    con_friction: wp.array[wp.vec2],
    con_includemargin: wp.array[float],
    geom_bodyid: wp.array[int],
    body_rootid: wp.array[int],
    body_dofmask: wp.array2d[int],
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    # Data in:
    subtree_com: wp.array2d[wp.vec3],
    cdof: wp.array2d[wp.spatial_vector],
    contact_dist: wp.array2d[float],
    contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Contact rows as mj_instantiateContact: the difference of the two bodies' point Jacobians at the contact,
    for the contacts within ``includemargin`` (MuJoCo 4.0 detects contacts within margin + gap and excludes those
    beyond margin from the constraints), in the contact frame; pyramidal edges J_n +- mu_k J_tk, one pair per
    tangent (four rows a slot for condim 3, one for a frictionless condim-1 contact). A contact slot is one of the
    contacts a geom pair can produce (``PAIR_SLOTS`` in kernels/collision.py: a plane with a sphere 1, a capsule 2,
    a box 4; ...), so the buffers hold every contact the model can make and cannot overflow. Writes the Jacobian
    of an instantiated slot on the dofs its rows can touch (``efc_dof``, the dofs that move one of its bodies) only.
    Launch dim: (nworld, nconmax)."""
    worldid, slot = wp.tid()
    row = con_efcadr[slot]
    dim = con_dim[slot]
    dist = contact_dist[worldid, slot]
    margin = con_includemargin[slot]
    # a contact found within margin + gap but not within margin is MuJoCo's excluded contact: no rows
    active = wp.where(dist < margin, contact_active[worldid, slot], 0)
    for k in range(wp.where(dim == 1, 1, 4)):
        efc_pos[worldid, row + k] = dist
        efc_margin[worldid, row + k] = margin
        efc_active[worldid, row + k] = active
    if active == 0:
        return
    b2 = geom_bodyid[con_geom2[slot]]
    b1 = geom_bodyid[con_geom1[slot]]
    p = contact_pos[worldid, slot]
    r2 = p - subtree_com[worldid, body_rootid[b2]]
    r1 = p - subtree_com[worldid, body_rootid[b1]]
    frame = contact_frame[worldid, slot]
    mu = con_friction[slot]
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        dofid = efc_dof[adr + t]
        cd = cdof[worldid, dofid]
        jac = wp.vec3(0.0)
        if body_dofmask[b2, dofid] != 0:
            jac += _point_jac(cd, r2)
        if body_dofmask[b1, dofid] != 0:
            jac -= _point_jac(cd, r1)
        jn = frame[0, 0] * jac[0] + frame[0, 1] * jac[1] + frame[0, 2] * jac[2]
        if dim == 1:
            efc_J[worldid, row, dofid] = jn
        else:
            jt1 = frame[1, 0] * jac[0] + frame[1, 1] * jac[1] + frame[1, 2] * jac[2]
            jt2 = frame[2, 0] * jac[0] + frame[2, 1] * jac[1] + frame[2, 2] * jac[2]
            efc_J[worldid, row, dofid] = jn + mu[0] * jt1
            efc_J[worldid, row + 1, dofid] = jn - mu[0] * jt1
            efc_J[worldid, row + 2, dofid] = jn + mu[1] * jt2
            efc_J[worldid, row + 3, dofid] = jn - mu[1] * jt2


@wp.kernel
def efc_row_list(
    # Model:
    njmax: int,
    # Data in:
    efc_active: wp.array2d[int],
    # Data out:
    efc_rows: wp.array2d[int],
    nefc: wp.array[int],
):
    """The instantiated rows of each world in row order (the first nefc of ``efc_rows``), so that the solver's
    per-world loops visit those only. Launch dim: nworld."""
    worldid = wp.tid()
    n = int(0)
    for r in range(njmax):
        if efc_active[worldid, r] != 0:
            efc_rows[worldid, n] = r
            n += 1
    nefc[worldid] = n


@wp.func
def impedance(solimp: vec5, pos: float, margin: float) -> float:
    """MuJoCo's impedance d(r) in [dmin, dmax] of the violation r = |pos - margin| over the width solimp[2]."""
    if solimp[0] == solimp[1] or solimp[2] <= MINVAL:
        return 0.5 * (solimp[0] + solimp[1])
    x = wp.abs((pos - margin) / solimp[2])
    if x >= 1.0:
        return solimp[1]
    if x <= 0.0:
        return solimp[0]
    mid = solimp[3]
    power = solimp[4]
    y = x
    if power != 1.0:
        if x <= mid:
            y = wp.pow(x, power) / wp.pow(mid, power - 1.0)
        else:
            y = 1.0 - wp.pow(1.0 - x, power) / wp.pow(1.0 - mid, power - 1.0)
    return solimp[0] + y * (solimp[1] - solimp[0])


@wp.kernel
def efc_params(
    # Model:
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    efc_solimp: wp.array[vec5],
    efc_k: wp.array[float],
    efc_b: wp.array[float],
    efc_diagapprox: wp.array[float],
    efc_rscale: wp.array[float],
    efc_impadr: wp.array[int],
    efc_impnum: wp.array[int],
    # Data in:
    qvel: wp.array2d[float],
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
    efc_jdotv: wp.array2d[float],
    # Data out:
    efc_R: wp.array2d[float],
    efc_D: wp.array2d[float],
    efc_aref: wp.array2d[float],
):
    """As mj_makeImpedance and mj_referenceConstraint: R = (1 - imp) / imp diagApprox (pyramidal contacts:
    2 mu^2 R with mu = friction[0] / sqrt(impratio), on every edge), D = 1 / R, and
    aref = -B (J qvel) - K imp (pos - margin). Launch dim: (nworld, njmax)."""
    worldid, row = wp.tid()
    if efc_active[worldid, row] == 0:
        efc_R[worldid, row] = 0.0
        efc_D[worldid, row] = 0.0
        efc_aref[worldid, row] = 0.0
        return
    pos = efc_pos[worldid, row]
    margin = efc_margin[worldid, row]
    violation = pos
    if efc_impnum[row] > 1:  # a connect's or weld's rows share the impedance at the norm of their violations
        v2 = float(0.0)
        for k in range(efc_impnum[row]):
            p = efc_pos[worldid, efc_impadr[row] + k]
            v2 += p * p
        violation = wp.sqrt(v2)
    imp = impedance(efc_solimp[row], violation, margin)
    r = wp.max(MINVAL, (1.0 - imp) * efc_diagapprox[row] / imp) * efc_rscale[row]
    vel = float(0.0)
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        i = efc_dof[adr + t]
        vel += efc_J[worldid, row, i] * qvel[worldid, i]
    efc_R[worldid, row] = r
    efc_D[worldid, row] = 1.0 / r
    aref = -efc_b[row] * vel - efc_k[row] * imp * (pos - margin)
    if efc_impnum[row] > 1:  # a connect's or weld's row: less (dJ/dt) qvel, as MuJoCo 4.0's mj_Jdotv
        aref -= efc_jdotv[worldid, row]
    efc_aref[worldid, row] = aref

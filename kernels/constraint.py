"""Constraint rows: joint limits and contacts, with their impedance and reference acceleration (MuJoCo's
engine_core_constraint, reimplemented). Collision is kernels/collision.py, the solver kernels/solver.py.

Layout. Every world has the same fixed rows: first one per joint-limit slot (two per limited hinge or slide, one
per limited ball joint), then the rows of each contact slot (four for a pyramidal condim-3 contact, one for a
frictionless condim-1 contact). A contact slot is one of the contacts a geom pair can produce (``PAIR_SLOTS`` in
wmimic/io.py: a plane with a sphere 1, a capsule 2, a box 4; two spheres, or a sphere and a capsule, 1; two
capsules 2), so the buffers hold every contact the model can make and cannot overflow. A row that is not
instantiated this step (limit not reached, contact slot empty) has ``efc_D = 0`` and adds nothing to the problem;
its Jacobian row is not rewritten (stale), as MuJoCo's efc arrays past nefc. A row's Jacobian is zero outside the
dofs it can touch (``efc_dof``): those entries are never written, and the row loops visit the row's dofs only.

After the joint limits come the two sides of each limited fixed tendon (J = +-the tendon's coefficients on its
joints' dofs), and last the friction-loss rows, one per dof with ``frictionloss`` f > 0 (J = 1 on the dof, always
instantiated, MuJoCo's mjCNSTR_FRICTION_DOF).

Problem (MuJoCo's primal, pyramidal cones): minimize over qacc
    1/2 (qacc - qacc_smooth)' M (qacc - qacc_smooth) + sum_r s_r(J_r qacc - aref_r),
with s(x) = 1/2 D min(0, x)^2 for a limit or contact row and, for a friction-loss row, the Huber function
1/2 D x^2 for |x| < R f, f |x| - 1/2 R f^2 beyond (its force -s'(x) saturates at +-f); strictly convex, so
Newton's method with an exact line search reaches MuJoCo's solution.
"""

from __future__ import annotations

import warp as wp

from .math import JNT_BALL, MINVAL, qpos_quat, quat_log, quat_normalize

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
    """Joint-limit rows as mj_instantiateLimit: a hinge or slide side has dist = side (range[side] - q) and
    J = -side on its dof; a ball joint has dist = max(range) - angle and J = -axis on its three dofs. A row is
    instantiated when dist < margin. Thread k writes the joint's k-th dof. Launch dim: (nworld, nlimit, 3);
    row = limit slot."""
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


@wp.kernel
def tendon_limit_rows(
    # Model:
    nlimit: int,
    tlim_tendon: wp.array[int],
    tlim_side: wp.array[int],
    tendon_adr: wp.array[int],
    tendon_num: wp.array[int],
    tendon_range: wp.array[wp.vec2],
    tendon_margin: wp.array[float],
    wrap_qposadr: wp.array[int],
    wrap_dofadr: wp.array[int],
    wrap_coef: wp.array[float],
    # Data in:
    qpos: wp.array2d[float],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Limit rows of fixed tendons as mj_instantiateLimit: the tendon's length L = sum coef q over its joints
    (mj_tendon), dist = L - range[0] on the lower side and range[1] - L on the upper, J = -side coef on the joints'
    dofs (summed where a joint appears twice); instantiated when dist < margin. Launch dim: (nworld,
    ntendonlimit); slot k is efc row nlimit + k."""
    worldid, k = wp.tid()
    t = tlim_tendon[k]
    side = tlim_side[k]
    row = nlimit + k
    adr = tendon_adr[t]
    length = float(0.0)
    for w in range(adr, adr + tendon_num[t]):
        length += wrap_coef[w] * qpos[worldid, wrap_qposadr[w]]
    r = tendon_range[t]
    dist = wp.where(side < 0, length - r[0], r[1] - length)
    margin = tendon_margin[t]
    active = dist < margin
    for w in range(adr, adr + tendon_num[t]):
        efc_J[worldid, row, wrap_dofadr[w]] = 0.0
    if active:
        for w in range(adr, adr + tendon_num[t]):
            efc_J[worldid, row, wrap_dofadr[w]] += -float(side) * wrap_coef[w]
    efc_pos[worldid, row] = dist
    efc_margin[worldid, row] = margin
    efc_active[worldid, row] = wp.where(active, 1, 0)


@wp.kernel
def friction_rows(
    # Model:
    njmax: int,
    nfriction: int,
    fric_dof: wp.array[int],
    # Data out:
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
):
    """Friction-loss rows as mj_instantiateFriction: J = 1 on the dof, pos and margin 0, always instantiated.
    Launch dim: (nworld, nfriction); row k is efc row njmax - nfriction + k."""
    worldid, k = wp.tid()
    row = njmax - nfriction + k
    efc_J[worldid, row, fric_dof[k]] = 1.0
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
    beyond margin from the constraints),
    in the contact frame; pyramidal edges J_n +- mu_k J_tk, one pair per tangent. Writes the Jacobian of an
    instantiated slot on the dofs its rows can touch (``efc_dof``, the dofs that move one of its bodies) only (see
    the module's layout). Launch dim: (nworld, nconmax)."""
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
        ang = wp.vec3(cd[0], cd[1], cd[2])
        lin = wp.vec3(cd[3], cd[4], cd[5])
        jac = wp.vec3(0.0)
        if body_dofmask[b2, dofid] != 0:
            jac += lin + wp.cross(ang, r2)
        if body_dofmask[b1, dofid] != 0:
            jac -= lin + wp.cross(ang, r1)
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
    # Data in:
    qvel: wp.array2d[float],
    efc_J: wp.array3d[float],
    efc_pos: wp.array2d[float],
    efc_margin: wp.array2d[float],
    efc_active: wp.array2d[int],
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
    imp = impedance(efc_solimp[row], pos, margin)
    r = wp.max(MINVAL, (1.0 - imp) * efc_diagapprox[row] / imp) * efc_rscale[row]
    vel = float(0.0)
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        i = efc_dof[adr + t]
        vel += efc_J[worldid, row, i] * qvel[worldid, i]
    efc_R[worldid, row] = r
    efc_D[worldid, row] = 1.0 / r
    efc_aref[worldid, row] = -efc_b[row] * vel - efc_k[row] * imp * (pos - margin)

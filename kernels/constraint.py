"""Contacts between primitives, joint limits and MuJoCo's soft-constraint problem solved by Newton's method
(MuJoCo's engine_collision_primitive, engine_core_constraint and engine_solver, reimplemented).

Layout. Every world has the same fixed rows: first one per joint-limit slot (two per limited hinge or slide, one
per limited ball joint), then the rows of each contact slot (four for a pyramidal condim-3 contact, one for a
frictionless condim-1 contact). A contact slot is one of the contacts a geom pair can produce (``PAIR_SLOTS`` in
wmimic/io.py: a plane with a sphere 1, a capsule 2, a box 4; two spheres, or a sphere and a capsule, 1; two
capsules 2), so the buffers hold every contact the model can make and cannot overflow. A row that is not
instantiated this step (limit not reached, contact slot empty) has ``efc_D = 0`` and adds nothing to the problem;
its Jacobian row is not rewritten (stale), as MuJoCo's efc arrays past nefc. A row's Jacobian is zero outside the
dofs it can touch (``efc_dof``): those entries are never written, and the row loops visit the row's dofs only.

Problem (MuJoCo's primal, pyramidal cones): minimize over qacc
    1/2 (qacc - qacc_smooth)' M (qacc - qacc_smooth) + sum_r 1/2 D_r min(0, J_r qacc - aref_r)^2,
strictly convex, so Newton's method with an exact line search reaches MuJoCo's solution.
"""

from __future__ import annotations

import functools
from typing import Any

import warp as wp

from .math import GEOM_BOX, GEOM_CAPSULE, GEOM_PLANE, GEOM_SPHERE, JNT_BALL, qpos_quat, quat_log, quat_normalize

vec5 = wp.types.vector(length=5, dtype=wp.float32)

MINVAL = wp.constant(1.0e-15)
PARALLEL_SIN2 = wp.constant(1.0e-6)
"""Capsule axes closer than 1e-3 rad are parallel for the capsule-capsule test (see ``_capsule_capsule``)."""
LS_ITERATIONS = wp.constant(40)
SOLVER_BLOCK_DIM = 32
"""Threads per world of the solver's block kernels (warm start, gradient, line search) on CUDA: one warp, which
timed faster than 64 threads (bench/RESULTS.md, H200, 2026-12-13)."""


@wp.func
def make_frame(normal: wp.vec3, tangent: wp.vec3) -> wp.mat33:
    """Contact frame as mju_makeFrame: rows normal, first tangent (the hint ``tangent`` made orthogonal, or
    (0, 1, 0), or (0, 0, 1) when the hint is empty), and their cross product."""
    t = tangent
    if wp.dot(t, t) < 0.25:
        if normal[1] < 0.5 and normal[1] > -0.5:
            t = wp.vec3(0.0, 1.0, 0.0)
        else:
            t = wp.vec3(0.0, 0.0, 1.0)
    t = wp.normalize(t - normal * wp.dot(normal, t))
    b = wp.cross(normal, t)
    return wp.mat33(normal[0], normal[1], normal[2], t[0], t[1], t[2], b[0], b[1], b[2])


@wp.func
def _store_contact(
    slot: int, worldid: int, dist: float, pos: wp.vec3, frame: wp.mat33,
    contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3], contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
):
    contact_dist[worldid, slot] = dist
    contact_pos[worldid, slot] = pos
    contact_frame[worldid, slot] = frame
    contact_active[worldid, slot] = 1


@wp.func
def _plane_geom(
    slot: int, worldid: int, margin: float, p1: wp.vec3, mat1: wp.mat33, gtype: int, size: wp.vec3, p2: wp.vec3,
    mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against sphere, capsule or box, as mjc_PlaneSphere, mjc_PlaneCapsule and mjc_PlaneBox: the normal is
    the plane's z axis, ``dist`` the signed distance, the position midway between the two surfaces. A capsule's two
    cap centres fill its two slots in order (+axis, -axis) and its frame's first tangent is the capsule axis; a
    box's corners below the plane fill its four slots in corner order."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    if gtype == GEOM_SPHERE:
        cdist = wp.dot(p2 - p1, normal)
        if cdist <= margin + size[0]:
            dist = cdist - size[0]
            _store_contact(slot, worldid, dist, p2 - normal * (0.5 * dist + size[0]),
                           make_frame(normal, wp.vec3(0.0)), contact_dist, contact_pos, contact_frame,
                           contact_active)
    elif gtype == GEOM_CAPSULE:
        axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
        frame = make_frame(normal, axis)
        for k in range(2):
            sgn = 1.0 - 2.0 * float(k)
            c = p2 + axis * (sgn * size[1])
            cdist = wp.dot(c - p1, normal)
            if cdist <= margin + size[0]:
                dist = cdist - size[0]
                _store_contact(slot + k, worldid, dist, c - normal * (0.5 * dist + size[0]), frame, contact_dist,
                               contact_pos, contact_frame, contact_active)
    elif gtype == GEOM_BOX:
        center = wp.dot(p2 - p1, normal)
        frame = make_frame(normal, wp.vec3(0.0))
        cnt = int(0)
        for i in range(8):
            if cnt < 4:
                local = wp.vec3(size[0], size[1], size[2])
                if (i & 1) == 0:
                    local[0] = -size[0]
                if (i & 2) == 0:
                    local[1] = -size[1]
                if (i & 4) == 0:
                    local[2] = -size[2]
                corner = mat2 * local
                ldist = wp.dot(normal, corner)
                if center + ldist <= margin and ldist <= 0.0:
                    dist = center + ldist
                    _store_contact(slot + cnt, worldid, dist, p2 + corner - normal * (0.5 * dist), frame,
                                   contact_dist, contact_pos, contact_frame, contact_active)
                    cnt += 1


@wp.func
def _sphere_sphere(
    slot: int, worldid: int, margin: float, p1: wp.vec3, r1: float, mat1: wp.mat33, p2: wp.vec3, r2: float,
    mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
) -> int:
    """Two spheres (or the nearest points of two segments with radii), as MuJoCo's sphere-sphere test: the normal
    from the first centre to the second (for coincident centres the cross product of the geoms' z axes, or +x),
    the position on it at the first radius plus half the distance. Returns the contacts stored (0 or 1)."""
    dif = p2 - p1
    reach = margin + r1 + r2
    d2 = wp.dot(dif, dif)
    if d2 > reach * reach:
        return 0
    length = wp.sqrt(d2)
    dist = length - r1 - r2
    normal = wp.vec3(1.0, 0.0, 0.0)
    if length >= MINVAL:
        normal = dif / length
    else:
        n = wp.cross(wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2]), wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2]))
        if wp.length(n) >= MINVAL:
            normal = wp.normalize(n)
    _store_contact(slot, worldid, dist, p1 + normal * (r1 + 0.5 * dist), make_frame(normal, wp.vec3(0.0)),
                   contact_dist, contact_pos, contact_frame, contact_active)
    return 1


@wp.func
def _capsule_capsule(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Two capsules as MuJoCo 4.0's capsule-capsule test: the nearest points of the two segments (clipped to them)
    as two spheres; for parallel axes two contacts at the ends of the segments' overlap along capsule 1's axis
    (the behaviour of MuJoCo 4.0.1, measured: tests/test_contact.py). Parallel here is sin^2 of the angle between
    the axes below ``PARALLEL_SIN2`` (1e-3 rad): float32 cannot resolve MuJoCo's own threshold (between 2e-5 and
    2e-4 rad), so between the two the branches differ."""
    a1 = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2]) * size1[1]
    a2 = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2]) * size2[1]
    dif = p1 - p2
    ma = wp.dot(a1, a1)
    mb = -wp.dot(a1, a2)
    mc = wp.dot(a2, a2)
    u = -wp.dot(a1, dif)
    v = wp.dot(a2, dif)
    det = ma * mc - mb * mb
    if det >= PARALLEL_SIN2 * ma * mc:
        x1 = (mc * u - mb * v) / det
        x2 = (ma * v - mb * u) / det
        if x1 > 1.0:
            x1 = 1.0
            x2 = (v - mb) / mc
        elif x1 < -1.0:
            x1 = -1.0
            x2 = (v + mb) / mc
        if x2 > 1.0:
            x2 = 1.0
            x1 = wp.clamp((u - mb) / ma, -1.0, 1.0)
        elif x2 < -1.0:
            x2 = -1.0
            x1 = wp.clamp((u + mb) / ma, -1.0, 1.0)
        _sphere_sphere(slot, worldid, margin, p1 + a1 * x1, size1[0], mat1, p2 + a2 * x2, size2[0], mat2,
                       contact_dist, contact_pos, contact_frame, contact_active)
    else:
        # Parallel: the two ends of the segments' overlap along capsule 1's axis (ascending), each as the point of
        # segment 1 there and the nearest point of segment 2 to it; disjoint segments give their nearest ends twice.
        n1 = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
        e2a = wp.dot(p2 - a2 - p1, n1)
        e2b = wp.dot(p2 + a2 - p1, n1)
        lo = wp.max(-size1[1], wp.min(e2a, e2b))
        hi = wp.min(size1[1], wp.max(e2a, e2b))
        n = int(0)
        for k in range(2):
            q1 = p1 + n1 * wp.clamp(wp.where(k == 0, lo, hi), -size1[1], size1[1])
            q2 = p2 + a2 * wp.clamp(wp.dot(q1 - p2, a2) / mc, -1.0, 1.0)
            n += _sphere_sphere(slot + n, worldid, margin, q1, size1[0], mat1, q2, size2[0], mat2, contact_dist,
                                contact_pos, contact_frame, contact_active)


@wp.kernel
def collide(
    # Model:
    pair_geom1: wp.array[int],
    pair_geom2: wp.array[int],
    pair_slot: wp.array[int],
    pair_nslot: wp.array[int],
    pair_margin: wp.array[float],
    geom_type: wp.array[int],
    geom_size: wp.array[wp.vec3],
    # Data in:
    geom_xpos: wp.array2d[wp.vec3],
    geom_xmat: wp.array2d[wp.mat33],
    # Data out:
    contact_dist: wp.array2d[float],
    contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
):
    """As mj_collision's narrow phase for the model's geom pairs (geom1 of the lower type, as MuJoCo orders them),
    dispatched on the pair's types: plane against sphere, capsule or box; sphere-sphere; sphere-capsule (the
    capsule's nearest segment point as a sphere); capsule-capsule. A pair's slots are cleared, then filled in
    order. Launch dim: (nworld, npair)."""
    worldid, pairid = wp.tid()
    g1 = pair_geom1[pairid]
    g2 = pair_geom2[pairid]
    slot = pair_slot[pairid]
    margin = pair_margin[pairid]
    for k in range(pair_nslot[pairid]):
        contact_active[worldid, slot + k] = 0
    t1 = geom_type[g1]
    t2 = geom_type[g2]
    p1 = geom_xpos[worldid, g1]
    p2 = geom_xpos[worldid, g2]
    mat1 = geom_xmat[worldid, g1]
    mat2 = geom_xmat[worldid, g2]
    size1 = geom_size[g1]
    size2 = geom_size[g2]
    if t1 == GEOM_PLANE:
        _plane_geom(slot, worldid, margin, p1, mat1, t2, size2, p2, mat2, contact_dist, contact_pos, contact_frame,
                    contact_active)
    elif t1 == GEOM_SPHERE and t2 == GEOM_SPHERE:
        _sphere_sphere(slot, worldid, margin, p1, size1[0], mat1, p2, size2[0], mat2, contact_dist, contact_pos,
                       contact_frame, contact_active)
    elif t1 == GEOM_SPHERE and t2 == GEOM_CAPSULE:
        axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
        x = wp.clamp(wp.dot(axis, p1 - p2), -size2[1], size2[1])
        _sphere_sphere(slot, worldid, margin, p1, size1[0], mat1, p2 + axis * x, size2[0], mat2, contact_dist,
                       contact_pos, contact_frame, contact_active)
    elif t1 == GEOM_CAPSULE and t2 == GEOM_CAPSULE:
        _capsule_capsule(slot, worldid, margin, p1, size1, mat1, p2, size2, mat2, contact_dist, contact_pos,
                         contact_frame, contact_active)


@wp.kernel
def contact_count(
    # Model:
    con_geom1: wp.array[int],
    con_geom2: wp.array[int],
    geom_bodyid: wp.array[int],
    # Data in:
    contact_active: wp.array2d[int],
    # Data out:
    ncon: wp.array[int],
    body_contact: wp.array2d[int],
):
    """``ncon`` per world and the per-body ground-contact flag (a contact with a geom of the world body: the
    floor, for the early termination; contacts between two bodies do not count). Launch dim: (nworld, nconmax);
    both zeroed."""
    worldid, slot = wp.tid()
    if contact_active[worldid, slot] == 0:
        return
    wp.atomic_add(ncon, worldid, 1)
    if geom_bodyid[con_geom1[slot]] == 0:
        body_contact[worldid, geom_bodyid[con_geom2[slot]]] = 1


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
    in the contact frame; pyramidal edges J_n +- mu_k J_tk, one pair per tangent. Writes the Jacobian of an
    instantiated slot on the dofs its rows can touch (``efc_dof``, the dofs that move one of its bodies) only (see
    the module's layout). Launch dim: (nworld, nconmax)."""
    worldid, slot = wp.tid()
    row = con_efcadr[slot]
    dim = con_dim[slot]
    active = contact_active[worldid, slot]
    dist = contact_dist[worldid, slot]
    margin = con_includemargin[slot]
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


f64 = wp.float64


@wp.func
def _row_cost(dr: f64, x: f64) -> f64:
    """A row's constraint cost 1/2 D min(0, x)^2 at x = J qacc - aref."""
    return f64(0.5) * dr * wp.min(x, f64(0.0)) * x


@wp.func
def _gauss_cost(ma: f64, qfrc_smooth: float, qacc: f64, qacc_smooth: float) -> f64:
    """A dof's Gauss term 1/2 (M qacc - qfrc_smooth)_i (qacc - qacc_smooth)_i, with ma = (M qacc)_i."""
    return f64(0.5) * (ma - f64(qfrc_smooth)) * (qacc - f64(qacc_smooth))


@wp.func
def _row_dot(
    x0: f64, worldid: int, row: int, efc_dofadr: wp.array[int], efc_dofnum: wp.array[int], efc_dof: wp.array[int],
    efc_J: wp.array3d[float], v: wp.array2d[f64],
) -> f64:
    """x0 + J_row v in float64, over the dofs the row can touch (``efc_dof``)."""
    x = x0
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        i = efc_dof[adr + t]
        x += f64(efc_J[worldid, row, i]) * v[worldid, i]
    return x


@wp.func
def _m_row_dot(worldid: int, i: int, nv: int, qM: wp.array3d[float], v: wp.array2d[Any]) -> f64:
    """Row i of qM times v, in float64 (v float32 or float64)."""
    x = f64(0.0)
    for j in range(nv):
        x += f64(qM[worldid, i, j]) * f64(v[worldid, j])
    return x


@wp.func
def _block_sum(x: f64) -> f64:
    """Sum over the threads of the block (every thread gets it; on the CPU the block is one thread)."""
    return wp.tile_sum(wp.tile(x))[0]


@wp.func_native("WP_TILE_SYNC();")
def _block_sync():
    """Barrier of the block's threads: what any of them wrote before it, all of them read after it (nothing to do
    when the block is one thread)."""
    ...


@wp.func
def _active_list(
    worldid: int, lane: int, nthread: int, efc_rows: wp.array2d[int], nefc: wp.array[int],
    efc_state: wp.array2d[int], solver_active: wp.array2d[int], solver_nactive: wp.array[int],
) -> int:
    """Lists the world's active rows in row order (``solver_active``, the first ``solver_nactive``) and returns
    their count to every thread of the block. The block's last thread builds the list between two barriers: the
    last, so that the CPU's cooperative blocks, which run their threads in order between barriers, would show a
    missing barrier."""
    _block_sync()
    if lane == nthread - 1:
        n = int(0)
        for k in range(nefc[worldid]):
            r = efc_rows[worldid, k]
            if efc_state[worldid, r] != 0:
                solver_active[worldid, n] = r
                n += 1
        solver_nactive[worldid] = n
    _block_sync()
    return solver_nactive[worldid]


@wp.func
def _gradient(
    worldid: int, lane: int, nthread: int, nv: int, nactive: int, qfrc_smooth: wp.array2d[float],
    solver_Ma: wp.array2d[f64], solver_active: wp.array2d[int], efc_J: wp.array3d[float], efc_D: wp.array2d[float],
    efc_Jaref: wp.array2d[f64], solver_grad: wp.array2d[f64],
) -> f64:
    """The cost gradient Ma - qfrc_smooth + J' (D Jaref over the active rows) on this thread's dofs; returns the
    block's squared norm of it."""
    g2 = f64(0.0)
    for i in range(lane, nv, nthread):
        g = solver_Ma[worldid, i] - f64(qfrc_smooth[worldid, i])
        for k in range(nactive):
            r = solver_active[worldid, k]
            g += f64(efc_J[worldid, r, i]) * f64(efc_D[worldid, r]) * efc_Jaref[worldid, r]
        solver_grad[worldid, i] = g
        g2 += g * g
    return _block_sum(g2)


@wp.kernel
def solver_init(
    # Model:
    nv: int,
    warmstart: int,
    iterations: int,
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    # Data in:
    qM: wp.array3d[float],
    qfrc_smooth: wp.array2d[float],
    qacc_smooth: wp.array2d[float],
    qacc_warmstart: wp.array2d[float],
    efc_rows: wp.array2d[int],
    nefc: wp.array[int],
    efc_J: wp.array3d[float],
    efc_D: wp.array2d[float],
    efc_aref: wp.array2d[float],
    # Data out:
    solver_qacc: wp.array2d[f64],
    solver_cost: wp.array[f64],
    solver_niter: wp.array[int],
    solver_done: wp.array[int],
    efc_Jaref: wp.array2d[f64],
    efc_Jp: wp.array2d[f64],
    efc_state: wp.array2d[int],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    solver_Ma: wp.array2d[f64],
    solver_grad: wp.array2d[f64],
):
    """The solver's starting point: the warm start (the previous step's qacc) when its cost is lower than
    qacc_smooth's, as MuJoCo does (done at once when ``iterations`` is 0). The costs: the rows' (:func:`_row_cost`)
    at both points, and the Gauss term 1/2 (M qacc - qfrc_smooth)' (qacc - qacc_smooth) at the warm start (0 at
    qacc_smooth). Then, at the start: Jaref = J qacc - aref (``efc_Jp`` holds the warm start's meanwhile), the row
    states (active, quadratic, where Jaref < 0), the active rows' list, Ma = M qacc and the gradient. One block per
    world, its threads sharing rows and dofs. Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    nthread = wp.block_dim()
    nrow = nefc[worldid]
    cost = f64(0.0)
    warm = f64(0.0)
    for k in range(lane, nrow, nthread):
        row = efc_rows[worldid, k]
        dr = f64(efc_D[worldid, row])
        xs = -f64(efc_aref[worldid, row])
        xw = xs
        adr = efc_dofadr[row]
        for t in range(efc_dofnum[row]):
            i = efc_dof[adr + t]
            jval = f64(efc_J[worldid, row, i])
            xs += jval * f64(qacc_smooth[worldid, i])
            xw += jval * f64(qacc_warmstart[worldid, i])
        efc_Jaref[worldid, row] = xs
        efc_Jp[worldid, row] = xw
        cost += _row_cost(dr, xs)
        warm += _row_cost(dr, xw)
    for i in range(lane, nv, nthread):
        ma = _m_row_dot(worldid, i, nv, qM, qacc_warmstart)
        solver_Ma[worldid, i] = ma
        warm += _gauss_cost(ma, qfrc_smooth[worldid, i], f64(qacc_warmstart[worldid, i]), qacc_smooth[worldid, i])
    cost = _block_sum(cost)
    warm = _block_sum(warm)
    use_warm = warmstart != 0 and warm < cost
    for k in range(lane, nrow, nthread):
        row = efc_rows[worldid, k]
        x = wp.where(use_warm, efc_Jp[worldid, row], efc_Jaref[worldid, row])
        efc_Jaref[worldid, row] = x
        efc_state[worldid, row] = wp.where(x < f64(0.0), 1, 0)
    for i in range(lane, nv, nthread):
        solver_qacc[worldid, i] = f64(wp.where(use_warm, qacc_warmstart[worldid, i], qacc_smooth[worldid, i]))
        if not use_warm:
            solver_Ma[worldid, i] = _m_row_dot(worldid, i, nv, qM, qacc_smooth)
    nactive = _active_list(worldid, lane, nthread, efc_rows, nefc, efc_state, solver_active, solver_nactive)
    _gradient(worldid, lane, nthread, nv, nactive, qfrc_smooth, solver_Ma, solver_active, efc_J, efc_D, efc_Jaref,
              solver_grad)
    if lane == 0:
        solver_cost[worldid] = wp.where(use_warm, warm, cost)
        solver_niter[worldid] = 0
        solver_done[worldid] = wp.where(iterations > 0, 0, 1)


@wp.kernel
def solver_hessian(
    # Model:
    h_pair_i: wp.array[int],
    h_pair_j: wp.array[int],
    # Data in:
    qM: wp.array3d[float],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    efc_J: wp.array3d[float],
    efc_D: wp.array2d[float],
    solver_done: wp.array[int],
    # Data out:
    solver_H: wp.array3d[f64],
):
    """H = M + J' diag(D over active rows) J on the lower triangle's pairs (i, j) that can be nonzero (``h_pair``:
    the mass matrix's (dof, ancestor dof), and the dof pairs of the two bodies of a contact between two moving
    bodies), the rows those of ``solver_active``; the other entries stay 0 from allocation. Launch dim:
    (nworld, nhpair)."""
    worldid, pairid = wp.tid()
    if solver_done[worldid] != 0:
        return
    i = h_pair_i[pairid]
    j = h_pair_j[pairid]
    h = f64(qM[worldid, i, j])
    for k in range(solver_nactive[worldid]):
        r = solver_active[worldid, k]
        h += f64(efc_D[worldid, r]) * f64(efc_J[worldid, r, i]) * f64(efc_J[worldid, r, j])
    solver_H[worldid, i, j] = h


@functools.cache
def newton_kernel(nv: int) -> wp.Kernel:
    """The Newton direction for ``nv`` dofs (the tile shape is a compile-time constant, hence a kernel per ``nv``):
    search = H^-1 grad by a tiled float64 Cholesky of H's lower triangle (cuSolverDx on CUDA), then, with
    p = -search, M p and J p of the instantiated rows, for the worlds not done. One block per world.
    Launch: ``wp.launch_tiled``, dim nworld."""

    @wp.kernel(enable_backward=False, module="unique")
    def solver_newton(
        # Model:
        efc_dofadr: wp.array[int],
        efc_dofnum: wp.array[int],
        efc_dof: wp.array[int],
        # Data in:
        qM: wp.array3d[float],
        efc_rows: wp.array2d[int],
        nefc: wp.array[int],
        efc_J: wp.array3d[float],
        solver_grad: wp.array2d[f64],
        solver_done: wp.array[int],
        solver_H: wp.array3d[f64],
        # Data out:
        solver_search: wp.array2d[f64],
        solver_Mp: wp.array2d[f64],
        efc_Jp: wp.array2d[f64],
    ):
        worldid, lane = wp.tid()
        if solver_done[worldid] != 0:
            return
        nthread = wp.block_dim()
        h = wp.tile_load(solver_H[worldid], shape=(nv, nv))
        wp.tile_cholesky_inplace(h)
        wp.tile_store(solver_search[worldid], wp.tile_cholesky_solve(h, wp.tile_load(solver_grad[worldid], shape=nv)))
        _block_sync()
        for i in range(lane, nv, nthread):
            solver_Mp[worldid, i] = -_m_row_dot(worldid, i, nv, qM, solver_search)
        for k in range(lane, nefc[worldid], nthread):
            row = efc_rows[worldid, k]
            efc_Jp[worldid, row] = -_row_dot(f64(0.0), worldid, row, efc_dofadr, efc_dofnum, efc_dof, efc_J,
                                             solver_search)

    return solver_newton


@wp.kernel
def solver_update(
    # Model:
    nv: int,
    iterations: int,
    tolerance: float,
    scale: float,
    # Data in:
    efc_rows: wp.array2d[int],
    nefc: wp.array[int],
    qfrc_smooth: wp.array2d[float],
    qacc_smooth: wp.array2d[float],
    efc_J: wp.array3d[float],
    efc_D: wp.array2d[float],
    efc_Jp: wp.array2d[f64],
    solver_Mp: wp.array2d[f64],
    solver_search: wp.array2d[f64],
    # Data in/out:
    efc_Jaref: wp.array2d[f64],
    solver_Ma: wp.array2d[f64],
    solver_qacc: wp.array2d[f64],
    solver_cost: wp.array[f64],
    solver_niter: wp.array[int],
    solver_done: wp.array[int],
    # Data out:
    efc_state: wp.array2d[int],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    solver_grad: wp.array2d[f64],
    solver_continue: wp.array[int],
):
    """One iteration's move, as MuJoCo's Newton solver makes it. Exact line search along p = -search: the cost is
    a convex piecewise quadratic in the step alpha, whose derivative is found to vanish by safeguarded Newton
    iterations in a bracket. Then qacc += alpha p, Ma += alpha M p and Jaref += alpha J p (updated, not recomputed,
    as MuJoCo does), the row states and the active rows' list, the new cost and the gradient. Last MuJoCo's
    convergence test: done when the scaled improvement or the scaled gradient norm is below tolerance, or at the
    iteration limit; otherwise the loop's flag is raised. The rows visited are the instantiated ones
    (``efc_rows``), whose D is positive. One block per world: the threads share the dofs and rows, sums are block
    reductions, so every thread takes the same branches. Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    if solver_done[worldid] != 0:
        return
    nthread = wp.block_dim()
    zero = f64(0.0)
    c1 = zero
    c2 = zero
    for i in range(lane, nv, nthread):
        p = -solver_search[worldid, i]
        c1 += p * (solver_Ma[worldid, i] - f64(qfrc_smooth[worldid, i]))
        c2 += p * solver_Mp[worldid, i]
    c1 = _block_sum(c1)
    c2 = _block_sum(c2)
    lo = zero
    hi = f64(-1.0)
    alpha = f64(1.0)
    nrow = nefc[worldid]
    for _ in range(LS_ITERATIONS):
        g = zero
        h = zero
        for k in range(lane, nrow, nthread):
            r = efc_rows[worldid, k]
            dr = f64(efc_D[worldid, r])
            jp = efc_Jp[worldid, r]
            x = efc_Jaref[worldid, r] + alpha * jp
            if x < zero:
                g += dr * jp * x
                h += dr * jp * jp
        g = c1 + alpha * c2 + _block_sum(g)
        h = c2 + _block_sum(h)
        if g < zero:
            lo = alpha
        else:
            hi = alpha
        if wp.abs(g) <= f64(1.0e-12) * wp.abs(c1) or h <= zero:
            break
        step = alpha - g / h
        if hi >= zero and (step <= lo or step >= hi):
            step = f64(0.5) * (lo + hi)
        if wp.abs(step - alpha) <= f64(1.0e-12) * wp.abs(alpha):
            alpha = step
            break
        alpha = step
    cost = zero
    for i in range(lane, nv, nthread):
        a = solver_qacc[worldid, i] - alpha * solver_search[worldid, i]
        ma = solver_Ma[worldid, i] + alpha * solver_Mp[worldid, i]
        solver_qacc[worldid, i] = a
        solver_Ma[worldid, i] = ma
        cost += _gauss_cost(ma, qfrc_smooth[worldid, i], a, qacc_smooth[worldid, i])
    for k in range(lane, nrow, nthread):
        r = efc_rows[worldid, k]
        x = efc_Jaref[worldid, r] + alpha * efc_Jp[worldid, r]
        efc_Jaref[worldid, r] = x
        efc_state[worldid, r] = wp.where(x < zero, 1, 0)
        cost += _row_cost(f64(efc_D[worldid, r]), x)
    cost = _block_sum(cost)
    improvement = f64(scale) * (solver_cost[worldid] - cost)
    niter = solver_niter[worldid] + 1
    nactive = _active_list(worldid, lane, nthread, efc_rows, nefc, efc_state, solver_active, solver_nactive)
    gnorm = f64(scale) * wp.sqrt(_gradient(worldid, lane, nthread, nv, nactive, qfrc_smooth, solver_Ma,
                                           solver_active, efc_J, efc_D, efc_Jaref, solver_grad))
    if lane == 0:
        solver_cost[worldid] = cost
        solver_niter[worldid] = niter
        if improvement < f64(tolerance) or gnorm < f64(tolerance) or niter >= iterations:
            solver_done[worldid] = 1
        else:
            solver_continue[0] = 1


@wp.kernel
def solver_finish(
    # Model:
    nv: int,
    njmax: int,
    # Data in:
    efc_D: wp.array2d[float],
    efc_J: wp.array3d[float],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    solver_qacc: wp.array2d[f64],
    # Data in/out:
    efc_Jaref: wp.array2d[f64],
    efc_state: wp.array2d[int],
    # Data out:
    efc_force: wp.array2d[float],
    qacc: wp.array2d[float],
    qfrc_constraint: wp.array2d[float],
    qacc_warmstart: wp.array2d[float],
):
    """The solution: efc_force = -D Jaref on the active rows (0 elsewhere; Jaref and state zeroed on the rows not
    instantiated), qfrc_constraint = J' efc_force, qacc from the solver, kept as the next step's warm start. One
    block per world. Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    nthread = wp.block_dim()
    for r in range(lane, njmax, nthread):
        dr = efc_D[worldid, r]
        if dr == 0.0:
            efc_Jaref[worldid, r] = f64(0.0)
            efc_state[worldid, r] = 0
        efc_force[worldid, r] = wp.where(efc_state[worldid, r] != 0, float(-f64(dr) * efc_Jaref[worldid, r]), 0.0)
    _block_sync()
    nactive = solver_nactive[worldid]
    for i in range(lane, nv, nthread):
        f = float(0.0)
        for k in range(nactive):
            r = solver_active[worldid, k]
            f += efc_J[worldid, r, i] * efc_force[worldid, r]
        qfrc_constraint[worldid, i] = f
        a = float(solver_qacc[worldid, i])
        qacc[worldid, i] = a
        qacc_warmstart[worldid, i] = a


@wp.kernel
def total_force(
    # Data in:
    qfrc_smooth: wp.array2d[float],
    qfrc_constraint: wp.array2d[float],
    # Data out:
    qfrc_total: wp.array2d[float],
):
    """qfrc_smooth + qfrc_constraint, the right-hand side of Euler's implicit-damping solve.
    Launch dim: (nworld, nv)."""
    worldid, i = wp.tid()
    qfrc_total[worldid, i] = qfrc_smooth[worldid, i] + qfrc_constraint[worldid, i]

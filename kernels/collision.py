"""Contacts between primitive geoms (MuJoCo's mj_collision narrow phase, engine_collision_primitive,
reimplemented): one kernel, ``collide``, dispatching on the pair's geom types (the table of pairs and their contact
slots is ``PAIR_SLOTS`` in wmimic/io.py), and the per-world contact count.
"""

from __future__ import annotations

import warp as wp

from .math import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_PLANE, GEOM_SPHERE, MINVAL

PARALLEL_SIN2 = wp.constant(1.0e-6)
"""Capsule axes closer than 1e-3 rad are parallel for the capsule-capsule test (see ``_capsule_capsule``)."""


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
def _plane_cylinder(
    slot: int, worldid: int, margin: float, p1: wp.vec3, normal: wp.vec3, size: wp.vec3, p2: wp.vec3,
    mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against cylinder, as mjc_PlaneCylinder: the rim point of the cap nearer the plane that reaches
    deepest, then the same rim point of the other cap, then two more points of the nearer cap's rim 120 degrees to
    either side; none when the deepest point is beyond the margin."""
    axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
    prjaxis = wp.dot(normal, axis)
    if prjaxis > 0.0:
        axis = -axis
        prjaxis = -prjaxis
    dist0 = wp.dot(p2 - p1, normal)
    vec = axis * prjaxis - normal
    len_sqr = wp.dot(vec, vec)
    if len_sqr >= MINVAL * MINVAL:
        vec = vec * (size[0] / wp.sqrt(len_sqr))
    else:  # the caps parallel to the plane: any rim point, the cylinder's x axis
        vec = wp.vec3(mat2[0, 0], mat2[1, 0], mat2[2, 0]) * size[0]
    prjvec = wp.dot(vec, normal)
    axis = axis * size[1]
    prjaxis = prjaxis * size[1]
    frame = make_frame(normal, wp.vec3(0.0))
    dist = dist0 + prjaxis + prjvec
    if dist > margin:
        return
    _store_contact(slot, worldid, dist, p2 + vec + axis - normal * (0.5 * dist), frame, contact_dist, contact_pos,
                   contact_frame, contact_active)
    cnt = int(1)
    dist = dist0 - prjaxis + prjvec
    if dist <= margin:
        _store_contact(slot + cnt, worldid, dist, p2 + vec - axis - normal * (0.5 * dist), frame, contact_dist,
                       contact_pos, contact_frame, contact_active)
        cnt += 1
    dist = dist0 + prjaxis - 0.5 * prjvec
    if dist <= margin:
        side = wp.normalize(wp.cross(vec, axis)) * (size[0] * wp.sqrt(3.0) * 0.5)
        for k in range(2):
            sgn = 1.0 - 2.0 * float(k)
            _store_contact(slot + cnt, worldid, dist, p2 + side * sgn + axis - vec * 0.5 - normal * (0.5 * dist),
                           frame, contact_dist, contact_pos, contact_frame, contact_active)
            cnt += 1


@wp.func
def _plane_geom(
    slot: int, worldid: int, margin: float, p1: wp.vec3, mat1: wp.mat33, gtype: int, size: wp.vec3, p2: wp.vec3,
    mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against sphere, capsule, ellipsoid, cylinder or box, as MuJoCo's plane colliders (the ellipsoid's one
    contact at its deepest point, as MuJoCo 4.0 makes it): the normal is the plane's z axis, ``dist`` the signed
    distance, the position midway between the two surfaces. A capsule's two cap centres fill its two slots in order
    (+axis, -axis) and its frame's first tangent is the capsule axis; a box's corners below the plane fill its four
    slots in corner order."""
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
    elif gtype == GEOM_ELLIPSOID:
        # the support point against the normal: the ellipsoid's point s^2 d / |s d| for d = -normal in its frame
        d = wp.transpose(mat2) * (-normal)
        sd = wp.cw_mul(size, d)
        point = p2 + mat2 * (wp.cw_mul(size, sd) / wp.length(sd))
        dist = wp.dot(point - p1, normal)
        if dist <= margin:
            _store_contact(slot, worldid, dist, point - normal * (0.5 * dist), make_frame(normal, wp.vec3(0.0)),
                           contact_dist, contact_pos, contact_frame, contact_active)
    elif gtype == GEOM_CYLINDER:
        _plane_cylinder(slot, worldid, margin, p1, normal, size, p2, mat2, contact_dist, contact_pos, contact_frame,
                        contact_active)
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
def _sphere_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, r1: float, p2: wp.vec3, size2: wp.vec3, mat2: wp.mat33,
    contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3], contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
):
    """A sphere and a box, as MuJoCo's sphere-box test, in the box's frame: the box point nearest the sphere's
    centre; the normal from the centre to it, the position halfway between it and the sphere's deepest point. A
    centre inside the box takes the nearest face: the normal into the box through it, dist minus that face's
    distance and the radius."""
    center = wp.transpose(mat2) @ (p1 - p2)
    clamped = wp.vec3(wp.clamp(center[0], -size2[0], size2[0]), wp.clamp(center[1], -size2[1], size2[1]),
                      wp.clamp(center[2], -size2[2], size2[2]))
    gap = clamped - center
    dist = wp.length(gap)
    if dist - r1 > margin:
        return
    local = wp.vec3(0.0)
    nrm = wp.vec3(1.0, 0.0, 0.0)
    if dist <= MINVAL:
        closest = 2.0 * (size2[0] + size2[1] + size2[2])
        k = int(0)
        for i in range(6):
            face = wp.where(i % 2 == 1, 1.0, -1.0) * size2[i // 2] - center[i // 2]
            if closest > wp.abs(face):
                closest = wp.abs(face)
                k = i
        nearest = wp.vec3(0.0)
        nearest[k // 2] = wp.where(k % 2 == 1, -1.0, 1.0)
        local = center + nearest * (0.5 * (r1 - closest))
        nrm = nearest
        dist = -closest
    else:
        nrm = gap / dist
        local = 0.5 * clamped + 0.5 * (center + nrm * r1)
    normal = mat2 @ nrm
    _store_contact(slot, worldid, dist - r1, mat2 @ local + p2, make_frame(normal, wp.vec3(0.0)), contact_dist,
                   contact_pos, contact_frame, contact_active)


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
    dispatched on the pair's types: plane against sphere, capsule, ellipsoid, cylinder or box; sphere-sphere;
    sphere-capsule (the capsule's nearest segment point as a sphere); sphere-box; capsule-capsule. A pair's slots are
    cleared, then filled in order. Launch dim: (nworld, npair)."""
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
    elif t1 == GEOM_SPHERE and t2 == GEOM_BOX:
        _sphere_box(slot, worldid, margin, p1, size1[0], p2, size2, mat2, contact_dist, contact_pos, contact_frame,
                    contact_active)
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

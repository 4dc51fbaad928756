"""Contacts between primitive geoms, as MuJoCo's mj_collision narrow phase (engine_collision_primitive and
engine_collision_box): the table of supported geom-type pairs, ``COLLIDERS``, maps each pair to its collider and
its contact slots; the ``collide`` kernel is generated from it. Then the per-world contact count.

A collider is one ``@wp.func`` with the signature of :func:`plane_sphere` (geom 1 of the lower type, as MuJoCo
orders a pair; its slots cleared, filled from ``slot`` on) plus one entry in ``COLLIDERS``. The box colliders are in
kernels/collision_box.py.
"""

from __future__ import annotations

from typing import NamedTuple

import warp as wp

from .collision_box import BOX_MAXVERT, PARALLEL_SIN2, box_box, capsule_box, make_frame, sphere_box, store_contact
from .math import MINVAL, GeomType

COINCIDENT = wp.constant(2.0e-6)
"""Sphere centres closer than this, relative to their distance from the origin (at least 1 m), coincide for the
sphere-sphere test: about 16 float32 roundings of a position, where MuJoCo's own threshold (mjMINVAL, in float64)
is far below what float32 resolves. Centres that coincide by construction (segments meeting at a joint) land
within a few roundings of each other, and their normal then comes from the geoms' axes as MuJoCo's does."""


@wp.func
def plane_sphere(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against sphere, as mjc_PlaneSphere: the normal is the plane's z axis, dist the signed distance of the
    sphere's surface, the position midway between the two surfaces."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    cdist = wp.dot(p2 - p1, normal)
    if cdist <= margin + size2[0]:
        dist = cdist - size2[0]
        store_contact(slot, worldid, dist, p2 - normal * (0.5 * dist + size2[0]), make_frame(normal, wp.vec3(0.0)),
                      contact_dist, contact_pos, contact_frame, contact_active)


@wp.func
def plane_capsule(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against capsule, as mjc_PlaneCapsule: each cap's sphere as :func:`plane_sphere`, the cap centres
    filling the two slots in order (+axis, -axis); the frame's first tangent is the capsule axis."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
    frame = make_frame(normal, axis)
    for k in range(2):
        sgn = 1.0 - 2.0 * float(k)
        c = p2 + axis * (sgn * size2[1])
        cdist = wp.dot(c - p1, normal)
        if cdist <= margin + size2[0]:
            dist = cdist - size2[0]
            store_contact(slot + k, worldid, dist, c - normal * (0.5 * dist + size2[0]), frame, contact_dist,
                          contact_pos, contact_frame, contact_active)


@wp.func
def plane_ellipsoid(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against ellipsoid: one contact at the ellipsoid's deepest point, as MuJoCo 4.0 makes it, the position
    midway between it and the plane."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    # the support point against the normal: the ellipsoid's point s^2 d / |s d| for d = -normal in its frame
    d = wp.transpose(mat2) * (-normal)
    sd = wp.cw_mul(size2, d)
    point = p2 + mat2 * (wp.cw_mul(size2, sd) / wp.length(sd))
    dist = wp.dot(point - p1, normal)
    if dist <= margin:
        store_contact(slot, worldid, dist, point - normal * (0.5 * dist), make_frame(normal, wp.vec3(0.0)),
                      contact_dist, contact_pos, contact_frame, contact_active)


@wp.func
def plane_cylinder(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against cylinder, as mjc_PlaneCylinder: the rim point of the cap nearer the plane that reaches
    deepest, then the same rim point of the other cap, then two more points of the nearer cap's rim 120 degrees to
    either side; none when the deepest point is beyond the margin."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
    prjaxis = wp.dot(normal, axis)
    if prjaxis > 0.0:
        axis = -axis
        prjaxis = -prjaxis
    dist0 = wp.dot(p2 - p1, normal)
    vec = axis * prjaxis - normal
    len_sqr = wp.dot(vec, vec)
    if len_sqr >= MINVAL * MINVAL:
        vec = vec * (size2[0] / wp.sqrt(len_sqr))
    else:  # the caps parallel to the plane: any rim point, the cylinder's x axis
        vec = wp.vec3(mat2[0, 0], mat2[1, 0], mat2[2, 0]) * size2[0]
    prjvec = wp.dot(vec, normal)
    axis = axis * size2[1]
    prjaxis = prjaxis * size2[1]
    frame = make_frame(normal, wp.vec3(0.0))
    dist = dist0 + prjaxis + prjvec
    if dist > margin:
        return
    store_contact(slot, worldid, dist, p2 + vec + axis - normal * (0.5 * dist), frame, contact_dist, contact_pos,
                  contact_frame, contact_active)
    cnt = int(1)
    dist = dist0 - prjaxis + prjvec
    if dist <= margin:
        store_contact(slot + cnt, worldid, dist, p2 + vec - axis - normal * (0.5 * dist), frame, contact_dist,
                      contact_pos, contact_frame, contact_active)
        cnt += 1
    dist = dist0 + prjaxis - 0.5 * prjvec
    if dist <= margin:
        side = wp.normalize(wp.cross(vec, axis)) * (size2[0] * wp.sqrt(3.0) * 0.5)
        for k in range(2):
            sgn = 1.0 - 2.0 * float(k)
            store_contact(slot + cnt, worldid, dist, p2 + side * sgn + axis - vec * 0.5 - normal * (0.5 * dist),
                          frame, contact_dist, contact_pos, contact_frame, contact_active)
            cnt += 1


@wp.func
def plane_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Plane against box, as mjc_PlaneBox: the box's corners below the plane (within the margin) fill the four slots
    in corner order, each midway between the corner and the plane."""
    normal = wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    center = wp.dot(p2 - p1, normal)
    frame = make_frame(normal, wp.vec3(0.0))
    cnt = int(0)
    for i in range(8):
        if cnt < 4:
            local = wp.vec3(size2[0], size2[1], size2[2])
            if (i & 1) == 0:
                local[0] = -size2[0]
            if (i & 2) == 0:
                local[1] = -size2[1]
            if (i & 4) == 0:
                local[2] = -size2[2]
            corner = mat2 * local
            ldist = wp.dot(normal, corner)
            if center + ldist <= margin and ldist <= 0.0:
                dist = center + ldist
                store_contact(slot + cnt, worldid, dist, p2 + corner - normal * (0.5 * dist), frame, contact_dist,
                              contact_pos, contact_frame, contact_active)
                cnt += 1


@wp.func
def _raw_sphere_sphere(
    slot: int, worldid: int, margin: float, p1: wp.vec3, r1: float, mat1: wp.mat33, p2: wp.vec3, r2: float,
    mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
) -> int:
    """Two spheres (or the nearest points of two segments with radii), as mjraw_SphereSphere: the normal from the
    first centre to the second (for centres that coincide, :data:`COINCIDENT`, the cross product of the geoms' z
    axes, or +x), the position on it at the first radius plus half the distance. Returns the contacts stored (0 or
    1)."""
    dif = p2 - p1
    reach = margin + r1 + r2
    d2 = wp.dot(dif, dif)
    if d2 > reach * reach:
        return 0
    length = wp.sqrt(d2)
    dist = length - r1 - r2
    normal = wp.vec3(1.0, 0.0, 0.0)
    if length >= COINCIDENT * wp.max(1.0, wp.max(wp.length(p1), wp.length(p2))):
        normal = dif / length
    else:
        n = wp.cross(wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2]), wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2]))
        if wp.length(n) >= MINVAL:
            normal = wp.normalize(n)
    store_contact(slot, worldid, dist, p1 + normal * (r1 + 0.5 * dist), make_frame(normal, wp.vec3(0.0)),
                  contact_dist, contact_pos, contact_frame, contact_active)
    return 1


@wp.func
def sphere_sphere(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Two spheres, as mjc_SphereSphere (:func:`_raw_sphere_sphere` with their radii)."""
    _raw_sphere_sphere(slot, worldid, margin, p1, size1[0], mat1, p2, size2[0], mat2, contact_dist, contact_pos,
                       contact_frame, contact_active)


@wp.func
def sphere_capsule(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """A sphere and a capsule, as mjc_SphereCapsule: the point of the capsule's segment nearest the sphere's centre
    as a sphere of the capsule's radius (:func:`_raw_sphere_sphere`)."""
    axis = wp.vec3(mat2[0, 2], mat2[1, 2], mat2[2, 2])
    x = wp.clamp(wp.dot(axis, p1 - p2), -size2[1], size2[1])
    _raw_sphere_sphere(slot, worldid, margin, p1, size1[0], mat1, p2 + axis * x, size2[0], mat2, contact_dist,
                       contact_pos, contact_frame, contact_active)


@wp.func
def capsule_capsule(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Two capsules as MuJoCo 4.0's capsule-capsule test: the nearest points of the two segments (clipped to them)
    as two spheres; for parallel axes two contacts at the ends of the segments' overlap along capsule 1's axis
    (MuJoCo 4.0.1's behaviour, which tests/test_contact.py checks). Parallel here is sin^2 of the angle between the
    axes below ``PARALLEL_SIN2`` (1e-3 rad): float32 cannot resolve MuJoCo's own threshold (between 2e-5 and 2e-4
    rad), so between the two the branches differ."""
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
        _raw_sphere_sphere(slot, worldid, margin, p1 + a1 * x1, size1[0], mat1, p2 + a2 * x2, size2[0], mat2,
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
            n += _raw_sphere_sphere(slot + n, worldid, margin, q1, size1[0], mat1, q2, size2[0], mat2, contact_dist,
                                    contact_pos, contact_frame, contact_active)


class Collider(NamedTuple):
    """A geom-type pair's entry in :data:`COLLIDERS`."""

    func: wp.Function
    """The collider, with the signature of :func:`plane_sphere`."""
    nslot: int
    """The most contacts it makes: the pair's contact slots."""


COLLIDERS: dict[tuple[GeomType, GeomType], Collider] = {
    (GeomType.PLANE, GeomType.SPHERE): Collider(plane_sphere, 1),
    (GeomType.PLANE, GeomType.CAPSULE): Collider(plane_capsule, 2),
    (GeomType.PLANE, GeomType.ELLIPSOID): Collider(plane_ellipsoid, 1),
    (GeomType.PLANE, GeomType.CYLINDER): Collider(plane_cylinder, 4),
    (GeomType.PLANE, GeomType.BOX): Collider(plane_box, 4),
    (GeomType.SPHERE, GeomType.SPHERE): Collider(sphere_sphere, 1),
    (GeomType.SPHERE, GeomType.CAPSULE): Collider(sphere_capsule, 1),
    (GeomType.SPHERE, GeomType.BOX): Collider(sphere_box, 1),
    (GeomType.CAPSULE, GeomType.CAPSULE): Collider(capsule_capsule, 2),
    (GeomType.CAPSULE, GeomType.BOX): Collider(capsule_box, 2),
    (GeomType.BOX, GeomType.BOX): Collider(box_box, BOX_MAXVERT),
}
"""The geom-type pairs wmimic collides, keyed lower type first (MuJoCo's order within a pair), each with its
collider and its contact slots."""

PAIR_SLOTS: dict[tuple[int, int], int] = {(int(a), int(b)): c.nslot for (a, b), c in COLLIDERS.items()}
"""The contact slots of each supported geom-type pair, keyed by mjtGeom numbers (:data:`COLLIDERS` for the host)."""


def supported_pairs() -> str:
    """The supported geom-type pairs in English, in :data:`COLLIDERS` order: ``"plane-sphere, ... and box-box"``."""
    names = [f"{a.name.lower()}-{b.name.lower()}" for a, b in COLLIDERS]
    return ", ".join(names[:-1]) + " and " + names[-1]


def _collide_kernel(colliders: dict[tuple[GeomType, GeomType], Collider]) -> wp.Kernel:
    """The narrow-phase kernel for ``colliders``: one branch per geom-type pair, unrolled at compile time."""
    types = [(int(a), int(b)) for a, b in colliders]
    funcs = [c.func for c in colliders.values()]

    @wp.kernel
    def collide(
        # Model:
        pair_geom1: wp.array[int],
        pair_geom2: wp.array[int],
        pair_slot: wp.array[int],
        pair_nslot: wp.array[int],
        pair_margin: wp.array[float],
        pair_cand: wp.array[int],
        geom_type: wp.array[int],
        geom_bodyid: wp.array[int],
        geom_size: wp.array[wp.vec3],
        # Data in:
        geom_xpos: wp.array2d[wp.vec3],
        geom_xmat: wp.array2d[wp.mat33],
        cand_geom: wp.array2d[int],
        # Data out:
        contact_dist: wp.array2d[float],
        contact_pos: wp.array2d[wp.vec3],
        contact_frame: wp.array2d[wp.mat33],
        contact_active: wp.array2d[int],
        contact_geom: wp.array2d[wp.vec2i],
    ):
        """As mj_collision's narrow phase for the model's geom pairs (geom1 of the lower type): a pair's slots are
        cleared, then its collider fills them in order. A broadphase candidate pair (``pair_cand``) takes the
        terrain box the broadphase put in its slot as its world-body geom, or makes no contact where there is none.
        Launch dim: (nworld, npair)."""
        worldid, pairid = wp.tid()
        g1 = pair_geom1[pairid]
        g2 = pair_geom2[pairid]
        slot = pair_slot[pairid]
        margin = pair_margin[pairid]
        for k in range(pair_nslot[pairid]):
            contact_active[worldid, slot + k] = 0
        cand = pair_cand[pairid]
        if cand >= 0:
            box = cand_geom[worldid, cand]
            if box < 0:
                return
            if geom_bodyid[g1] == 0:
                g1 = box
            else:
                g2 = box
        for k in range(pair_nslot[pairid]):
            contact_geom[worldid, slot + k] = wp.vec2i(g1, g2)
        t1 = geom_type[g1]
        t2 = geom_type[g2]
        p1 = geom_xpos[worldid, g1]
        p2 = geom_xpos[worldid, g2]
        mat1 = geom_xmat[worldid, g1]
        mat2 = geom_xmat[worldid, g2]
        size1 = geom_size[g1]
        size2 = geom_size[g2]
        for i in range(wp.static(len(funcs))):
            if t1 == wp.static(types[i][0]) and t2 == wp.static(types[i][1]):
                wp.static(funcs[i])(slot, worldid, margin, p1, size1, mat1, p2, size2, mat2, contact_dist,
                                    contact_pos, contact_frame, contact_active)

    return collide


collide = _collide_kernel(COLLIDERS)


@wp.kernel
def broadphase(
    # Model:
    bp_geom: wp.array[int],
    bp_radius: wp.array[float],
    bp_candadr: wp.array[int],
    bp_candnum: wp.array[int],
    bp_origin: wp.vec2,
    bp_shape: wp.vec2i,
    bp_cell: float,
    bp_celladr: wp.array[int],
    bp_cellbox: wp.array[int],
    bp_boxgeom: wp.array[int],
    bp_boxrange: wp.array[wp.vec4i],
    bp_boxlo: wp.array[wp.vec3],
    bp_boxhi: wp.array[wp.vec3],
    # Data in:
    geom_xpos: wp.array2d[wp.vec3],
    # Data out:
    cand_geom: wp.array2d[int],
):
    """The terrain boxes near each broadphase geom (wmimic.collision_driver.Broadphase): those whose world bounding
    box meets the cube of the geom's query radius about its centre, into its candidate slots in grid order, the
    rest -1. The grid cells the query's square covers are visited row by row; a box is taken in the first of them
    that it covers, so once. Launch dim: (nworld, nbp_geom)."""
    worldid, i = wp.tid()
    c = geom_xpos[worldid, bp_geom[i]]
    r = bp_radius[i]
    adr = bp_candadr[i]
    num = bp_candnum[i]
    nx = bp_shape[0]
    ny = bp_shape[1]
    x0 = wp.clamp(int(wp.floor((c[0] - r - bp_origin[0]) / bp_cell)), 0, nx - 1)
    x1 = wp.clamp(int(wp.floor((c[0] + r - bp_origin[0]) / bp_cell)), 0, nx - 1)
    y0 = wp.clamp(int(wp.floor((c[1] - r - bp_origin[1]) / bp_cell)), 0, ny - 1)
    y1 = wp.clamp(int(wp.floor((c[1] + r - bp_origin[1]) / bp_cell)), 0, ny - 1)
    lo = c - wp.vec3(r)
    hi = c + wp.vec3(r)
    n = int(0)
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1):
            cell = y * nx + x
            for e in range(bp_celladr[cell], bp_celladr[cell + 1]):
                b = bp_cellbox[e]
                rng = bp_boxrange[b]
                if x != wp.max(rng[0], x0) or y != wp.max(rng[2], y0):
                    continue  # listed in an earlier cell of this query
                blo = bp_boxlo[b]
                bhi = bp_boxhi[b]
                if blo[0] > hi[0] or bhi[0] < lo[0] or blo[1] > hi[1] or bhi[1] < lo[1] or blo[2] > hi[2] or \
                        bhi[2] < lo[2]:
                    continue
                if n < num:
                    cand_geom[worldid, adr + n] = bp_boxgeom[b]
                n += 1
    for k in range(n, num):
        cand_geom[worldid, adr + k] = -1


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
    """``ncon`` per world and the per-body ground-contact flag (a contact with a geom of the world body, on either
    side of the pair: the floor plane, which is always geom 1, or a terrain box, which is geom 2 against a sphere or
    capsule; for the early termination; contacts between two bodies do not count). Launch dim: (nworld, nconmax);
    both zeroed."""
    worldid, slot = wp.tid()
    if contact_active[worldid, slot] == 0:
        return
    wp.atomic_add(ncon, worldid, 1)
    b1 = geom_bodyid[con_geom1[slot]]
    b2 = geom_bodyid[con_geom2[slot]]
    if b1 == 0:
        body_contact[worldid, b2] = 1
    elif b2 == 0:
        body_contact[worldid, b1] = 1

"""Colliders of a box with a sphere, a capsule or another box, as MuJoCo's engine_collision_box (mjraw_SphereBox,
mjc_CapsuleBox, mjc_BoxBox), and the contact frame and contact writer that every collider of kernels/collision.py
shares (kernels/collision.py builds on this module, so they sit here and the import runs one way).
"""

from __future__ import annotations

import warp as wp

from .math import MINVAL

PARALLEL_SIN2 = wp.constant(1.0e-6)
"""Two segments whose sin^2 of the angle between them is below this (1e-3 rad) are parallel: two capsules' axes
(kernels/collision.py ``capsule_capsule``), a capsule's axis and a box's edge (:func:`capsule_box`)."""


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
def store_contact(
    slot: int, worldid: int, dist: float, pos: wp.vec3, frame: wp.mat33,
    contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3], contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
):
    """Writes contact ``slot`` of world ``worldid`` and marks it active."""
    contact_dist[worldid, slot] = dist
    contact_pos[worldid, slot] = pos
    contact_frame[worldid, slot] = frame
    contact_active[worldid, slot] = 1


@wp.func
def _raw_sphere_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, r1: float, p2: wp.vec3, size2: wp.vec3, mat2: wp.mat33,
    contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3], contact_frame: wp.array2d[wp.mat33],
    contact_active: wp.array2d[int],
) -> int:
    """A sphere and a box, as MuJoCo's sphere-box test, in the box's frame: the box point nearest the sphere's
    centre; the normal from the centre to it, the position halfway between it and the sphere's deepest point. A
    centre inside the box takes the nearest face: the normal into the box through it, dist minus that face's
    distance and the radius. Returns the contacts stored (0 or 1)."""
    center = wp.transpose(mat2) @ (p1 - p2)
    clamped = wp.vec3(wp.clamp(center[0], -size2[0], size2[0]), wp.clamp(center[1], -size2[1], size2[1]),
                      wp.clamp(center[2], -size2[2], size2[2]))
    gap = clamped - center
    dist = wp.length(gap)
    if dist - r1 > margin:
        return 0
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
    store_contact(slot, worldid, dist - r1, mat2 @ local + p2, make_frame(normal, wp.vec3(0.0)), contact_dist,
                  contact_pos, contact_frame, contact_active)
    return 1


@wp.func
def sphere_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """A sphere and a box: :func:`_raw_sphere_box` at the sphere's centre with its radius."""
    _raw_sphere_box(slot, worldid, margin, p1, size1[0], p2, size2, mat2, contact_dist, contact_pos, contact_frame,
                    contact_active)


@wp.func
def _inv_abs(x: float) -> float:
    """1 / |x|, or a huge number for x (nearly) zero: the bounds below that divide by an axis component."""
    return wp.where(wp.abs(x) > MINVAL, 1.0 / wp.abs(x), 1.0e30)


@wp.func
def capsule_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """A capsule and a box as MuJoCo 4.0's capsule-box test, in the box's frame: the point of the capsule's segment
    nearest the box (an end over a face, or the nearest point to one of the 12 edges) collides with the box as a
    sphere; a second sphere further along the segment, at most as far as it stays over the box, where the segment
    lies along a face or across an edge (MuJoCo's case analysis of the nearest feature and the axis's octant).
    Up to two contacts. Segment-edge pairs within ``PARALLEL_SIN2`` of parallel are skipped (MuJoCo skips them
    below a determinant of 1e-15, which float32 cannot resolve), as the face tests cover them."""
    rot = wp.transpose(mat2)
    pos = rot @ (p1 - p2)
    axis = rot @ wp.vec3(mat1[0, 2], mat1[1, 2], mat1[2, 2])
    hl = size1[1]
    half = axis * hl
    octant = int(0)  # the axis's octant, bit k set where its component k is positive
    for k in range(3):
        if half[k] > 0.0:
            octant += 1 << k
    reach = margin + 2.0 * (size1[0] + hl + size2[0] + size2[1] + size2[2])
    best = reach * reach  # squared distance of the nearest feature so far
    segpos = float(0.0)  # where on the segment (-1..1) the nearest point is
    boxpos = float(0.0)  # where on the nearest edge (-1..1)
    kind = int(-4)  # -3 / -1: the segment's -1 / +1 end over a face; 0..8: an edge (3 * edge end + segment end)
    face = int(-1)  # the axis of the face an end is over (-1: the end is inside the box)
    corner = int(0)  # the nearest corner (bits as ``octant``)
    edge = int(0)  # the nearest edge's axis
    for k in range(2):
        end = 2.0 * float(k) - 1.0
        tip = pos + half * end
        clamped = wp.vec3(tip)
        nout = int(0)
        side = int(-1)
        for j in range(3):
            if tip[j] < -size2[j]:
                clamped[j] = -size2[j]
                nout += 1
                side = j
            elif tip[j] > size2[j]:
                clamped[j] = size2[j]
                nout += 1
                side = j
        if nout <= 1:
            d2 = wp.length_sq(clamped - tip)
            if d2 < best:
                best = d2
                segpos = end
                kind = 2 * k - 3
                face = side
    mc = hl * hl
    naxis = int(3)  # dynamic loops: 24 unrolled copies of the body would triple the module's compile time
    ncorner = int(8)
    for j in range(naxis):
        for i in range(ncorner):
            if (i & (1 << j)) == 0:
                start = wp.vec3(wp.where((i & 1) != 0, size2[0], -size2[0]), wp.where((i & 2) != 0, size2[1],
                                -size2[1]), wp.where((i & 4) != 0, size2[2], -size2[2]))
                start[j] = 0.0
                dif = start - pos
                ma = size2[j] * size2[j]
                mb = -size2[j] * half[j]
                u = -size2[j] * dif[j]
                v = wp.dot(half, dif)
                det = ma * mc - mb * mb
                if det > PARALLEL_SIN2 * ma * mc:
                    x1 = (mc * u - mb * v) / det
                    x2 = (ma * v - mb * u) / det
                    s1 = int(1)
                    s2 = int(1)
                    if x1 > 1.0:
                        x1 = 1.0
                        s1 = 2
                        x2 = (v - mb) / mc
                    elif x1 < -1.0:
                        x1 = -1.0
                        s1 = 0
                        x2 = (v + mb) / mc
                    if x2 > 1.0 or x2 < -1.0:
                        if x2 > 1.0:
                            x2 = 1.0
                            s2 = 2
                            x1 = (u - mb) / ma
                        else:
                            x2 = -1.0
                            s2 = 0
                            x1 = (u + mb) / ma
                        if x1 > 1.0:
                            x1 = 1.0
                            s1 = 2
                        elif x1 < -1.0:
                            x1 = -1.0
                            s1 = 0
                    dif = dif - half * x2
                    dif[j] = dif[j] + size2[j] * x1
                    d2 = wp.dot(dif, dif)
                    if d2 < best - MINVAL:
                        best = d2
                        segpos = x2
                        boxpos = x1
                        kind = 3 * s1 + s2
                        corner = i + (1 << j) * (kind // 6)
                        edge = j
    if kind == -4:
        return
    second = float(-4.0)  # the second sphere's offset along the segment from the first; -4: none
    if kind >= 0 and kind // 3 != 1:  # a box corner is nearest
        c = octant ^ corner
        if c != 0 and c != 7:  # not pointing at or away from the corner
            mul = float(1.0)
            toward = 1.0 - segpos  # the segment left on the side the axis leaves the corner by
            away = 1.0 + segpos
            if c == 3 or c == 5 or c == 6:
                mul = -1.0
                c = 7 - c
                toward = 1.0 + segpos
                away = 1.0 - segpos
            ax = wp.where(c == 1, 0, wp.where(c == 2, 1, 2))
            if axis[ax] * axis[ax] > 0.5:  # along the corner's edge on axis ax
                second = mul * wp.min(toward, 2.0 * size2[ax] * _inv_abs(half[ax]))
            else:  # over the face across from axis ax
                ax1 = (ax + 1) % 3
                ax2 = (ax + 2) % 3
                second = -mul * wp.min(away, wp.min(2.0 * size2[ax1] * _inv_abs(half[ax1]),
                                                    2.0 * size2[ax2] * _inv_abs(half[ax2])))
    elif kind >= 0:  # the middle of a box edge is nearest
        c = (octant ^ corner) & (7 - (1 << edge))
        if c == 1 or c == 2 or c == 4:  # crossing the edge (not a T onto it)
            ax = edge
            ax1 = (ax + 1) % 3
            ax2 = (ax + 2) % 3
            if wp.abs(axis[ax1]) > wp.abs(axis[ax2]):
                ax1 = ax2
            ax2 = 3 - ax - ax1  # the axis of the face the segment lies closer to
            mul = float(-1.0)
            second = 1.0 + segpos
            if (c & (1 << ax2)) != 0:
                mul = 1.0
                second = 1.0 - segpos
            second = wp.min(second, 2.0 * size2[ax2] * _inv_abs(half[ax2]))
            along = wp.where(((octant & (1 << ax)) != 0) == ((c & (1 << ax2)) != 0), 1.0 - boxpos, 1.0 + boxpos)
            second = mul * wp.min(second, size2[ax] * along * _inv_abs(half[ax]))
    elif face != -1:  # an end over a face: the other way along the segment, as far as it stays over the face
        mul = wp.where(kind == -3, 1.0, -1.0)
        second = 2.0
        tip = pos - half * mul
        for i in range(3):
            if i != face and wp.abs(half[i]) > MINVAL:
                e = (size2[i] - tip[i]) / half[i] * mul
                if e > 0.0 and e < second:
                    second = e
                e = (-size2[i] - tip[i]) / half[i] * mul
                if e > 0.0 and e < second:
                    second = e
        second = second * mul
    n = _raw_sphere_box(slot, worldid, margin, mat2 @ (pos + half * segpos) + p2, size1[0], p2, size2, mat2,
                        contact_dist, contact_pos, contact_frame, contact_active)
    if second > -3.0:
        _raw_sphere_box(slot + n, worldid, margin, mat2 @ (pos + half * (segpos + second)) + p2, size1[0], p2, size2,
                        mat2, contact_dist, contact_pos, contact_frame, contact_active)


BOX_SEP_EPS = wp.constant(1.0e-6)
"""Box-box: slack of the separation tests, times the summed half-sizes (MuJoCo's single-precision value)."""
BOX_PAR_EPS = wp.constant(1.0e-7)
"""Box-box: sin^2 of the angle between two edges below which their cross product is no axis."""
BOX_SGN_EPS = wp.constant(1.0e-5)
"""Box-box: an axis component below this leaves the supporting edge of a box ambiguous (both are tried)."""
BOX_DUP_EPS = wp.constant(1.0e-10)
"""Box-box: clipped vertices closer than this (squared, relative to the reference face) are one."""
BOX_EDGE_BIAS = wp.constant(1.0e-6)
"""Box-box: an edge axis must beat the best face axis by this fraction of its separation."""
BOX_MAXVERT = 8
"""Box-box: the most vertices of a box face clipped by another's four sides, and so the pair's contact slots."""
poly8 = wp.types.matrix(shape=(BOX_MAXVERT, 3), dtype=wp.float32)


@wp.func
def _clip(n: int, poly: poly8, coord: int, sign: float, limit: float):
    """Clips the polygon's ``n`` vertices (rows: x, y and an interpolated z) to the half-plane
    ``sign * v[coord] <= limit`` (Sutherland-Hodgman); a polygon wholly inside is returned as it is."""
    inside = int(1)
    for k in range(n):
        if sign * poly[k, coord] - limit > 0.0:
            inside = 0
    if inside == 1:
        return n, poly
    out = poly8()
    m = int(0)
    for k in range(n):
        k1 = wp.where(k + 1 == n, 0, k + 1)
        dp = sign * poly[k, coord] - limit
        dq = sign * poly[k1, coord] - limit
        if dp <= 0.0 and m < BOX_MAXVERT:
            out[m] = poly[k]
            m += 1
        if ((dp < 0.0 and dq > 0.0) or (dp > 0.0 and dq < 0.0)) and m < BOX_MAXVERT:
            out[m] = poly[k] + (poly[k1] - poly[k]) * (dp / (dp - dq))
            m += 1
    return m, out


@wp.func
def _box_edges(
    slot: int, worldid: int, code: int, axis: wp.vec3, tol: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33,
    size2: wp.vec3, pos21: wp.vec3, rot: wp.mat33, contact_dist: wp.array2d[float],
    contact_pos: wp.array2d[wp.vec3], contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """The box-box contact of an edge pair (``code`` 6 + 3 i + j, ``axis`` their unit cross product in box 1's
    frame): midway between the nearest points of box 1's edge along i and box 2's along j that support the axis
    (where a component of the axis is below ``BOX_SGN_EPS``, both edges on that side are tried and the nearer pair
    kept); dist is their distance along the axis, oriented from box 1 to box 2."""
    i = (code - 6) // 3
    j = (code - 6) % 3
    i1 = (i + 1) % 3
    i2 = (i + 2) % 3
    j1 = (j + 1) % 3
    j2 = (j + 2) % 3
    n = axis
    if wp.dot(n, pos21) < 0.0:
        n = -n
    n2 = wp.transpose(rot) @ n  # the axis in box 2's frame
    amb1 = int(-1)
    if wp.abs(n[i1]) < BOX_SGN_EPS:
        amb1 = i1
    elif wp.abs(n[i2]) < BOX_SGN_EPS:
        amb1 = i2
    amb2 = int(-1)
    if wp.abs(n2[j1]) < BOX_SGN_EPS:
        amb2 = j1
    elif wp.abs(n2[j2]) < BOX_SGN_EPS:
        amb2 = j2
    d2 = wp.vec3(rot[0, j], rot[1, j], rot[2, j])
    cosang = d2[i]
    denom = 1.0 - cosang * cosang
    w1 = wp.vec3(0.0)
    w2 = wp.vec3(0.0)
    nearest = float(1.0e30)
    for v1 in range(wp.where(amb1 >= 0, 2, 1)):
        for v2 in range(wp.where(amb2 >= 0, 2, 1)):
            e1 = wp.vec3(0.0)  # box 1's edge's centre (support along +axis)
            e1[i1] = wp.where(n[i1] >= 0.0, size1[i1], -size1[i1])
            e1[i2] = wp.where(n[i2] >= 0.0, size1[i2], -size1[i2])
            if v1 == 1:
                e1[amb1] = -e1[amb1]
            c = wp.vec3(0.0)  # box 2's edge's centre in its frame (support along -axis)
            c[j1] = wp.where(n2[j1] >= 0.0, -size2[j1], size2[j1])
            c[j2] = wp.where(n2[j2] >= 0.0, -size2[j2], size2[j2])
            if v2 == 1:
                c[amb2] = -c[amb2]
            e2 = rot @ c + pos21
            e = e2 - e1
            s = float(0.0)
            if denom >= MINVAL:
                s = (e[i] - cosang * wp.dot(d2, e)) / denom
            s = wp.clamp(s, -size1[i], size1[i])
            t = wp.clamp(cosang * s - wp.dot(d2, e), -size2[j], size2[j])
            s = wp.clamp(e[i] + cosang * t, -size1[i], size1[i])
            q1 = wp.vec3(e1)
            q1[i] = s
            q2 = e2 + d2 * t
            g = wp.length_sq(q2 - q1)
            if g < nearest:
                nearest = g
                w1 = q1
                w2 = q2
    dist = wp.dot(w2 - w1, n)
    if dist > tol:
        return
    store_contact(slot, worldid, dist, mat1 @ (0.5 * (w1 + w2)) + p1, make_frame(mat1 @ n, wp.vec3(0.0)),
                  contact_dist, contact_pos, contact_frame, contact_active)


@wp.func
def box_box(
    slot: int, worldid: int, margin: float, p1: wp.vec3, size1: wp.vec3, mat1: wp.mat33, p2: wp.vec3,
    size2: wp.vec3, mat2: wp.mat33, contact_dist: wp.array2d[float], contact_pos: wp.array2d[wp.vec3],
    contact_frame: wp.array2d[wp.mat33], contact_active: wp.array2d[int],
):
    """Two boxes as MuJoCo 4.0's box-box test. The separating axis of largest separation among the 6 face normals
    and the 9 edge-edge cross products (faces win ties; an edge axis within about 8 degrees of the best face normal
    and less than 5% deeper gives way to it); none beyond the margin. For a face: the other box's face most opposed
    to it, clipped to the face's rectangle, gives a contact at every vertex within the margin, midway between the
    face and the clipped face along the normal (up to ``BOX_MAXVERT``). For an edge pair: one contact midway between
    the nearest points of the two supporting edges. The normal points from box 1 to box 2 for all of them."""
    pos21 = wp.transpose(mat1) @ (p2 - p1)  # box 2's centre in box 1's frame
    pos12 = wp.transpose(mat2) @ (p1 - p2)
    rot = wp.transpose(mat1) @ mat2  # box 2's axes (columns) in box 1's frame
    tol = margin + BOX_SEP_EPS * (size1[0] + size1[1] + size1[2] + size2[0] + size2[1] + size2[2])
    best = float(-1.0e30)
    code = int(-1)  # 0..2: a face of box 1; 3..5: of box 2; 6 + 3 i + j: box 1's edge i and box 2's edge j
    for i in range(3):
        sep = wp.abs(pos21[i]) - size1[i] - (wp.abs(rot[i, 0]) * size2[0] + wp.abs(rot[i, 1]) * size2[1]
                                             + wp.abs(rot[i, 2]) * size2[2])
        if sep > tol:
            return
        if sep > best:
            best = sep
            code = i
    for j in range(3):
        sep = wp.abs(pos12[j]) - size2[j] - (wp.abs(rot[0, j]) * size1[0] + wp.abs(rot[1, j]) * size1[1]
                                             + wp.abs(rot[2, j]) * size1[2])
        if sep > tol:
            return
        if sep > best:
            best = sep
            code = 3 + j
    face_sep = best
    face_code = code
    naxis = int(3)  # dynamic loops, not unrolled (compile time)
    for i in range(naxis):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        for j in range(naxis):
            # e_i x (box 2's axis j), in box 1's frame: its component i is zero
            c1 = -rot[i2, j]
            c2 = rot[i1, j]
            n2 = c1 * c1 + c2 * c2
            if n2 >= BOX_PAR_EPS:
                inv = 1.0 / wp.sqrt(n2)
                c1 = c1 * inv
                c2 = c2 * inv
                j1 = (j + 1) % 3
                j2 = (j + 2) % 3
                r1 = size1[i1] * wp.abs(c1) + size1[i2] * wp.abs(c2)
                r2 = (size2[j1] * wp.abs(c1 * rot[i1, j1] + c2 * rot[i2, j1])
                      + size2[j2] * wp.abs(c1 * rot[i1, j2] + c2 * rot[i2, j2]))
                sep = wp.abs(c1 * pos21[i1] + c2 * pos21[i2]) - r1 - r2
                if sep > tol:
                    return
                if sep - BOX_EDGE_BIAS * wp.abs(sep) > best and sep > face_sep:
                    best = sep
                    code = 6 + 3 * i + j
    axis = wp.vec3(0.0)
    if code >= 6:
        i = (code - 6) // 3
        j = (code - 6) % 3
        axis[(i + 1) % 3] = -rot[(i + 2) % 3, j]
        axis[(i + 2) % 3] = rot[(i + 1) % 3, j]
        axis = wp.normalize(axis)
        along = float(0.0)
        if face_code < 3:
            along = wp.abs(axis[face_code])
        else:
            along = wp.abs(wp.dot(axis, wp.vec3(rot[0, face_code - 3], rot[1, face_code - 3],
                                                 rot[2, face_code - 3])))
        if along > 0.99 and best < face_sep + 0.05 * wp.abs(face_sep) + MINVAL:
            code = face_code
    if code >= 6:
        _box_edges(slot, worldid, code, axis, tol, p1, size1, mat1, size2, pos21, rot, contact_dist, contact_pos,
                   contact_frame, contact_active)
        return
    # a face: the reference box owns it; the incident box's face most opposed to it is clipped to it
    ref1 = code < 3
    a = wp.where(ref1, code, code - 3)
    sref = wp.where(ref1, size1, size2)
    sinc = wp.where(ref1, size2, size1)
    pref = wp.where(ref1, p1, p2)
    mref = wp.where(ref1, mat1, mat2)
    pinc = wp.where(ref1, pos21, pos12)  # the incident box's centre in the reference frame
    rinc = wp.where(ref1, rot, wp.transpose(rot))  # its axes (columns) in the reference frame
    sgn = wp.where(pinc[a] >= 0.0, 1.0, -1.0)
    b = int(0)
    for k in range(1, 3):
        if wp.abs(rinc[a, k]) > wp.abs(rinc[a, b]):
            b = k
    tb = wp.where(sgn * rinc[a, b] > 0.0, -1.0, 1.0)
    ax = (a + 1) % 3
    ay = (a + 2) % 3
    bu = (b + 1) % 3
    bv = (b + 2) % 3
    # the incident face in (x, y) = reference axes ax, ay and z = height above the reference face
    centre = pinc + wp.vec3(rinc[0, b], rinc[1, b], rinc[2, b]) * (tb * sinc[b])
    du = wp.vec3(rinc[0, bu], rinc[1, bu], rinc[2, bu]) * sinc[bu]
    dv = wp.vec3(rinc[0, bv], rinc[1, bv], rinc[2, bv]) * sinc[bv]
    cx = wp.vec3(centre[ax], centre[ay], sgn * centre[a] - sref[a])
    ux = wp.vec3(du[ax], du[ay], sgn * du[a])
    vx = wp.vec3(dv[ax], dv[ay], sgn * dv[a])
    poly = poly8()
    poly[0] = cx + ux + vx
    poly[1] = cx - ux + vx
    poly[2] = cx - ux - vx
    poly[3] = cx + ux - vx
    n = int(4)
    n, poly = _clip(n, poly, 0, 1.0, sref[ax])
    n, poly = _clip(n, poly, 0, -1.0, sref[ax])
    n, poly = _clip(n, poly, 1, 1.0, sref[ay])
    n, poly = _clip(n, poly, 1, -1.0, sref[ay])
    normal = wp.vec3(mref[0, a], mref[1, a], mref[2, a]) * wp.where(ref1, sgn, -sgn)
    frame = make_frame(normal, wp.vec3(0.0))
    dup = BOX_DUP_EPS * (sref[ax] * sref[ax] + sref[ay] * sref[ay])
    kept = poly8()
    m = int(0)
    for k in range(n):
        if poly[k, 2] <= margin:
            fresh = int(1)
            for q in range(m):
                dx = kept[q, 0] - poly[k, 0]
                dy = kept[q, 1] - poly[k, 1]
                if dx * dx + dy * dy < dup:
                    fresh = 0
            if fresh == 1:
                kept[m] = poly[k]
                local = wp.vec3(0.0)
                local[ax] = poly[k, 0]
                local[ay] = poly[k, 1]
                local[a] = sgn * (sref[a] + 0.5 * poly[k, 2])
                store_contact(slot + m, worldid, poly[k, 2], mref @ local + pref, frame, contact_dist,
                              contact_pos, contact_frame, contact_active)
                m += 1

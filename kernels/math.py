"""Quaternion, rotation and spatial-algebra helpers shared by every kernel module.

Quaternion convention. Data that meets MuJoCo, MJCF or motion files (``qpos``, ``xquat``) stores quaternions as
``w, x, y, z``. Inside kernels quaternions are Warp's ``wp.quat``, whose components are ``x, y, z, w``. The only
crossing points are :func:`qpos_quat` / :func:`store_qpos_quat` (flat ``qpos`` rows) and :func:`quat_to_wxyz` /
:func:`quat_from_wxyz` (``wp.vec4`` fields such as ``xquat``). Model constants (``body_quat``, ...) are converted
to ``wp.quat`` once, on the host, by ``wmimic.put_model``.

Spatial vectors follow MuJoCo: a 6-vector is ``(angular, linear)``; a composite inertia ``cinert`` is the
10-vector ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz, m*dx, m*dy, m*dz, m)`` about the tree's centre of mass.
"""

from __future__ import annotations

import enum

import warp as wp


class JointType(enum.IntEnum):
    """The joint types wmimic simulates, numbered as mjtJoint: the allow-list ``put_model`` checks against."""

    FREE = 0
    BALL = 1
    SLIDE = 2
    HINGE = 3


class GeomType(enum.IntEnum):
    """The geom types wmimic's kernels handle, numbered as mjtGeom."""

    PLANE = 0
    SPHERE = 2
    CAPSULE = 3
    ELLIPSOID = 4
    CYLINDER = 5
    BOX = 6


JNT_FREE = wp.constant(int(JointType.FREE))
JNT_BALL = wp.constant(int(JointType.BALL))
JNT_SLIDE = wp.constant(int(JointType.SLIDE))
JNT_HINGE = wp.constant(int(JointType.HINGE))

GEOM_PLANE = wp.constant(int(GeomType.PLANE))
GEOM_SPHERE = wp.constant(int(GeomType.SPHERE))
GEOM_CAPSULE = wp.constant(int(GeomType.CAPSULE))
GEOM_ELLIPSOID = wp.constant(int(GeomType.ELLIPSOID))
GEOM_CYLINDER = wp.constant(int(GeomType.CYLINDER))
GEOM_BOX = wp.constant(int(GeomType.BOX))

vec10 = wp.types.vector(length=10, dtype=wp.float32)
"""Composite inertia 10-vector (see the module docstring)."""

MINVAL = wp.constant(1.0e-15)
"""MuJoCo's mjMINVAL."""

# Below this squared norm a rotation vector is treated as zero (first-order expansions are used instead).
SMALL_SQ = wp.constant(1.0e-12)


@wp.func
def qpos_quat(qpos: wp.array2d[float], worldid: int, adr: int) -> wp.quat:
    """The ``w, x, y, z`` quaternion stored at ``qpos[worldid, adr:adr+4]`` as a ``wp.quat`` (not normalized)."""
    return wp.quat(qpos[worldid, adr + 1], qpos[worldid, adr + 2], qpos[worldid, adr + 3], qpos[worldid, adr])


@wp.func
def store_qpos_quat(qpos: wp.array2d[float], worldid: int, adr: int, q: wp.quat):
    """Writes ``q`` into ``qpos[worldid, adr:adr+4]`` in ``w, x, y, z`` order."""
    qpos[worldid, adr] = q[3]
    qpos[worldid, adr + 1] = q[0]
    qpos[worldid, adr + 2] = q[1]
    qpos[worldid, adr + 3] = q[2]


@wp.func
def quat_to_wxyz(q: wp.quat) -> wp.vec4:
    """``q`` as a ``w, x, y, z`` vec4 (the storage order of ``xquat``)."""
    return wp.vec4(q[3], q[0], q[1], q[2])


@wp.func
def quat_from_wxyz(v: wp.vec4) -> wp.quat:
    """The ``w, x, y, z`` vec4 ``v`` (as ``xquat`` stores it) as a ``wp.quat``."""
    return wp.quat(v[1], v[2], v[3], v[0])


@wp.func
def quat_normalize(q: wp.quat) -> wp.quat:
    """Unit quaternion; the identity for a zero quaternion (as mju_normalize4)."""
    n2 = wp.dot(q, q)
    if n2 < SMALL_SQ:
        return wp.quat_identity()
    return q / wp.sqrt(n2)


@wp.func
def quat_exp(rotvec: wp.vec3) -> wp.quat:
    """Unit quaternion of the rotation vector ``rotvec`` (axis times angle [rad])."""
    a2 = wp.dot(rotvec, rotvec)
    if a2 < SMALL_SQ:
        q = wp.quat(0.5 * rotvec[0], 0.5 * rotvec[1], 0.5 * rotvec[2], 1.0)
        return q / wp.sqrt(wp.dot(q, q))
    a = wp.sqrt(a2)
    s = wp.sin(0.5 * a) / a
    return wp.quat(s * rotvec[0], s * rotvec[1], s * rotvec[2], wp.cos(0.5 * a))


@wp.func
def quat_log(q: wp.quat) -> wp.vec3:
    """Rotation vector (axis times angle, angle in [0, pi]) of the unit quaternion ``q``, short arc."""
    w = q[3]
    v = wp.vec3(q[0], q[1], q[2])
    if w < 0.0:
        w = -w
        v = -v
    s2 = wp.dot(v, v)
    if s2 < SMALL_SQ:
        return 2.0 * v / w
    s = wp.sqrt(s2)
    return (2.0 * wp.atan2(s, w) / s) * v


@wp.func
def quat_angle_sq(q: wp.quat) -> float:
    """Squared geodesic angle [rad^2] of the unit quaternion ``q`` (short arc), smooth at the identity."""
    r = quat_log(q)
    return wp.dot(r, r)


@wp.func
def quat_angle(q: wp.quat) -> float:
    """Geodesic angle [rad] in [0, pi] of the unit quaternion ``q``."""
    w = wp.abs(q[3])
    s = wp.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
    return 2.0 * wp.atan2(s, w)


@wp.func
def quat_diff(q0: wp.quat, q1: wp.quat) -> wp.quat:
    """Relative rotation ``q0^-1 q1``."""
    return wp.mul(wp.quat_inverse(q0), q1)


@wp.func
def quat_slerp(q0: wp.quat, q1: wp.quat, t: float) -> wp.quat:
    """Spherical interpolation from ``q0`` (t = 0) to ``q1`` (t = 1) along the short arc."""
    d = wp.mul(wp.quat_inverse(q0), q1)
    return quat_normalize(wp.mul(q0, quat_exp(t * quat_log(d))))


@wp.func
def heading(q: wp.quat) -> float:
    """Heading [rad]: the yaw of the body's +x axis about world +z."""
    v = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    return wp.atan2(v[1], v[0])


@wp.func
def heading_quat_inv(q: wp.quat) -> wp.quat:
    """The yaw rotation that removes the heading of ``q``."""
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), -heading(q))


@wp.func
def rotate2(c: float, s: float, v: wp.vec2) -> wp.vec2:
    """The planar vector ``v`` rotated by the angle of cosine ``c`` and sine ``s``."""
    return wp.vec2(c * v[0] - s * v[1], s * v[0] + c * v[1])


@wp.func
def wrap_angle(a: float) -> float:
    """``a`` wrapped to [-pi, pi]."""
    return wp.atan2(wp.sin(a), wp.cos(a))


@wp.func
def motion_cross(v: wp.spatial_vector, u: wp.spatial_vector) -> wp.spatial_vector:
    """Spatial motion cross product ``v x u`` (as mju_crossMotion), vectors as (angular, linear)."""
    w = wp.spatial_top(v)
    vl = wp.spatial_bottom(v)
    uw = wp.spatial_top(u)
    ul = wp.spatial_bottom(u)
    return wp.spatial_vector(wp.cross(w, uw), wp.cross(w, ul) + wp.cross(vl, uw))


@wp.func
def force_cross(v: wp.spatial_vector, f: wp.spatial_vector) -> wp.spatial_vector:
    """Spatial force cross product ``v x* f`` (as mju_crossForce), vectors as (angular, linear)."""
    w = wp.spatial_top(v)
    vl = wp.spatial_bottom(v)
    ft = wp.spatial_top(f)
    fl = wp.spatial_bottom(f)
    return wp.spatial_vector(wp.cross(w, ft) + wp.cross(vl, fl), wp.cross(w, fl))


@wp.func
def inert_mul(i: vec10, v: wp.spatial_vector) -> wp.spatial_vector:
    """Composite inertia ``i`` (10-vector, see module docstring) times motion ``v``: a spatial force."""
    w = wp.spatial_top(v)
    vl = wp.spatial_bottom(v)
    h = wp.vec3(i[6], i[7], i[8])
    ang = wp.vec3(
        i[0] * w[0] + i[3] * w[1] + i[4] * w[2],
        i[3] * w[0] + i[1] * w[1] + i[5] * w[2],
        i[4] * w[0] + i[5] * w[1] + i[2] * w[2],
    ) + wp.cross(h, vl)
    lin = i[9] * vl + wp.cross(w, h)
    return wp.spatial_vector(ang, lin)

"""A geom's lowest point: the one function the retargeting refinement's floor term differentiates and the host
reads (``wmimic.poses.lowest_point``), in a module of its own so that reading it compiles little."""

from __future__ import annotations

from typing import Any

import warp as wp

from .math import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_SPHERE


@wp.func
def geom_lowest(gtype: int, size: Any, pos: Any, rot: Any):
    """Height of the lowest point of a sphere, capsule, box, cylinder or ellipsoid [m] (the centre's for other
    types), from its size, position and rotation matrix; generic over float32 (``vec3``, ``mat33``) and float64
    (``vec3d``, ``mat33d``), and differentiable (the floor term of the refinement)."""
    z = pos[2]
    zero = type(z)(0.0)
    axis_z = wp.abs(rot[2, 2])  # the vertical part of the geom's z axis: a capsule's or cylinder's axis
    if gtype == GEOM_SPHERE:
        z = z - size[0]
    elif gtype == GEOM_CAPSULE:
        # The lower cap's centre is half a length along the axis from the centre.
        z = z - (axis_z * size[1] + size[0])
    elif gtype == GEOM_BOX:
        # The support point extends |R e_i| * half size along each local axis.
        z = z - (wp.abs(rot[2, 0]) * size[0] + wp.abs(rot[2, 1]) * size[1] + wp.abs(rot[2, 2]) * size[2])
    elif gtype == GEOM_CYLINDER:
        # The rim of the lower cap: the radius times the sine of the axis tilt, plus half the length. The sine's
        # square root is taken only above 0, where its derivative is finite.
        sin2 = type(z)(1.0) - axis_z * axis_z
        sin = zero
        if sin2 > zero:
            sin = wp.sqrt(sin2)
        z = z - (size[0] * sin + axis_z * size[1])
    elif gtype == GEOM_ELLIPSOID:
        # The support distance along -z: |size * (R^T z)|.
        z = z - wp.length(wp.cw_mul(wp.vector(rot[2, 0], rot[2, 1], rot[2, 2]), size))
    return z


@wp.kernel(enable_backward=False)
def lowest_point(
    # Model:
    geom_type: wp.array[int],
    geom_size: wp.array[wp.vec3d],
    # Data in:
    geom_xpos: wp.array2d[wp.vec3d],
    geom_xmat: wp.array2d[wp.mat33d],
    # Data out:
    geom_low: wp.array2d[wp.float64],
):
    """Height of each geom's lowest point [m], in float64. Launch dim: (nframe, ngeom)."""
    f, g = wp.tid()
    geom_low[f, g] = geom_lowest(geom_type[g], geom_size[g], geom_xpos[f, g], geom_xmat[f, g])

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


@wp.struct
class Terrain:
    """The terrain's boxes for the height kernels (wmimic.terrain.terrain_struct): in a grid of square cells, each
    cell listing the boxes whose bounding box covers it, and the floor's height."""

    grid_origin: wp.vec2
    """Corner (x, y) of the grid [m]."""
    grid_shape: wp.vec2i
    """Cells along x and y."""
    grid_cell: float
    """Side of a cell [m]."""
    cell_adr: wp.array[int]
    """CSR offsets of each cell's boxes, cells row-major over (y, x) (ncell + 1,)."""
    cell_box: wp.array[int]
    """The boxes of each cell."""
    box_pos: wp.array[wp.vec3]
    """Each box's centre [m]."""
    box_mat: wp.array[wp.mat33]
    """Each box's rotation."""
    box_size: wp.array[wp.vec3]
    """Each box's half sizes [m]."""
    ground: float
    """The floor's height [m], where no box is."""


@wp.func
def terrain_height(t: Terrain, x: float, y: float) -> float:
    """The highest point where a vertical ray at (x, y) meets a box (centre, rotation, half sizes), or the ground:
    a slab test in each box's frame, for the boxes the grid lists in the cell of (x, y)."""
    top = float(50.0)  # the rays start here: terrain below 50 m, heights to float32's 4e-6 there
    p = wp.vec3(x, y, top)
    best = t.ground
    cx = int(wp.floor((x - t.grid_origin[0]) / t.grid_cell))
    cy = int(wp.floor((y - t.grid_origin[1]) / t.grid_cell))
    if cx < 0 or cy < 0 or cx >= t.grid_shape[0] or cy >= t.grid_shape[1]:
        return best
    cell = cy * t.grid_shape[0] + cx
    for e in range(t.cell_adr[cell], t.cell_adr[cell + 1]):
        b = t.cell_box[e]
        rt = wp.transpose(t.box_mat[b])
        o = rt * (p - t.box_pos[b])
        d = rt * wp.vec3(0.0, 0.0, -1.0)
        s = t.box_size[b]
        tmin = float(-1.0e30)
        tmax = float(1.0e30)
        hit = int(1)
        for k in range(3):
            if wp.abs(d[k]) < 1.0e-12:
                if wp.abs(o[k]) > s[k]:
                    hit = 0
            else:
                t0 = (-s[k] - o[k]) / d[k]
                t1 = (s[k] - o[k]) / d[k]
                tmin = wp.max(tmin, wp.min(t0, t1))
                tmax = wp.min(tmax, wp.max(t0, t1))
        if hit != 0 and tmax >= tmin and tmax >= 0.0:
            best = wp.max(best, top - wp.max(tmin, 0.0))
    return best


@wp.kernel
def height_scan(
    terrain: Terrain,
    points: wp.array[wp.vec2],
    # Out:
    height: wp.array[float],
):
    """:func:`terrain_height` at each of ``points`` (x, y). Launch dim: npoint."""
    i = wp.tid()
    height[i] = terrain_height(terrain, points[i][0], points[i][1])

"""Terrain as static MuJoCo box geoms: sub-terrains (stairs, gaps, a beam, stepping stones, slopes, rough ground) laid
out as tiles of rising difficulty and written into a character's model, and the terrain's height under given
points (the height scan a policy sees).

The boxes are world-body geoms with the floor's contact parameters, so that they collide with the character as
the floor does, through colliders matched to MuJoCo's (sphere-box, capsule-box, box-box). Tiles lie along +x by
difficulty (columns) and along +y by sub-terrain (rows), the first tile's near edge at x = 0.
"""

from __future__ import annotations

import dataclasses
import math
import os

import mujoco
import numpy as np
import warp as wp

from wmimic.kernels import geom as _geom

SUBTERRAINS = ("flat", "stairs_up", "stairs_down", "gaps", "beam", "stones", "slope", "rough")
"""The sub-terrains :func:`terrain_boxes` lays out (``flat`` is the floor alone)."""
TERRAIN_GROUP = 3
"""The geom group of terrain boxes (MuJoCo's visualization and ray groups)."""


@dataclasses.dataclass(frozen=True)
class Box:
    """A terrain box: centre [m], half sizes [m] and orientation (w, x, y, z)."""

    pos: tuple[float, float, float]
    size: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


def _block(x0: float, x1: float, y0: float, y1: float, top: float) -> Box:
    """A box from the floor up to ``top`` over [x0, x1] x [y0, y1]."""
    return Box(((x0 + x1) / 2, (y0 + y1) / 2, top / 2), ((x1 - x0) / 2, (y1 - y0) / 2, top / 2))


def tile_boxes(kind: str, x0: float, y0: float, level: float, tile: tuple[float, float] = (6.0, 3.0),
               rng: np.random.Generator | None = None) -> list[Box]:
    """The boxes of one tile of sub-terrain ``kind`` at difficulty ``level`` in [0, 1], its corner at (x0, y0):

    - ``stairs_up`` / ``stairs_down``: steps 0.3 m deep, 0.05 + 0.15 level m high, from the tile's first third up
      (down) to a platform;
    - ``gaps``: platforms 0.3 m high, 1.0 m long, with gaps of 0.1 + 0.5 level m;
    - ``beam``: a beam 0.3 m high and 0.4 - 0.3 level m wide along the tile;
    - ``stones``: 0.4 m square stones 0.3 m high, 0.05 + 0.25 level m apart;
    - ``slope``: a ramp rising at 3 + 15 level degrees over the tile's middle third, then its top as a platform;
    - ``rough``: 0.25 m cells of heights drawn in [0, 0.02 + 0.08 level] m (``rng``).

    Raises:
      ValueError: an unknown ``kind`` or a ``level`` outside [0, 1].
    """
    if kind not in SUBTERRAINS:
        raise ValueError(f"terrain: {kind!r} is not a sub-terrain; expected one of {', '.join(SUBTERRAINS)}")
    if not 0.0 <= level <= 1.0:
        raise ValueError(f"terrain: level {level}, expected a difficulty in [0, 1]")
    lx, ly = tile
    x1, y1 = x0 + lx, y0 + ly
    boxes: list[Box] = []
    if kind in ("stairs_up", "stairs_down"):
        h, depth = 0.05 + 0.15 * level, 0.3
        start, nstep = x0 + lx / 3, int((lx / 3) / depth)
        for k in range(nstep):
            top = (k + 1) * h if kind == "stairs_up" else (nstep - k) * h
            boxes.append(_block(start + k * depth, start + (k + 1) * depth, y0, y1, top))
        if kind == "stairs_up":
            boxes.append(_block(start + nstep * depth, x1, y0, y1, nstep * h))
        else:
            boxes.append(_block(x0, start, y0, y1, (nstep + 1) * h))
    elif kind == "gaps":
        gap, length, x = 0.1 + 0.5 * level, 1.0, x0
        while x < x1 - 1e-9:
            boxes.append(_block(x, min(x + length, x1), y0, y1, 0.3))
            x += length + gap
    elif kind == "beam":
        width = 0.4 - 0.3 * level
        yc = (y0 + y1) / 2
        boxes.append(_block(x0, x1, yc - width / 2, yc + width / 2, 0.3))
    elif kind == "stones":
        side, gap = 0.4, 0.05 + 0.25 * level
        x = x0
        while x + side <= x1 + 1e-9:
            y = y0
            while y + side <= y1 + 1e-9:
                boxes.append(_block(x, x + side, y, y + side, 0.3))
                y += side + gap
            x += side + gap
    elif kind == "slope":
        angle = math.radians(3.0 + 15.0 * level)
        run = lx / 3
        length, thick = run / math.cos(angle), 0.1
        rise = run * math.tan(angle)
        # the ramp: a box of half-thickness thick/2 whose top face goes from (x0 + lx/3, 0) to (x0 + 2lx/3, rise)
        cx, cz = x0 + lx / 3 + run / 2, rise / 2
        nx, nz = -math.sin(angle), math.cos(angle)  # the top face's normal
        half = angle / 2
        boxes.append(Box((cx - nx * thick / 2, (y0 + y1) / 2, cz - nz * thick / 2), (length / 2, ly / 2, thick / 2),
                         (math.cos(half), 0.0, -math.sin(half), 0.0)))
        boxes.append(_block(x0 + 2 * lx / 3, x1, y0, y1, rise))
    elif kind == "rough":
        rng = rng if rng is not None else np.random.default_rng(0)
        cell, high = 0.25, 0.02 + 0.08 * level
        for i in range(int(round(lx / cell))):
            for j in range(int(round(ly / cell))):
                top = float(rng.uniform(0.0, high))
                if top > 1e-3:
                    boxes.append(_block(x0 + i * cell, x0 + (i + 1) * cell, y0 + j * cell, y0 + (j + 1) * cell, top))
    return boxes


def terrain_boxes(kinds: tuple[str, ...], levels: int = 5, tile: tuple[float, float] = (6.0, 3.0),
                  seed: int = 0) -> list[Box]:
    """Tiles of each sub-terrain of ``kinds`` (a row each, along +y) at ``levels`` difficulties from 0 to 1 (columns
    along +x, the first tile's near edge at x = 0, the rows centred on y = 0). Returns their boxes."""
    if levels < 1:
        raise ValueError(f"terrain: levels {levels}, expected at least 1")
    rng = np.random.default_rng(seed)
    boxes = []
    for row, kind in enumerate(kinds):
        y0 = (row - len(kinds) / 2) * tile[1]
        for col in range(levels):
            level = col / (levels - 1) if levels > 1 else 0.0
            boxes += tile_boxes(kind, col * tile[0], y0, level, tile, rng)
    return boxes


def add_terrain(model: str | os.PathLike | mujoco.MjSpec, boxes: list[Box]) -> mujoco.MjModel:
    """The model of ``model`` (an MJCF file or an MjSpec) with ``boxes`` added as world-body box geoms named
    ``terrain_<i>``, in :data:`TERRAIN_GROUP`, with the floor plane's contact parameters (contype, conaffinity,
    condim, friction, solref, solimp, margin, gap, priority). Returns the compiled MjModel.

    Raises:
      ValueError: the model has no floor plane in its world body to take the parameters from.
    """
    spec = model if isinstance(model, mujoco.MjSpec) else mujoco.MjSpec.from_file(os.fspath(model))
    floors = [g for g in spec.worldbody.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    if not floors:
        raise ValueError(f"{model}: no plane geom in the world body; terrain takes its contact parameters from the "
                         "floor")
    floor = floors[0]
    for i, b in enumerate(boxes):
        g = spec.worldbody.add_geom()
        g.name = f"terrain_{i}"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size, g.pos, g.quat = list(b.size), list(b.pos), list(b.quat)
        g.group = TERRAIN_GROUP
        for attr in ("contype", "conaffinity", "condim", "friction", "solref", "solimp", "solmix", "margin", "gap",
                     "priority", "rgba"):
            if hasattr(floor, attr):
                setattr(g, attr, getattr(floor, attr))
    return spec.compile()


SCAN_CELL = 0.25
"""Side [m] of the cells of the height scan's grid of boxes."""


def terrain_struct(boxes: list[Box], device: str, ground: float = 0.0) -> _geom.Terrain:
    """The terrain argument of the height kernels (kernels/geom.Terrain) on ``device``: the boxes' centres,
    rotations and half sizes, in a grid of :data:`SCAN_CELL` cells, each cell listing the boxes whose bounding box,
    grown by 0.1 mm for rounding, covers it (wmimic.collision_driver.box_grid), and the floor's height ``ground``.
    One unused box where there are none (a kernel argument needs an element)."""
    from wmimic.collision_driver import box_aabb, box_grid

    n = max(len(boxes), 1)
    pos = np.zeros((n, 3), np.float32)
    size = np.zeros((n, 3), np.float32)
    mat = np.tile(np.eye(3, dtype=np.float32), (n, 1, 1))
    for i, b in enumerate(boxes):
        pos[i], size[i] = b.pos, b.size
        m9 = np.zeros(9)
        mujoco.mju_quat2Mat(m9, np.asarray(b.quat, dtype=np.float64))
        mat[i] = m9.reshape(3, 3)
    if boxes:
        lo, hi = box_aabb(pos, mat, size)
        origin, shape, cell_adr, cell_box, _ = box_grid(lo - 1e-4, hi + 1e-4, SCAN_CELL)
    else:
        origin, shape, cell_adr, cell_box = (0.0, 0.0), (1, 1), np.zeros(2, np.int32), np.zeros(1, np.int32)
    t = _geom.Terrain()
    t.grid_origin, t.grid_shape, t.grid_cell = wp.vec2(*origin), wp.vec2i(*shape), float(SCAN_CELL)
    t.cell_adr = wp.array(np.asarray(cell_adr, np.int32), dtype=int, device=device)
    t.cell_box = wp.array(np.asarray(cell_box, np.int32), dtype=int, device=device)
    t.box_pos = wp.array(pos, dtype=wp.vec3, device=device)
    t.box_mat = wp.array(mat, dtype=wp.mat33, device=device)
    t.box_size = wp.array(size, dtype=wp.vec3, device=device)
    t.ground = float(ground)
    return t


def scan_points(length: float = 1.6, width: float = 1.0, spacing: float = 0.1, behind: float = 0.6) -> np.ndarray:
    """The height scan's grid in the root's heading frame (npoint, 2) [m]: x from ``-behind`` to ``length -
    behind`` (forward), y across ``width`` centred on the root, every ``spacing`` (1.6 m x 1.0 m at 0.1 m: 187
    points)."""
    xs = np.linspace(-behind, length - behind, int(round(length / spacing)) + 1)
    ys = np.linspace(-width / 2, width / 2, int(round(width / spacing)) + 1)
    return np.array([(x, y) for x in xs for y in ys], dtype=np.float32)


def height_scan(boxes: list[Box], points: np.ndarray, ground: float = 0.0, device: str = "cpu") -> np.ndarray:
    """The terrain's height [m] under each of ``points`` (..., 2) [m]: the highest box surface a vertical ray
    meets there, or ``ground`` (the floor). Returns (...) heights (the host side of ``kernels/geom.height_scan``)."""
    pts = np.asarray(points, dtype=np.float32)
    flat = pts.reshape(-1, 2)
    out = wp.zeros(len(flat), dtype=float, device=device)
    wp.launch(_geom.height_scan, dim=len(flat), device=device,
              inputs=[terrain_struct(boxes, device, ground), wp.array(flat, dtype=wp.vec2, device=device)],
              outputs=[out])
    return out.numpy().reshape(pts.shape[:-1])


def parse_terrain(text: str) -> tuple[str, ...]:
    """``stairs_up,gaps`` as sub-terrain names (the rows of :func:`terrain_boxes`); raises ValueError naming an
    unknown one."""
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    unknown = [k for k in kinds if k not in SUBTERRAINS]
    if not kinds or unknown:
        raise ValueError(f"terrain {text!r}: expected sub-terrains among {', '.join(SUBTERRAINS)} separated by "
                         f"commas" + (f"; unknown: {', '.join(unknown)}" if unknown else ""))
    return kinds

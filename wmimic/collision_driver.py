"""The collision stage (mj_collision's narrow phase for the model's geom pairs) and its layout: which geom pairs may
touch, with MuJoCo's filter and parameter mixing, and the contact slots each pair fills (``PAIR_SLOTS``, derived from
``COLLIDERS`` of ``kernels/collision.py``, the one table of supported pairs)."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import warp as wp

from wmimic.kernels import collision as _col
from wmimic.kernels.collision import PAIR_SLOTS, supported_pairs
from wmimic.kernels.math import GeomType
from wmimic.mjcf import element_name, geom_type_name
from wmimic.types import Data, Model, farray, iarray


def collision(m: Model, d: Data):
    """As mj_collision for the model's geom pairs: ``contact_*``, ``ncon`` and ``body_contact``; needs
    kinematics."""
    d.ncon.zero_()
    d.body_contact.zero_()
    if m.npair == 0:
        return
    if m.nbp_geom:
        wp.launch(_col.broadphase, dim=(d.nworld, m.nbp_geom),
                  inputs=[m.bp_geom, m.bp_radius, m.bp_candadr, m.bp_candnum, m.bp_origin, m.bp_shape, m.bp_cell,
                          m.bp_celladr, m.bp_cellbox, m.bp_boxgeom, m.bp_boxrange, m.bp_boxlo, m.bp_boxhi,
                          d.geom_xpos],
                  outputs=[d.cand_geom], device=m.device)
    wp.launch(_col.collide, dim=(d.nworld, m.npair),
              inputs=[m.pair_geom1, m.pair_geom2, m.pair_slot, m.pair_nslot, m.pair_margin, m.pair_cand, m.geom_type,
                      m.geom_bodyid, m.geom_size, d.geom_xpos, d.geom_xmat, d.cand_geom],
              outputs=[d.contact_dist, d.contact_pos, d.contact_frame, d.contact_active, d.contact_geom],
              device=m.device)
    wp.launch(_col.contact_count, dim=(d.nworld, m.nconmax),
              inputs=[m.con_geom1, m.con_geom2, m.geom_bodyid, d.contact_active],
              outputs=[d.ncon, d.body_contact], device=m.device)



MUJOCO_VERSION = tuple(int(x) for x in mujoco.__version__.split(".")[:2])
"""The installed MuJoCo's (major, minor) version."""

CHANGED_AFTER_40 = {(int(GeomType.CAPSULE), int(GeomType.BOX))}
"""Geom-type pairs whose collider MuJoCo 4.1 changed: wmimic collides them as MuJoCo 4.0 does, so it refuses them
where a later MuJoCo is installed."""


@dataclasses.dataclass
class Pair:
    """A geom pair that may collide, with MuJoCo's contact parameters for it."""

    geom1: int
    """The geom of the lower type (MuJoCo's order)."""
    geom2: int
    nslot: int
    """The most contacts its collider makes (``PAIR_SLOTS``)."""
    condim: int
    friction: np.ndarray
    """Sliding, torsional and rolling friction, at least mjMINMU (3,)."""
    solref: np.ndarray
    solimp: np.ndarray
    margin: float
    """Distance [m] within which a contact makes constraint rows."""
    gap: float
    """Distance [m] beyond the margin within which a contact is still detected."""
    cand: int = -1
    """-1 for a pair of fixed geoms; else a broadphase candidate slot (``Data.cand_geom``): its terrain box, the
    pair's world-body geom, is the one the broadphase put there this step (none: no contact)."""


def geom_pair_name(mjm: mujoco.MjModel, g1: int, g2: int) -> str:
    """How errors name a geom pair: ``geoms 'a' and 'b'``."""
    geom = mujoco.mjtObj.mjOBJ_GEOM
    return f"geoms {element_name(mjm, geom, g1)!r} and {element_name(mjm, geom, g2)!r}"


def _collides(mjm: mujoco.MjModel, g1: int, g2: int, excluded: set[tuple[int, int]]) -> bool:
    """MuJoCo's filter for a geom pair: contype/conaffinity, not the same welded body, not parent and child
    (unless mjDSBL_FILTERPARENT or the parent is the world), not an <exclude>d body pair."""
    if not ((mjm.geom_contype[g1] & mjm.geom_conaffinity[g2]) or (mjm.geom_contype[g2] & mjm.geom_conaffinity[g1])):
        return False
    b1, b2 = mjm.geom_bodyid[g1], mjm.geom_bodyid[g2]
    w1, w2 = mjm.body_weldid[b1], mjm.body_weldid[b2]
    if w1 == w2:
        return False
    if not mjm.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT and w1 and w2:
        if mjm.body_weldid[mjm.body_parentid[w1]] == w2 or mjm.body_weldid[mjm.body_parentid[w2]] == w1:
            return False
    return (min(b1, b2), max(b1, b2)) not in excluded


def _solmix(mjm: mujoco.MjModel, g1: int, g2: int) -> float:
    """The weight of geom 1's solref and solimp in a pair's mix: from the geoms' ``solmix`` (MuJoCo 4.0), or one
    half (MuJoCo 4.1 on, whose ``option/solmix="average"`` replaced them; :func:`wmimic.support.check_model` refuses
    the other modes)."""
    if not hasattr(mjm, "geom_solmix"):
        return 0.5
    s1, s2 = mjm.geom_solmix[g1], mjm.geom_solmix[g2]
    if s1 < mujoco.mjMINVAL and s2 < mujoco.mjMINVAL:
        return 0.5
    if s1 < mujoco.mjMINVAL:
        return 0.0
    if s2 < mujoco.mjMINVAL:
        return 1.0
    return s1 / (s1 + s2)


def _mixed_params(mjm: mujoco.MjModel, g1: int, g2: int):
    """Contact parameters of a geom pair as MuJoCo mixes them: the higher priority geom's, or else the larger condim
    and friction and the :func:`_solmix`-weighted solref and solimp; margin and gap are the sums of the geoms'."""
    p1, p2 = mjm.geom_priority[g1], mjm.geom_priority[g2]
    if p1 != p2:
        src = g1 if p1 > p2 else g2
        condim = int(mjm.geom_condim[src])
        friction = np.array(mjm.geom_friction[src])
        solref = np.array(mjm.geom_solref[src])
        solimp = np.array(mjm.geom_solimp[src])
    else:
        condim = int(max(mjm.geom_condim[g1], mjm.geom_condim[g2]))
        friction = np.maximum(mjm.geom_friction[g1], mjm.geom_friction[g2])
        mix = _solmix(mjm, g1, g2)
        r1, r2 = mjm.geom_solref[g1], mjm.geom_solref[g2]
        solref = mix * r1 + (1 - mix) * r2 if (r1[0] > 0 and r2[0] > 0) else np.minimum(r1, r2)
        solimp = mix * mjm.geom_solimp[g1] + (1 - mix) * mjm.geom_solimp[g2]
    margin = mjm.geom_margin[g1] + mjm.geom_margin[g2]
    gap = mjm.geom_gap[g1] + mjm.geom_gap[g2]
    return condim, np.maximum(mujoco.mjMINMU, friction), solref, solimp, margin, gap


def _candidate_pairs(mjm: mujoco.MjModel, excluded: set[tuple[int, int]]):
    """The geom pairs MuJoCo's collision checks, with their contact parameters ``(condim, friction, solref, solimp,
    margin, gap)``: first the explicit ``<contact><pair>`` elements with their own parameters (they ignore
    contype/conaffinity and ``<exclude>``), then every pair that passes :func:`_collides` and is not an explicit
    pair's, with the geoms' mixed parameters (:func:`_mixed_params`).

    Raises:
      ValueError: for an explicit pair whose two tangential frictions differ or that sets solreffriction (not
        simulated), naming the pair.
    """
    explicit = set()
    for p in range(mjm.npair):
        g1, g2 = int(mjm.pair_geom1[p]), int(mjm.pair_geom2[p])
        name = element_name(mjm, mujoco.mjtObj.mjOBJ_PAIR, p)
        where = f"contact pair {name!r} ({geom_pair_name(mjm, g1, g2)})"
        friction = np.asarray(mjm.pair_friction[p], dtype=np.float64)
        if friction[0] != friction[1]:
            raise ValueError(f"{where}: friction {friction[0]:g} {friction[1]:g}: two different tangential "
                             "frictions are not simulated (expected equal first two values)")
        if np.any(np.asarray(mjm.pair_solreffriction[p]) != 0):
            raise ValueError(f"{where}: solreffriction is not simulated (expected 0 0)")
        explicit.add((min(g1, g2), max(g1, g2)))
        yield g1, g2, (int(mjm.pair_dim[p]), np.maximum(mujoco.mjMINMU, friction[:3]), np.array(mjm.pair_solref[p]),
                       np.array(mjm.pair_solimp[p]), float(mjm.pair_margin[p]), float(mjm.pair_gap[p]))
    for g1 in range(mjm.ngeom):
        for g2 in range(g1 + 1, mjm.ngeom):
            if (g1, g2) not in explicit and _collides(mjm, g1, g2, excluded):
                yield g1, g2, _mixed_params(mjm, g1, g2)


def pair_layout(mjm: mujoco.MjModel) -> list[Pair]:
    """The geom pairs that may collide, each with its contact parameters, in MuJoCo's order; none where contacts
    or constraints are disabled.

    Raises:
      ValueError: for contacts wmimic does not simulate (a pair of geom types not in ``PAIR_SLOTS``, condim other
        than 1 or 3, elliptic cones, an explicit pair with two tangential frictions or solreffriction), naming the
        geoms.
    """
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit
    if flags & (dsbl.mjDSBL_CONSTRAINT | dsbl.mjDSBL_CONTACT) or not mjm.ngeom:
        return []
    if mjm.opt.cone != int(mujoco.mjtCone.mjCONE_PYRAMIDAL):
        raise ValueError("only pyramidal friction cones (option cone=\"pyramidal\") are supported")
    excluded = set()
    for sig in np.asarray(mjm.exclude_signature).reshape(-1):
        b1, b2 = int(sig) >> 16, int(sig) & 0xFFFF
        excluded.add((min(b1, b2), max(b1, b2)))
    pairs = []
    for g1, g2, params in _candidate_pairs(mjm, excluded):
        a, b = (g1, g2) if mjm.geom_type[g1] <= mjm.geom_type[g2] else (g2, g1)
        kind = (int(mjm.geom_type[a]), int(mjm.geom_type[b]))
        if kind not in PAIR_SLOTS:
            names = " and ".join(geom_type_name(t) for t in kind)
            raise ValueError(f"{geom_pair_name(mjm, g1, g2)} ({names}) may collide, but wmimic collides only "
                             f"{supported_pairs()} (exclude the pair with contype/conaffinity or <exclude>)")
        if kind in CHANGED_AFTER_40 and MUJOCO_VERSION >= (4, 1):
            names = " and ".join(geom_type_name(t) for t in kind)
            raise ValueError(f"{geom_pair_name(mjm, g1, g2)} ({names}) may collide, but MuJoCo "
                             f"{mujoco.__version__}'s {names} collider differs from MuJoCo 4.0's, which wmimic "
                             "implements (exclude the pair, or install mujoco<4.1)")
        condim, friction, solref, solimp, margin, gap = params
        if condim not in (1, 3):
            raise ValueError(f"{geom_pair_name(mjm, a, b)}: condim {condim} is not supported; expected 1 or 3")
        pairs.append(Pair(a, b, PAIR_SLOTS[kind], condim, friction, solref, solimp, float(margin), float(gap)))
    return pairs


BROADPHASE_MIN_BOXES = 16
"""World-body boxes with the same contact parameters (a terrain) from which on the broadphase pairs each other geom
with candidate slots for the boxes near it instead of a pair per box."""
BROADPHASE_CELL = 0.25
"""Side [m] of the broadphase grid's square cells (a rough-ground box's)."""


@dataclasses.dataclass
class Broadphase:
    """The broadphase of a terrain: its boxes in a grid of square cells in the ground plane, and per geom that may
    touch them its query radius and candidate slots. A geom's query is the square of its bounding sphere plus the
    pair's margin and gap; each box whose world bounding box meets the query's (in 3D) takes the geom's next
    candidate slot, in the order of the grid's cells (rows of +x, along +y) and the boxes within a cell; a box is
    listed by every cell its bounding box covers and reported by the first of them inside the query. ``candnum``
    is the most boxes any query window of the geom's width in cells can list, so no box is ever left out."""

    geom: np.ndarray
    """The geoms with candidate slots (ngeom_bp,)."""
    radius: np.ndarray
    """Their query radius [m]: bounding sphere (geom_rbound) + margin + gap (ngeom_bp,)."""
    candadr: np.ndarray
    """First candidate slot of each (ngeom_bp,)."""
    candnum: np.ndarray
    """Candidate slots of each (ngeom_bp,)."""
    origin: tuple[float, float]
    """The grid's corner (x, y) [m]."""
    shape: tuple[int, int]
    """Cells along x and y."""
    cell_adr: np.ndarray
    """CSR offsets of each cell's boxes, row-major over (y, x) (nx ny + 1,)."""
    cell_box: np.ndarray
    """Box indices (into ``box_geom``) of each cell."""
    box_geom: np.ndarray
    """The terrain's box geoms (nbox,)."""
    box_range: np.ndarray
    """Cells each box's bounding box covers: x0, x1, y0, y1, inclusive (nbox, 4)."""
    box_lo: np.ndarray
    """World bounding box of each box, low corner (nbox, 3)."""
    box_hi: np.ndarray
    """High corner (nbox, 3)."""


def box_aabb(pos: np.ndarray, mat: np.ndarray, size: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounding boxes (low, high corners (n, 3)) of boxes of centres ``pos`` (n, 3), rotations ``mat``
    (n, 3, 3) and half sizes ``size`` (n, 3): centre -+ |R| size."""
    half = np.einsum("nij,nj->ni", np.abs(np.asarray(mat, dtype=np.float64)), np.asarray(size, dtype=np.float64))
    pos = np.asarray(pos, dtype=np.float64)
    return pos - half, pos + half


def box_bounds(mjm: mujoco.MjModel, geoms) -> tuple[np.ndarray, np.ndarray]:
    """World axis-aligned bounding boxes (:func:`box_aabb`) of world-body box geoms."""
    mats = np.zeros((len(geoms), 9))
    for i, g in enumerate(geoms):
        mujoco.mju_quat2Mat(mats[i], mjm.geom_quat[g])
    return box_aabb(mjm.geom_pos[geoms].reshape(-1, 3), mats.reshape(-1, 3, 3), mjm.geom_size[geoms].reshape(-1, 3))


def box_grid(lo: np.ndarray, hi: np.ndarray, cell: float = BROADPHASE_CELL):
    """The grid of boxes with bounding boxes ``lo``-``hi`` (n, 3): (origin, shape, cell_adr, cell_box, box_range),
    as :class:`Broadphase` describes them."""
    origin = (float(lo[:, 0].min()), float(lo[:, 1].min()))
    nx = int(np.floor((hi[:, 0].max() - origin[0]) / cell)) + 1
    ny = int(np.floor((hi[:, 1].max() - origin[1]) / cell)) + 1
    rng = np.stack([np.floor((lo[:, 0] - origin[0]) / cell), np.floor((hi[:, 0] - origin[0]) / cell),
                    np.floor((lo[:, 1] - origin[1]) / cell), np.floor((hi[:, 1] - origin[1]) / cell)], 1)
    rng = np.clip(rng.astype(np.int64), 0, [nx - 1, nx - 1, ny - 1, ny - 1])
    cells = [[] for _ in range(nx * ny)]
    for b, (x0, x1, y0, y1) in enumerate(rng):
        for j in range(y0, y1 + 1):
            for i in range(x0, x1 + 1):
                cells[j * nx + i].append(b)
    cell_adr = np.cumsum([0] + [len(c) for c in cells])
    cell_box = np.asarray([b for c in cells for b in c], dtype=np.int64)
    return origin, (nx, ny), cell_adr, cell_box, rng


def window_bound(box_range: np.ndarray, shape: tuple[int, int], width: int) -> int:
    """The most boxes whose cell ranges meet one window of ``width`` x ``width`` cells, over every window position
    (windows may hang over the grid's edges): a box meets the windows whose first cell lies within ``width - 1``
    cells before its range, so the count per window is a sum of rectangles (a 2D difference array)."""
    nx, ny = shape
    acc = np.zeros((ny + width + 1, nx + width + 1), dtype=np.int64)  # window origins -(width-1)..n-1, shifted
    for x0, x1, y0, y1 in box_range:
        acc[y0, x0] += 1
        acc[y0, x1 + width] -= 1
        acc[y1 + width, x0] -= 1
        acc[y1 + width, x1 + width] += 1
    return int(acc.cumsum(0).cumsum(1).max()) if len(box_range) else 0


def query_width(radius: float, cell: float = BROADPHASE_CELL) -> int:
    """Cells per axis a query of ``radius`` may span: its 2 radius, and one more for where it starts in a cell and
    one for rounding."""
    return int(np.floor(2.0 * radius / cell)) + 3


def _contact_key(mjm: mujoco.MjModel, g: int) -> tuple:
    """A geom's contact parameters: two terrain boxes with the same key pair alike with every other geom."""
    fields = ("geom_contype", "geom_conaffinity", "geom_condim", "geom_priority", "geom_friction", "geom_solref",
              "geom_solimp", "geom_margin", "geom_gap") + (("geom_solmix",) if hasattr(mjm, "geom_solmix") else ())
    return tuple(tuple(np.atleast_1d(getattr(mjm, f)[g]).tolist()) for f in fields)


def broadphase_layout(mjm: mujoco.MjModel, pairs: list[Pair]) -> tuple[list[Pair], Broadphase | None]:
    """Replaces the pairs of a terrain's boxes by broadphase candidates: where at least
    :data:`BROADPHASE_MIN_BOXES` world-body boxes share their contact parameters and are in no explicit
    ``<pair>``, each geom that pairs with all of them (and alike with each) gets ``candnum`` candidate pairs in place
    of its pairs with the boxes (at the first one's place), so that its contact slots grow with the boxes near it,
    not with the terrain. Returns the pairs and the :class:`Broadphase` (None where there is no such terrain)."""
    explicit = {int(g) for p in range(mjm.npair) for g in (mjm.pair_geom1[p], mjm.pair_geom2[p])}
    groups: dict[tuple, list[int]] = {}
    for g in range(mjm.ngeom):
        if mjm.geom_bodyid[g] == 0 and mjm.geom_type[g] == int(GeomType.BOX) and g not in explicit:
            groups.setdefault(_contact_key(mjm, g), []).append(g)
    boxes = max(groups.values(), key=len, default=[])
    if len(boxes) < BROADPHASE_MIN_BOXES:
        return pairs, None
    inbox = set(boxes)
    by_geom: dict[int, list[Pair]] = {}
    for p in pairs:
        if (p.geom1 in inbox) != (p.geom2 in inbox):
            by_geom.setdefault(p.geom2 if p.geom1 in inbox else p.geom1, []).append(p)

    def same(a: Pair, b: Pair) -> bool:
        return (a.nslot, a.condim, a.margin, a.gap) == (b.nslot, b.condim, b.margin, b.gap) and all(
            np.array_equal(x, y) for x, y in ((a.friction, b.friction), (a.solref, b.solref), (a.solimp, b.solimp)))

    moved = {g: ps for g, ps in by_geom.items() if len(ps) == len(boxes) and all(same(ps[0], p) for p in ps)}
    if not moved:
        return pairs, None
    lo, hi = box_bounds(mjm, boxes)
    origin, shape, cell_adr, cell_box, box_range = box_grid(lo, hi)
    geoms, radius, candadr, candnum = [], [], [], []
    out, done = [], set()
    for p in pairs:
        g = p.geom2 if p.geom1 in inbox else p.geom1
        if g not in moved or (p.geom1 not in inbox and p.geom2 not in inbox):
            out.append(p)
            continue
        if g in done:
            continue
        done.add(g)
        r = float(mjm.geom_rbound[g]) + p.margin + p.gap
        num = window_bound(box_range, shape, query_width(r))
        geoms.append(g)
        radius.append(r)
        candadr.append(sum(candnum))
        candnum.append(num)
        for k in range(num):
            out.append(dataclasses.replace(p, cand=candadr[-1] + k))
    bp = Broadphase(np.asarray(geoms), np.asarray(radius), np.asarray(candadr), np.asarray(candnum), origin, shape,
                    cell_adr, cell_box, np.asarray(boxes), box_range, lo, hi)
    return out, bp


def pair_fields(pairs: list[Pair], bp: Broadphase | None, device: str) -> dict:
    """The Model fields of the collision stage (``npair``, ``pair_*``, ``ncand``, ``bp_*``) for ``pairs`` and the
    broadphase ``bp`` on ``device``; a pair's contact slots follow the previous pair's."""
    fields = {
        "npair": len(pairs),
        "pair_geom1": iarray([p.geom1 for p in pairs], device),
        "pair_geom2": iarray([p.geom2 for p in pairs], device),
        "pair_nslot": iarray([p.nslot for p in pairs], device),
        "pair_slot": iarray(np.cumsum([0] + [p.nslot for p in pairs])[:-1], device),
        "pair_margin": farray(np.asarray([p.margin + p.gap for p in pairs], dtype=np.float64), device),
        "pair_cand": iarray([p.cand for p in pairs], device),
    }
    if bp is None:  # one unused element where an array would be empty (a kernel argument needs one)
        bp = Broadphase(np.zeros(0, int), np.zeros(0), np.zeros(0, int), np.zeros(0, int), (0.0, 0.0), (1, 1),
                        np.zeros(2, int), np.zeros(1, int), np.zeros(1, int), np.zeros((1, 4), int), np.zeros((1, 3)),
                        np.zeros((1, 3)))
    fields.update({
        "ncand": int(bp.candnum.sum()),
        "nbp_geom": len(bp.geom),
        "bp_geom": iarray(bp.geom, device),
        "bp_radius": farray(bp.radius, device),
        "bp_candadr": iarray(bp.candadr, device),
        "bp_candnum": iarray(bp.candnum, device),
        "bp_origin": wp.vec2(*bp.origin),
        "bp_shape": wp.vec2i(*bp.shape),
        "bp_cell": float(BROADPHASE_CELL),
        "bp_celladr": iarray(bp.cell_adr, device),
        "bp_cellbox": iarray(bp.cell_box, device),
        "bp_boxgeom": iarray(bp.box_geom, device),
        "bp_boxrange": wp.array(np.asarray(bp.box_range, dtype=np.int32), dtype=wp.vec4i, device=device),
        "bp_boxlo": farray(bp.box_lo, device, wp.vec3),
        "bp_boxhi": farray(bp.box_hi, device, wp.vec3),
    })
    return fields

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
    wp.launch(_col.collide, dim=(d.nworld, m.npair),
              inputs=[m.pair_geom1, m.pair_geom2, m.pair_slot, m.pair_nslot, m.pair_margin, m.geom_type,
                      m.geom_size, d.geom_xpos, d.geom_xmat],
              outputs=[d.contact_dist, d.contact_pos, d.contact_frame, d.contact_active], device=m.device)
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


def pair_fields(pairs: list[Pair], device: str) -> dict:
    """The Model fields of the collision stage (``npair``, ``pair_*``) for ``pairs`` on ``device``; a pair's
    contact slots follow the previous pair's."""
    return {
        "npair": len(pairs),
        "pair_geom1": iarray([p.geom1 for p in pairs], device),
        "pair_geom2": iarray([p.geom2 for p in pairs], device),
        "pair_nslot": iarray([p.nslot for p in pairs], device),
        "pair_slot": iarray(np.cumsum([0] + [p.nslot for p in pairs])[:-1], device),
        "pair_margin": farray(np.asarray([p.margin + p.gap for p in pairs], dtype=np.float64), device),
    }

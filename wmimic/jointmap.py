"""Joint maps of ``wmimic retarget``: which source joint drives each body of the character, how the source is
scaled and which points of the character follow it. Read from JSON (the format in :class:`JointMap`); ``--map``
takes a shipped map's name (:func:`shipped_maps`) or a path."""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import os

import numpy as np

from wmimic.bvh import length_unit

MAP_FORMAT = "wmimic.jointmap"
MAP_VERSION = 1
REST_MODES = ("offsets", "first_frame")


class RetargetError(ValueError):
    """A joint map or a source that cannot be retargeted; the message names the file and field."""


@dataclasses.dataclass(frozen=True)
class BodyMap:
    joint: str
    aim: tuple[str, str]
    char_aim: object
    side: tuple[str, str] | None = None
    char_side: object = None


@dataclasses.dataclass(frozen=True)
class Keypoint:
    body: str
    joint: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    weight: float = 1.0


@dataclasses.dataclass(frozen=True)
class JointMap:
    """A joint map, as read from its JSON file. Format, version 1 (the shipped maps are ``maps/*.json``):

    ================ =========================================================================================
    key              meaning
    ================ =========================================================================================
    ``format``       ``"wmimic.jointmap"``; ``version``: ``1``
    ``character``    the model name of the character the map is for
    ``units``        metres per BVH length unit, or a name of :data:`wmimic.bvh.UNITS` (``"cmu"``, ``"cm"``)
    ``up``           the source's up axis, ``"+y"`` style; ``forward``: the way the source faces in its rest pose
    ``rest``         the source's rest pose: ``"offsets"`` (all rotation channels zero) or ``"first_frame"``
    ``skip_frames``  frames at the start of every file that are not motion (cgspeed's CMU files open with a T-pose)
    ``root_point``   source joints whose midpoint the character's root (its free joint's body) follows
    ``legs``         ``[{"source": [hip, ankle], "character": [body, body]}, ...]``: the chains whose length ratio
                     (character / source) scales the source's positions
    ``bodies``       per character body with a joint: ``joint`` (the source joint whose global rotation drives it),
                     ``aim`` (two source joints: the segment direction in the rest pose), ``char_aim`` (the same
                     direction on the character: a child body's name, two body names, or a vector in the body's
                     frame) and, optionally, ``side`` / ``char_side`` (a second direction that fixes the twist)
    ``keypoints``    ``[{"body", "offset" (in the body's frame, default 0), "joint", "weight"}, ...]``: points of
                     the character that should follow the scaled source joints (the refinement and the report)
    """

    path: str
    character: str
    units: float
    up: str
    forward: str
    rest: str
    skip_frames: int
    root_point: tuple[str, ...]
    legs: tuple[tuple[tuple[str, str], tuple[str, str]], ...]
    bodies: dict[str, BodyMap]
    keypoints: tuple[Keypoint, ...]
    description: str = ""


def shipped_maps() -> list[str]:
    """The names of the shipped joint maps (``maps/*.json``), sorted."""
    return sorted(p.name[:-5] for p in importlib.resources.files("wmimic.maps").iterdir() if p.name.endswith(".json"))


def source_joints(jmap: JointMap) -> list[str]:
    """Every source joint the map names (root point, legs, bodies' joints and directions, keypoints), sorted."""
    names = set(jmap.root_point)
    for source, _ in jmap.legs:
        names.update(source)
    for b in jmap.bodies.values():
        names.add(b.joint)
        names.update(b.aim)
        if b.side is not None:
            names.update(b.side)
    names.update(k.joint for k in jmap.keypoints)
    return sorted(names)


def guess_joint_map(joint_names: list[str], character: str, where: str) -> JointMap:
    """The shipped map for ``character`` (its MJCF model name) whose source joints are all among ``joint_names``
    (a BVH's, compared after a namespace prefix such as ``mixamorig:``); where several are, the one naming the most
    of them.

    Raises:
      RetargetError: naming ``where`` (the BVH file), when no shipped map for the character fits, with each map's
        missing joints.
    """
    have = set(joint_names) | {n.rsplit(":", 1)[-1] for n in joint_names}
    fits, misses = [], {}
    for name in shipped_maps():
        jmap = load_joint_map(name)
        if jmap.character != character:
            continue
        missing = [j for j in source_joints(jmap) if j not in have]
        if missing:
            misses[name] = missing
        else:
            fits.append((len(source_joints(jmap)), name, jmap))
    if not fits:
        detail = "; ".join(f"{n} lacks {', '.join(m[:6])}{' ...' if len(m) > 6 else ''}" for n, m in misses.items())
        raise RetargetError(f"{where}: no shipped joint map for character {character!r} fits its joints "
                            f"({detail or 'there is none for that character'}); give one with --map FILE.json")
    return max(fits, key=lambda f: (f[0], f[1]))[2]


def _axis(text, where: str, key: str) -> np.ndarray:
    if not (isinstance(text, str) and len(text) == 2 and text[0] in "+-" and text[1] in "xyz"):
        raise RetargetError(f"{where}: field {key!r} is {text!r}, expected an axis such as '+y' or '-z'")
    v = np.zeros(3)
    v["xyz".index(text[1])] = 1.0 if text[0] == "+" else -1.0
    return v


def load_joint_map(name_or_path: str) -> JointMap:
    """Reads a joint map: a shipped one by name (``cmu``, ``mixamo``) or a JSON file.

    Returns:
      the map, its ``units`` in metres per BVH unit.

    Raises:
      FileNotFoundError: for a name that is neither a file nor a shipped map.
      RetargetError: for a file that is not a valid map, naming the field.
    """
    path = name_or_path
    if not os.path.exists(path) and not path.endswith(".json"):
        if name_or_path not in shipped_maps():
            raise FileNotFoundError(f"unknown joint map {name_or_path!r}: not a file, and the shipped maps are "
                                    f"{shipped_maps()}")
        path = str(importlib.resources.files("wmimic.maps") / f"{name_or_path}.json")
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such joint map file")
    try:
        with open(path) as f:
            doc = json.load(f)
    except json.JSONDecodeError as e:
        raise RetargetError(f"{path}: not a JSON joint map: {e}") from e

    def field(key, default=...):
        if key not in doc:
            if default is ...:
                raise RetargetError(f"{path}: missing field {key!r} of the {MAP_FORMAT} format")
            return default
        return doc[key]

    if field("format") != MAP_FORMAT or field("version") != MAP_VERSION:
        raise RetargetError(f"{path}: fields 'format', 'version' are {doc.get('format')!r}, {doc.get('version')!r}; "
                            f"expected {MAP_FORMAT!r}, {MAP_VERSION}")
    rest = field("rest", "offsets")
    if rest not in REST_MODES:
        raise RetargetError(f"{path}: field 'rest' is {rest!r}, expected one of {REST_MODES}")
    up, fwd = _axis(field("up"), path, "up"), _axis(field("forward"), path, "forward")
    if abs(up @ fwd) > 0.5:
        raise RetargetError(f"{path}: fields 'up' and 'forward' are the same axis")
    bodies = {}
    for body, spec in field("bodies").items():
        try:
            bodies[body] = BodyMap(joint=spec["joint"], aim=tuple(spec["aim"]), char_aim=spec["char_aim"],
                                   side=tuple(spec["side"]) if "side" in spec else None,
                                   char_side=spec.get("char_side"))
        except (KeyError, TypeError) as e:
            raise RetargetError(f"{path}: bodies.{body}: expected 'joint', 'aim' and 'char_aim' ({e})") from e
        if len(bodies[body].aim) != 2 or (bodies[body].side is not None) != (bodies[body].char_side is not None):
            raise RetargetError(f"{path}: bodies.{body}: 'aim' needs two source joints, and 'side' goes with "
                                f"'char_side'")
    keypoints = []
    for i, spec in enumerate(field("keypoints", [])):
        try:
            keypoints.append(Keypoint(body=spec["body"], joint=spec["joint"],
                                      offset=tuple(float(v) for v in spec.get("offset", (0, 0, 0))),
                                      weight=float(spec.get("weight", 1.0))))
        except (KeyError, TypeError, ValueError) as e:
            raise RetargetError(f"{path}: keypoints[{i}]: expected 'body', 'joint', optional 'offset' (3 "
                                f"numbers) and 'weight' ({e})") from e
    legs = []
    for i, spec in enumerate(field("legs")):
        try:
            legs.append((tuple(spec["source"]), tuple(spec["character"])))
        except (KeyError, TypeError) as e:
            raise RetargetError(f"{path}: legs[{i}]: expected 'source' and 'character' joint pairs") from e
    try:
        units = length_unit(field("units"))
    except ValueError as e:
        raise RetargetError(f"{path}: field 'units': {e}") from e
    return JointMap(path=path, character=field("character"), units=units, up=field("up"), forward=field("forward"),
                    rest=rest, skip_frames=int(field("skip_frames", 0)), root_point=tuple(field("root_point")),
                    legs=tuple(legs), bodies=bodies, keypoints=tuple(keypoints),
                    description=field("description", ""))


def source_axes(jmap: JointMap) -> np.ndarray:
    """The rotation ``A`` taking the source's axes to the character's (z up, facing +x): ``v_char = A v_src``."""
    up, fwd = _axis(jmap.up, jmap.path, "up"), _axis(jmap.forward, jmap.path, "forward")
    left = np.cross(up, fwd)
    return np.stack([fwd, left, up])  # rows: the source vectors that become +x, +y, +z

"""Biovision Hierarchy (BVH) motion capture files: reading, forward kinematics and writing.

A BVH file has a ``HIERARCHY`` section (a tree of joints, each with an ``OFFSET`` from its parent and the
``CHANNELS`` it is animated by, and ``End Site`` leaves with an offset only) and a ``MOTION`` section (``Frames:``,
``Frame Time:`` and one line of channel values per frame, in the order the channels appear in the hierarchy).

Semantics used here (those of the format's common readers):

- A joint's local transform is a translation, its offset plus the values of its position channels, then a
  rotation, the product of its rotation channels' elementary rotations in the order they are listed:
  ``CHANNELS 3 Zrotation Yrotation Xrotation`` is ``Rz(a) Ry(b) Rx(c)``. Angles are in degrees.
- Global transforms compose from the root: ``R = R_parent R_local``, ``p = p_parent + R_parent t_local``.
- Lengths (offsets and position channels) are in the file's unit; :func:`read_bvh` takes the metres per unit.
  CMU's BVH conversion by B. Hahne (cgspeed) keeps the lengths of CMU's ASF/AMC files, whose unit CMU gives as
  ``(1 / 0.45) * 2.54 / 100 = 0.056444`` m (ASF ``length 0.45``, inches): :data:`UNITS` ``"cmu"``.
- End sites become joints without channels, named ``<parent>_End``.

:func:`write_bvh` writes the same format (the tests build sources with a known answer with it); :func:`export_bvh`
writes a character's clip with it (``wmimic export-bvh``).
"""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np

from wmimic.poses import character_poses

UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "cmu": 0.0254 / 0.45}
"""Metres per file unit for the names accepted by ``--units`` (``cmu``: CMU's ASF unit, see the module doc)."""

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


class BVHError(ValueError):
    """A BVH file that cannot be read; the message names the file, the line and what was expected."""


@dataclasses.dataclass
class BVH:
    """A BVH skeleton and its motion, lengths in metres."""

    path: str
    """The file it was read from."""
    names: list[str]
    """Joint names, parents before children; end sites are ``<parent>_End``."""
    parents: np.ndarray
    """Parent index of each joint, -1 for the root (njoint,)."""
    offsets: np.ndarray
    """Offset of each joint from its parent, in the parent's frame [m] (njoint, 3)."""
    channels: list[tuple[str, ...]]
    """Channel names of each joint (empty for end sites)."""
    frame_time: float
    """Seconds per frame."""
    values: np.ndarray
    """Channel values per frame, positions in metres and rotations in degrees (nframe, nchannel)."""

    @property
    def nframe(self) -> int:
        return self.values.shape[0]

    @property
    def njoint(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of the joint ``name``; a name may also match after a namespace prefix (``mixamorig:Hips``)."""
        if name in self.names:
            return self.names.index(name)
        hits = [i for i, n in enumerate(self.names) if n.rsplit(":", 1)[-1] == name]
        if len(hits) != 1:
            raise KeyError(f"{self.path}: no joint {name!r} (joints: {', '.join(self.names)})")
        return hits[0]

    def forward_kinematics(self, frames: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Global joint positions [m] (nframe, njoint, 3) and rotations (nframe, njoint, 3, 3) in the file's axes.

        ``frames``: the channel values to use (nframe, nchannel); default the file's. Zero values give the rest
        pose the offsets define.
        """
        values = self.values if frames is None else np.atleast_2d(frames)
        n = values.shape[0]
        pos = np.zeros((n, self.njoint, 3))
        rot = np.zeros((n, self.njoint, 3, 3))
        col = 0
        for j, (parent, chans) in enumerate(zip(self.parents, self.channels)):
            trans = np.broadcast_to(self.offsets[j], (n, 3)).copy()
            local = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
            for c in chans:
                v = values[:, col]
                col += 1
                axis = "XYZ".index(c[0])
                if c in POSITION_CHANNELS:
                    trans[:, axis] += v
                else:
                    local = local @ axis_rotation(axis, np.radians(v))
            if parent < 0:
                pos[:, j] = trans
                rot[:, j] = local
            else:
                pos[:, j] = pos[:, parent] + np.einsum("nij,nj->ni", rot[:, parent], trans)
                rot[:, j] = rot[:, parent] @ local
        return pos, rot


def axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) by ``angle`` [rad] (n,) about the coordinate axis ``axis`` (0, 1, 2)."""
    angle = np.atleast_1d(np.asarray(angle, dtype=np.float64))
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def euler_angles(rot: np.ndarray, order: str) -> np.ndarray:
    """Angles [rad] (n, 3) with ``rot = R_order[0](a) R_order[1](b) R_order[2](c)`` for a Tait-Bryan ``order``
    such as ``"ZYX"`` (every axis once)."""
    i, j, k = ("XYZ".index(a) for a in order)
    if sorted((i, j, k)) != [0, 1, 2]:
        raise ValueError(f"rotation order {order!r}: expected each of X, Y, Z once")
    e = 1.0 if (j - i) % 3 == 1 else -1.0  # +1 for the cyclic orders XYZ, YZX, ZXY
    b = np.arcsin(np.clip(e * rot[..., i, k], -1.0, 1.0))
    a = np.arctan2(-e * rot[..., j, k], rot[..., k, k])
    c = np.arctan2(-e * rot[..., i, j], rot[..., i, i])
    return np.stack([a, b, c], axis=-1)


class _Tokens:
    """Whitespace-separated tokens of the hierarchy with their line numbers."""

    def __init__(self, path: str, lines: list[str]):
        self.path = path
        self.items = [(tok, n + 1) for n, line in enumerate(lines) for tok in line.split()]
        self.pos = 0

    def error(self, message: str, line: int | None = None) -> BVHError:
        if line is None:
            line = self.items[min(self.pos, len(self.items) - 1)][1] if self.items else 1
        return BVHError(f"{self.path}: line {line}: {message}")

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            last = self.items[-1][1] if self.items else 1
            raise BVHError(f"{self.path}: line {last}: expected {what}, found the end of the file")
        self.pos += 1
        return self.items[self.pos - 1]

    def expect(self, word: str):
        tok, line = self.next(f"{word!r}")
        if tok != word:
            raise self.error(f"expected {word!r}, found {tok!r}", line)

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            return float(tok)
        except ValueError:
            raise self.error(f"expected {what} (a number), found {tok!r}", line) from None


def _read_joint(tok: _Tokens, name: str, parent: int, out: dict):
    index = len(out["names"])
    out["names"].append(name)
    out["parents"].append(parent)
    tok.expect("{")
    tok.expect("OFFSET")
    out["offsets"].append([tok.number(f"an OFFSET value of joint {name!r}") for _ in range(3)])
    tok.expect("CHANNELS")
    count_tok, line = tok.next(f"the channel count of joint {name!r}")
    if not count_tok.isdigit():
        raise tok.error(f"expected the channel count of joint {name!r}, found {count_tok!r}", line)
    chans = []
    for _ in range(int(count_tok)):
        c, line = tok.next(f"a channel name of joint {name!r}")
        if c not in CHANNELS:
            raise tok.error(f"unknown channel {c!r} of joint {name!r}, expected one of {', '.join(CHANNELS)}",
                            line)
        chans.append(c)
    out["channels"].append(tuple(chans))
    while True:
        word, line = tok.next(f"JOINT, End Site or '}}' in joint {name!r}")
        if word == "}":
            return
        if word == "JOINT":
            child, _ = tok.next("a joint name")
            _read_joint(tok, child, index, out)
        elif word == "End":
            tok.expect("Site")
            tok.expect("{")
            tok.expect("OFFSET")
            out["names"].append(f"{name}_End")
            out["parents"].append(index)
            out["offsets"].append([tok.number(f"an End Site OFFSET value of joint {name!r}") for _ in range(3)])
            out["channels"].append(())
            tok.expect("}")
        else:
            raise tok.error(f"expected JOINT, End Site or '}}' in joint {name!r}, found {word!r}", line)


def read_bvh(path: str | os.PathLike, units: float | str = 1.0) -> BVH:
    """Reads a BVH file.

    Args:
      path: the file.
      units: metres per length unit of the file, or a name of :data:`UNITS` (``"cmu"``, ``"cm"``, ...).

    Raises:
      BVHError: for a malformed file (a missing ``MOTION`` section, an unknown channel, a frame line with the
        wrong number of values, ...), naming the file and line.
    """
    where = os.fspath(path)
    scale = length_unit(units)
    if not os.path.isfile(where):
        raise FileNotFoundError(f"{where}: no such BVH file")
    with open(where, encoding="utf-8", errors="replace") as f:
        lines = f.read().splitlines()
    motion_line = next((n for n, line in enumerate(lines) if line.strip() == "MOTION"), None)
    head = lines if motion_line is None else lines[:motion_line]
    tok = _Tokens(where, head)
    tok.expect("HIERARCHY")
    tok.expect("ROOT")
    root, _ = tok.next("the root joint's name")
    out = {"names": [], "parents": [], "offsets": [], "channels": []}
    _read_joint(tok, root, -1, out)
    if tok.peek() is not None:
        extra, line = tok.next("")
        raise tok.error(f"expected MOTION after the hierarchy (one ROOT per file), found {extra!r}", line)
    if motion_line is None:
        raise BVHError(f"{where}: line {len(lines)}: expected a MOTION section after the hierarchy, found the end "
                       f"of the file")
    nframe = _header_value(where, lines, motion_line + 1, "Frames:")
    frame_time = _header_value(where, lines, motion_line + 2, "Frame Time:")
    if nframe != int(nframe) or nframe < 1:
        raise BVHError(f"{where}: line {motion_line + 2}: 'Frames:' is {nframe:g}, expected a positive integer")
    if not frame_time > 0:
        raise BVHError(f"{where}: line {motion_line + 3}: 'Frame Time:' is {frame_time:g}, expected seconds > 0")
    channels = out["channels"]
    nchan = sum(len(c) for c in channels)
    first = motion_line + 3
    data = [(n, line) for n, line in enumerate(lines[first:], start=first) if line.strip()]
    if len(data) != int(nframe):
        raise BVHError(f"{where}: 'Frames:' (line {motion_line + 2}) declares {int(nframe)} frames, the file has "
                       f"{len(data)} frame lines")
    values = np.zeros((len(data), nchan))
    for k, (n, line) in enumerate(data):
        parts = line.split()
        if len(parts) != nchan:
            raise BVHError(f"{where}: line {n + 1} (frame {k}): {len(parts)} values, expected {nchan} (the "
                           f"channels of the hierarchy)")
        try:
            values[k] = [float(p) for p in parts]
        except ValueError:
            raise BVHError(f"{where}: line {n + 1} (frame {k}): a value is not a number") from None
    if not np.all(np.isfinite(values)):
        k = int(np.flatnonzero(~np.all(np.isfinite(values), axis=1))[0])
        raise BVHError(f"{where}: line {data[k][0] + 1} (frame {k}): a value is not finite")
    is_pos = np.array([c in POSITION_CHANNELS for chans in channels for c in chans], dtype=bool)
    values[:, is_pos] *= scale
    return BVH(path=where, names=out["names"], parents=np.array(out["parents"]),
               offsets=np.array(out["offsets"], dtype=np.float64) * scale, channels=channels,
               frame_time=float(frame_time), values=values)


def length_unit(units: float | str) -> float:
    if isinstance(units, str):
        if units in UNITS:
            return UNITS[units]
        try:
            units = float(units)
        except ValueError:
            raise ValueError(f"units {units!r}: expected metres per unit or one of {', '.join(UNITS)}") from None
    if not units > 0:
        raise ValueError(f"units {units}: expected a positive number of metres per unit")
    return float(units)


def _header_value(where: str, lines: list[str], n: int, key: str) -> float:
    line = lines[n].strip() if n < len(lines) else ""
    if not line.startswith(key):
        raise BVHError(f"{where}: line {n + 1}: expected '{key} <value>', found {line!r}")
    try:
        return float(line[len(key):])
    except ValueError:
        raise BVHError(f"{where}: line {n + 1}: '{key}' is not followed by a number: {line!r}") from None


def write_bvh(path: str | os.PathLike, names: list[str], parents, offsets, root_pos, rotations, frame_time: float,
              order: str = "ZYX", units: float = 1.0):
    """Writes a BVH file: the root with position and rotation channels, every other joint with rotations.

    Args:
      names: joint names, parents before children; a joint named ``<parent>_End`` with no children is written
        as its parent's End Site.
      parents: parent index per joint (-1 for the root).
      offsets: offsets from the parents [m] (njoint, 3).
      root_pos: root positions per frame [m] (nframe, 3).
      rotations: local rotation matrices per frame and joint (nframe, njoint, 3, 3); end sites' are ignored.
      order: rotation channel order, e.g. ``"ZYX"`` for ``Zrotation Yrotation Xrotation``.
      units: metres per file unit.
    """
    parents = np.asarray(parents)
    offsets = np.asarray(offsets, dtype=np.float64) / units
    children = {j: [c for c in range(len(names)) if parents[c] == j] for j in range(len(names))}
    end = [n.endswith("_End") and not children[j] and parents[j] >= 0 for j, n in enumerate(names)]
    out = ["HIERARCHY"]
    animated = []

    def joint(j: int, depth: int):
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {' '.join(f'{v:.6f}' for v in offsets[j])}")
        rot = " ".join(f"{a}rotation" for a in order)
        if parents[j] < 0:
            out.append(f"{pad}\tCHANNELS 6 Xposition Yposition Zposition {rot}")
        else:
            out.append(f"{pad}\tCHANNELS 3 {rot}")
        animated.append(j)
        for c in children[j]:
            if end[c]:
                out.extend([f"{pad}\tEnd Site", pad + "\t{",
                            f"{pad}\t\tOFFSET {' '.join(f'{v:.6f}' for v in offsets[c])}", pad + "\t}"])
            else:
                joint(c, depth + 1)
        out.append(pad + "}")

    joint(int(np.flatnonzero(parents < 0)[0]), 0)
    rotations = np.asarray(rotations)
    nframe = rotations.shape[0]
    out += ["MOTION", f"Frames: {nframe}", f"Frame Time: {frame_time:.8f}"]
    angles = np.degrees(euler_angles(rotations[:, animated], order))
    root_id = int(np.flatnonzero(parents < 0)[0])
    root = np.asarray(root_pos) / units - offsets[root_id]
    for f in range(nframe):
        row = np.concatenate([root[f], angles[f].reshape(-1)])
        out.append(" ".join(f"{v:.6f}" for v in row))
    with open(path, "w") as fh:
        fh.write("\n".join(out) + "\n")


def export_bvh(mjm: mujoco.MjModel, qpos: np.ndarray, frame_time: float, path: str | os.PathLike):
    """Writes the frames ``qpos`` (nframe, nq) of a character as a BVH file (``wmimic export-bvh``), to look at in
    animation tools or to retarget onto another character.

    The BVH's joints are the character's bodies (world excluded), with their names; its rest pose (all rotations
    zero) is the character's zero pose (``qpos0``), offsets are the zero pose's body positions relative to the
    parent in world axes [m, z up, x forward], and each joint's rotation is its body's rotation from the zero pose.
    A leaf body whose geoms are off its origin gets an End Site (``<body>_End``) at twice its geoms' mean centre,
    so that the end segment has a direction (the head's top, the toe). Bodies whose joints sit at their origin (as
    the humanoid's) are reproduced exactly: reading the file back gives the bodies' positions and rotations."""
    n = qpos.shape[0]
    zero = character_poses(mjm, np.asarray(mjm.qpos0, dtype=np.float64)[None])
    xpos, xmat, _, _ = character_poses(mjm, qpos)
    names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, mjm.nbody)]
    parent = [int(mjm.body_parentid[b]) - 1 for b in range(1, mjm.nbody)]
    offsets = [zero[0][0, b] - (zero[0][0, p + 1] if p >= 0 else 0.0) for b, p in zip(range(1, mjm.nbody), parent)]
    offsets[0] = np.zeros(3)
    glob = np.einsum("nbij,bkj->nbik", xmat[:, 1:], zero[1][0, 1:])  # rotation from the zero pose, world axes
    rot = [glob[:, i] if p < 0 else np.swapaxes(glob[:, p], -1, -2) @ glob[:, i] for i, p in enumerate(parent)]
    has_child = set(parent)
    geom_body = np.asarray(mjm.geom_bodyid)
    for i in range(len(names)):
        b = i + 1
        centre = np.mean(mjm.geom_pos[geom_body == b], axis=0) if np.any(geom_body == b) else np.zeros(3)
        if i in has_child or np.linalg.norm(centre) < 1e-6:
            continue
        names.append(f"{names[i]}_End")
        parent.append(i)
        offsets.append(zero[1][0, b] @ (2 * centre))
        rot.append(np.broadcast_to(np.eye(3), (n, 3, 3)))
    write_bvh(path, names, parent, np.array(offsets), xpos[:, 1], np.stack(rot, axis=1), frame_time, order="ZYX")

"""Reference motions: the wmimic clip format, DeepMimic's motion files, loop semantics and the search for a loop.

wmimic clip format, version 1 (``.npz``, written by :func:`save_motion`):

=============== ============== ===============================================================================
key             shape, dtype   meaning
=============== ============== ===============================================================================
``format``      (), str        ``"wmimic.motion"``
``version``     (), int        ``1``
``qpos``        (nframe, nq)   MuJoCo qpos of the character per frame (z-up, quaternions w, x, y, z)
``frame_times`` (nframe,)      time of each frame [s]; starts at 0, strictly increasing
``loop``        (), str        ``"wrap"`` or ``"none"``
``source``      (), str        where the clip came from (free text)
``character``   (), str        model name of the character the qpos layout belongs to
``fall_contacts`` (), str      optional: comma-separated bodies whose ground contact ends an episode as a fall
                               (``""``: contact never ends it); absent: the character's ``fall_contact`` flags
``root_rot_fail`` (), bool     optional: a root rotation more than 90 degrees from the reference's is a fall
                               (DeepMimic's root-rotation failure); absent: true
=============== ============== ===============================================================================

Termination settings (:class:`Termination`) travel with the clip, as DeepMimic's per-skill arguments travel with
each skill. DeepMimic motion files carry none, so they get them from :data:`DEEPMIMIC_TERMINATION`, keyed by the
skill in the file name (``humanoid3d_<skill>.txt``); the environment's settings override both
(``wmimic train --fall-contacts root,chest,neck``).

Loop modes. ``none`` holds the first frame before t = 0 and the last after the end (with zero velocity).
``wrap`` repeats the clip with period ``duration`` (the last frame is the first of the next cycle); the root's
horizontal displacement and heading change over one cycle, from the first to the last frame, are accumulated
cycle after cycle, so a walking character keeps walking forward.

Reference velocities are per-frame central differences on the rotation manifold in MuJoCo's qvel layout: world
linear velocity and body-frame angular velocity for the free joint, body-frame angular velocity for ball joints.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.resources
import json
import os
import pathlib
import tempfile

import mujoco
import numpy as np
import warp as wp

from wmimic import quat
from wmimic.kernels.math import JNT_BALL, JNT_FREE, JNT_HINGE
from wmimic.types import Model

FORMAT = "wmimic.motion"
VERSION = 1
LOOP_MODES = ("wrap", "none")
QUAT_TOL = 1e-3
"""Largest accepted deviation of a quaternion norm from 1 in a wmimic clip (quaternions are renormalized)."""
DEEPMIMIC_QUAT_TOL = 0.5
"""The same for DeepMimic files, whose clips carry quaternions with norms from 0.58 to 1.42 (DeepMimic normalizes
them on load); a zero or wildly scaled quaternion is still rejected."""

# DeepMimic humanoid3d joint order in a motion frame, with the number of values each takes.
DEEPMIMIC_JOINTS = (
    ("chest", 4),
    ("neck", 4),
    ("right_hip", 4),
    ("right_knee", 1),
    ("right_ankle", 4),
    ("right_shoulder", 4),
    ("right_elbow", 1),
    ("left_hip", 4),
    ("left_knee", 1),
    ("left_ankle", 4),
    ("left_shoulder", 4),
    ("left_elbow", 1),
)
DEEPMIMIC_FRAME = 1 + 3 + 4 + sum(n for _, n in DEEPMIMIC_JOINTS)



@dataclasses.dataclass(frozen=True)
class Termination:
    """How an episode of a clip fails (DeepMimic's early termination)."""

    fall_contacts: tuple[str, ...] | None = None
    """Bodies whose contact with the ground is a fall; ``()``: none (contact never ends the episode); ``None``: the
    bodies the character flags with ``fall_contact`` (the humanoid's: every body but the feet)."""
    root_rot_fail: bool = True
    """Fall when the root's rotation is more than 90 degrees from the reference root's (DeepMimic's
    ``enable_root_rot_fail``)."""


_HANDS = ("right_wrist", "left_wrist")
_FEET = ("right_ankle", "left_ankle")
_ALL_BODIES = ("root", "chest", "neck", "right_shoulder", "right_elbow", "right_wrist", "left_shoulder",
               "left_elbow", "left_wrist", "right_hip", "right_knee", "right_ankle", "left_hip", "left_knee",
               "left_ankle")
DEEPMIMIC_TERMINATION = {
    "crawl": Termination(fall_contacts=("root", "chest", "neck")),
    "cartwheel": Termination(fall_contacts=tuple(b for b in _ALL_BODIES if b not in _FEET + _HANDS),
                             root_rot_fail=False),
    "roll": Termination(fall_contacts=()),
    "getup_faceup": Termination(fall_contacts=()),
    "getup_facedown": Termination(fall_contacts=()),
    "backflip": Termination(root_rot_fail=False),
}
"""DeepMimic's per-skill termination settings for its humanoid3d clips, keyed by the skill (the file name without
``humanoid3d_``); a skill not listed gets :class:`Termination`'s defaults (every body but the feet, root-rotation
failure on)."""


def deepmimic_termination(name: str) -> Termination:
    """The termination settings of a DeepMimic clip by its file stem (``humanoid3d_backflip``)."""
    skill = name.removeprefix("humanoid3d_")
    return DEEPMIMIC_TERMINATION.get(skill, Termination())


class MotionError(ValueError):
    """A motion file that cannot be used; the message names the file, the field or frame, and what was expected."""


@dataclasses.dataclass
class Motion:
    """A reference clip in the qpos layout of one character."""

    qpos: np.ndarray
    """Generalized coordinates per frame (nframe, nq), float64."""
    frame_times: np.ndarray
    """Time of each frame [s] (nframe,), starting at 0."""
    loop: str
    """``"wrap"`` or ``"none"``."""
    source: str = ""
    """Where the clip came from."""
    character: str = ""
    """Model name of the character."""
    name: str = ""
    """Short name (file stem)."""
    qvel: np.ndarray | None = None
    """Reference velocities per frame (nframe, nv), set by :func:`load_motion`."""
    free_root: bool = False
    """Whether the model's first joint is a free joint at qpos[0:7] (the root that wrap cycles move)."""
    termination: Termination = dataclasses.field(default_factory=Termination)
    """How an episode of this clip fails."""
    _device: dict = dataclasses.field(default_factory=dict, repr=False)

    @property
    def nframe(self) -> int:
        return self.qpos.shape[0]

    @property
    def duration(self) -> float:
        """Length of the clip (one cycle, for ``wrap``) [s]."""
        return float(self.frame_times[-1])

    def cycle_transform(self) -> tuple[float, np.ndarray]:
        """The planar transform of one wrap cycle: yaw angle [rad] and translation [m] (2,), mapping the root's
        horizontal pose at the first frame to that at the last: ``p -> R(yaw) p + t``."""
        if self.loop != "wrap" or not self.free_root:
            return 0.0, np.zeros(2)
        q0, q1 = self.qpos[0, 3:7], self.qpos[-1, 3:7]
        dyaw = float(quat.heading(q1) - quat.heading(q0))
        dyaw = float(np.arctan2(np.sin(dyaw), np.cos(dyaw)))
        c, s = np.cos(dyaw), np.sin(dyaw)
        rot = np.array([[c, -s], [s, c]])
        return dyaw, self.qpos[-1, :2] - rot @ self.qpos[0, :2]

    @property
    def clips(self) -> tuple[Motion, ...]:
        """The clip as a library of one (:class:`MotionLibrary` has the same)."""
        return (self,)

    def device_arrays(self, device: str) -> dict[str, wp.array]:
        """The clip's arrays on a Warp device, as a library of one (cached; :func:`clip_arrays`)."""
        if device not in self._device:
            self._device[device] = clip_arrays(self.clips, device)
        return self._device[device]


def clip_arrays(clips: tuple[Motion, ...], device: str) -> dict[str, wp.array]:
    """The clips' frames one after another and each clip's first row, frame count, loop, free root and cycle
    transform (cos yaw, sin yaw, tx, ty), on ``device``: what kernels/reference.reference_state reads."""
    cycles = []
    for c in clips:
        dyaw, trans = c.cycle_transform()
        cycles.append((np.cos(dyaw), np.sin(dyaw), trans[0], trans[1]))
    nframe = np.array([c.nframe for c in clips], dtype=np.int32)
    return {
        "clip_adr": wp.array(np.cumsum(nframe) - nframe, dtype=int, device=device),
        "clip_nframe": wp.array(nframe, dtype=int, device=device),
        "clip_wrap": wp.array([int(c.loop == "wrap") for c in clips], dtype=int, device=device),
        "clip_free_root": wp.array([int(c.free_root) for c in clips], dtype=int, device=device),
        "clip_cycle": wp.array(np.array(cycles, dtype=np.float32), dtype=wp.vec4, device=device),
        "qpos": wp.array(np.concatenate([c.qpos for c in clips]), dtype=float, device=device),
        "qvel": wp.array(np.concatenate([c.qvel for c in clips]), dtype=float, device=device),
        "frame_times": wp.array(np.concatenate([c.frame_times for c in clips]), dtype=float, device=device),
    }


@dataclasses.dataclass
class MotionLibrary:
    """Several clips of one character that one policy imitates (``wmimic train --motion DIR``): each world follows
    one of them (:func:`wmimic.reference_state` with ``clip``)."""

    clips: tuple[Motion, ...]
    weights: tuple[float, ...] | None = None
    """Each clip's base weight in the draw (a manifest's ``weight``; None: equal)."""
    _device: dict = dataclasses.field(default_factory=dict, repr=False)

    def __post_init__(self):
        if not self.clips:
            raise MotionError("a motion library needs at least one clip")
        if self.weights is None:
            self.weights = (1.0,) * len(self.clips)
        chars = {c.character for c in self.clips}
        if len(chars) > 1:
            raise MotionError(f"a motion library's clips are for one character; these are for {sorted(chars)}: "
                              + ", ".join(f"{c.name} ({c.character})" for c in self.clips))

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.clips]

    def device_arrays(self, device: str) -> dict[str, wp.array]:
        """The library's arrays on a Warp device (cached; :func:`clip_arrays`)."""
        if device not in self._device:
            self._device[device] = clip_arrays(self.clips, device)
        return self._device[device]


def joint_pose_distance(a: np.ndarray, b: np.ndarray, m: Model) -> np.ndarray:
    """Squared pose distance between every frame of qpos ``a`` (na, nq) and of ``b`` (nb, nq) over the joints but the
    free root: per ball joint its rotation angle between the two, 2 acos |q_a . q_b|, per hinge or slide the
    difference, summed as squares. Returns (na, nb)."""
    out = np.zeros((len(a), len(b)))
    for _, jtype, qadr, _ in _layout(m):
        if jtype == JNT_FREE:
            continue
        if jtype == JNT_BALL:
            dot = np.abs(a[:, qadr:qadr + 4] @ b[:, qadr:qadr + 4].T)
            out += (2.0 * np.arccos(np.clip(dot, 0.0, 1.0))) ** 2
        else:
            out += (a[:, qadr, None] - b[None, :, qadr]) ** 2
    return out


def phase_match(a: Motion, b: Motion, m: Model) -> np.ndarray:
    """For each frame of clip ``a``, the frame of clip ``b`` whose joint pose is nearest (:func:`joint_pose_distance`;
    the first of equals): where a steering policy switching from ``a`` to ``b`` picks up ``b`` (a walk's left
    stance in a run's left stance). Returns (a.nframe,) int."""
    return np.argmin(joint_pose_distance(a.qpos, b.qpos, m), axis=1)


def _layout(m: Model) -> list[tuple[str, int, int, int]]:
    """(name, type, qposadr, dofadr) of each joint of the model."""
    h = m.host
    return [(m.jnt_names[j], int(h["jnt_type"][j]), int(h["jnt_qposadr"][j]), int(h["jnt_dofadr"][j]))
            for j in range(m.njnt)]


def _check_quats(qpos: np.ndarray, m: Model, where: str, tol: float):
    """Validates and renormalizes the quaternions of free and ball joints in place."""
    for name, jtype, qadr, _ in _layout(m):
        if jtype not in (JNT_FREE, JNT_BALL):
            continue
        a = qadr + 3 if jtype == JNT_FREE else qadr
        n = np.linalg.norm(qpos[:, a : a + 4], axis=1)
        bad = np.flatnonzero(~(np.abs(n - 1.0) <= tol))
        if bad.size:
            f = int(bad[0])
            raise MotionError(
                f"{where}: frame {f}, joint {name!r}: quaternion norm {n[f]:.6f}, expected 1 within {tol}"
            )
        qpos[:, a : a + 4] /= n[:, None]


def _cycle_apply(qpos: np.ndarray, dyaw: float, trans: np.ndarray, k: int) -> np.ndarray:
    """qpos frames moved by ``k`` wrap cycles (root horizontal position and heading)."""
    out = qpos.copy()
    c, s = np.cos(dyaw), np.sin(dyaw)
    rot = np.array([[c, -s], [s, c]])
    for _ in range(abs(k)):
        if k > 0:
            out[:, :2] = out[:, :2] @ rot.T + trans
        else:
            out[:, :2] = (out[:, :2] - trans) @ rot
    out[:, 3:7] = quat.mul(quat.yaw(k * dyaw), out[:, 3:7])
    return out


def differentiate_pos(m: Model, qpos0: np.ndarray, qpos1: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Velocities (n, nv) that move ``qpos0`` to ``qpos1`` (n, nq) in ``dt`` (n,), as mj_differentiatePos."""
    qvel = np.zeros((qpos0.shape[0], m.nv))
    dt = np.asarray(dt, dtype=np.float64)[:, None]
    for _, jtype, qadr, dadr in _layout(m):
        if jtype == JNT_FREE:
            qvel[:, dadr : dadr + 3] = (qpos1[:, qadr : qadr + 3] - qpos0[:, qadr : qadr + 3]) / dt
            dq = quat.mul(quat.conj(qpos0[:, qadr + 3 : qadr + 7]), qpos1[:, qadr + 3 : qadr + 7])
            qvel[:, dadr + 3 : dadr + 6] = quat.log(dq) / dt
        elif jtype == JNT_BALL:
            dq = quat.mul(quat.conj(qpos0[:, qadr : qadr + 4]), qpos1[:, qadr : qadr + 4])
            qvel[:, dadr : dadr + 3] = quat.log(dq) / dt
        else:
            qvel[:, dadr] = (qpos1[:, qadr] - qpos0[:, qadr]) / dt[:, 0]
    return qvel


def frame_velocities(motion: Motion, m: Model) -> np.ndarray:
    """Reference qvel per frame by central differences (one-sided at the ends of a ``none`` clip)."""
    q = motion.qpos
    t = motion.frame_times
    n = motion.nframe
    if n == 1:
        return np.zeros((1, m.nv))
    if motion.loop == "wrap":
        dyaw, trans = motion.cycle_transform()
        prev = _cycle_apply(q[-2:-1], dyaw, trans, -1)
        nxt = _cycle_apply(q[1:2], dyaw, trans, 1)
        qs = np.concatenate([prev, q, nxt])
        ts = np.concatenate([[t[-2] - t[-1]], t, [t[-1] + t[1]]])
    else:
        qs = np.concatenate([q[:1], q, q[-1:]])
        ts = np.concatenate([[t[0]], t, [t[-1]]])
    return differentiate_pos(m, qs[:-2], qs[2:], ts[2:] - ts[:-2])


def _finish(motion: Motion, m: Model, where: str, quat_tol: float = QUAT_TOL) -> Motion:
    if motion.loop not in LOOP_MODES:
        raise MotionError(f"{where}: field 'loop' is {motion.loop!r}, expected one of {LOOP_MODES}")
    if motion.nframe == 0:
        raise MotionError(f"{where}: the clip has no frames")
    if motion.qpos.ndim != 2:
        raise MotionError(f"{where}: field 'qpos' has shape {motion.qpos.shape}, expected (nframe, {m.nq})")
    if motion.character and m.model_name and motion.character != m.model_name:
        raise MotionError(f"{where}: the clip was made for character {motion.character!r}; this model is "
                          f"{m.model_name!r} (retarget the source onto it: wmimic retarget --model)")
    if motion.qpos.shape[1] != m.nq:
        made_for = f"character {motion.character!r}" if motion.character else "another character"
        raise MotionError(
            f"{where}: the clip was made for {made_for}, with {motion.qpos.shape[1]} joint coordinates (nq) per "
            f"frame; this model has {m.nq} in {m.njnt} joints")
    if not np.all(np.isfinite(motion.qpos)):
        f = int(np.flatnonzero(~np.all(np.isfinite(motion.qpos), axis=1))[0])
        raise MotionError(f"{where}: frame {f}: qpos is not finite")
    t = motion.frame_times
    if t.shape != (motion.nframe,) or t[0] != 0.0:
        raise MotionError(f"{where}: field 'frame_times' must have one time per frame starting at 0")
    steps = np.diff(t)
    if np.any(steps <= 0):
        f = int(np.flatnonzero(steps <= 0)[0])
        raise MotionError(f"{where}: frame {f}: duration {steps[f]} s, expected a positive frame duration")
    _check_quats(motion.qpos, m, where, quat_tol)
    layout = _layout(m)
    motion.free_root = bool(layout) and layout[0][1] == JNT_FREE and layout[0][2] == 0
    motion.qvel = frame_velocities(motion, m)
    return motion


def _deepmimic_to_qpos(frames: np.ndarray, m: Model, where: str) -> np.ndarray:
    """DeepMimic frames (nframe, 44) to qpos (nframe, nq) of a model with DeepMimic's joint names."""
    layout = {name: (jtype, qadr) for name, jtype, qadr, _ in _layout(m)}
    if "root" not in layout or layout["root"][0] != JNT_FREE:
        raise MotionError(f"{where}: the model has no free joint named 'root' to receive a DeepMimic motion")
    qpos = np.tile(m.host["qpos0"], (frames.shape[0], 1))
    pos = frames[:, 1:4]
    qpos[:, 0:3] = np.stack([pos[:, 0], -pos[:, 2], pos[:, 1]], axis=1)
    col = 4
    for name, n in (("root", 4),) + DEEPMIMIC_JOINTS:
        if name not in layout:
            raise MotionError(f"{where}: the model has no joint {name!r} for DeepMimic's frame layout")
        jtype, qadr = layout[name]
        values = frames[:, col : col + n]
        if n == 4:
            adr = qadr + 3 if jtype == JNT_FREE else qadr
            qpos[:, adr : adr + 4] = np.stack([values[:, 0], values[:, 1], -values[:, 3], values[:, 2]], axis=1)
        else:
            qpos[:, qadr] = values[:, 0]
        col += n
    return qpos


def load_deepmimic(path: str | os.PathLike, m: Model) -> Motion:
    """Loads a DeepMimic motion file (JSON with ``Loop`` and ``Frames``) into the qpos layout of ``m``.

    Each DeepMimic frame is: duration [s], root position (3), root rotation (w, x, y, z), then each joint's
    rotation in the skeleton's order (a w, x, y, z quaternion for spherical joints, an angle for revolute ones).
    Positions and rotations are mapped from DeepMimic's y-up frame to wmimic's z-up frame.
    """
    where = os.fspath(path)
    try:
        with open(where) as f:
            doc = json.load(f)
    except json.JSONDecodeError as e:
        raise MotionError(f"{where}: not a JSON DeepMimic motion file: {e}") from e
    if not isinstance(doc, dict) or "Frames" not in doc or "Loop" not in doc:
        raise MotionError(f"{where}: expected a JSON object with fields 'Loop' and 'Frames'")
    frames = doc["Frames"]
    if not isinstance(frames, list) or not frames:
        raise MotionError(f"{where}: field 'Frames' is empty, expected a list of frames")
    for i, fr in enumerate(frames):
        if not isinstance(fr, list) or len(fr) != DEEPMIMIC_FRAME:
            got = len(fr) if isinstance(fr, list) else type(fr).__name__
            raise MotionError(f"{where}: frame {i} has {got} values, expected {DEEPMIMIC_FRAME}")
    try:
        arr = np.asarray(frames, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise MotionError(f"{where}: field 'Frames' holds non-numbers: {e}") from e
    loop = doc["Loop"]
    if loop not in LOOP_MODES:
        raise MotionError(f"{where}: field 'Loop' is {loop!r}, expected one of {LOOP_MODES}")
    durations = arr[:-1, 0]
    if np.any(durations <= 0):
        f = int(np.flatnonzero(durations <= 0)[0])
        raise MotionError(f"{where}: frame {f}: duration {durations[f]} s, expected a positive frame duration")
    motion = Motion(
        qpos=_deepmimic_to_qpos(arr, m, where),
        frame_times=np.concatenate([[0.0], np.cumsum(durations)]),
        loop=loop,
        source=f"DeepMimic motion {os.path.basename(where)}",
        character="humanoid",
        name=os.path.splitext(os.path.basename(where))[0],
    )
    motion.termination = deepmimic_termination(motion.name)
    return _finish(motion, m, where, DEEPMIMIC_QUAT_TOL)


def _npz_field(doc, key: str, where: str):
    if key not in doc:
        raise MotionError(f"{where}: missing field {key!r} of the {FORMAT} format")
    return doc[key]


def load_npz(path: str | os.PathLike, m: Model) -> Motion:
    """Loads a clip in the wmimic format (see the module docstring)."""
    where = os.fspath(path)
    with open(where, "rb") as f:
        magic = f.read(4)
    if magic != b"PK\x03\x04":  # every .npz is a zip archive
        raise MotionError(f"{where}: not a wmimic clip: a {FORMAT} .npz file is a zip archive, and this file does "
                          f"not start like one (first bytes {magic!r})")
    try:
        doc = np.load(where, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise MotionError(f"{where}: not a readable {FORMAT} .npz file: {e}") from e
    with doc:
        fmt = str(_npz_field(doc, "format", where))
        if fmt != FORMAT:
            raise MotionError(f"{where}: field 'format' is {fmt!r}, expected {FORMAT!r}")
        version = int(_npz_field(doc, "version", where))
        if version != VERSION:
            raise MotionError(f"{where}: field 'version' is {version}, this wmimic reads version {VERSION}")
        motion = Motion(
            qpos=np.array(_npz_field(doc, "qpos", where), dtype=np.float64),
            frame_times=np.array(_npz_field(doc, "frame_times", where), dtype=np.float64),
            loop=str(_npz_field(doc, "loop", where)),
            source=str(_npz_field(doc, "source", where)),
            character=str(_npz_field(doc, "character", where)),
            name=os.path.splitext(os.path.basename(where))[0],
        )
        contacts = None
        if "fall_contacts" in doc:
            text = str(doc["fall_contacts"])
            contacts = tuple(b for b in text.split(",") if b)
        rot_fail = bool(doc["root_rot_fail"]) if "root_rot_fail" in doc else True
        motion.termination = Termination(fall_contacts=contacts, root_rot_fail=rot_fail)
    unknown = [b for b in motion.termination.fall_contacts or () if b not in m.body_names]
    if unknown:
        raise MotionError(f"{where}: field 'fall_contacts' names {unknown}, which are not bodies of the character "
                          f"(it has {m.body_names[1:]})")
    return _finish(motion, m, where)


def shipped_motions() -> list[str]:
    """Names of the clips shipped in ``motions/``."""
    return sorted(p.name[:-4] for p in importlib.resources.files("wmimic.motions").iterdir()
                  if p.name.endswith(".npz"))


def default_motion(character: str) -> str:
    """The shipped clip a character trains on when none is given: ``walk`` for the humanoid, else the first
    shipped clip made for the character (its ``character`` field)."""
    if character == "humanoid":
        return "walk"
    for name in shipped_motions():
        with np.load(motion_path(name), allow_pickle=False) as doc:
            if "character" in doc and str(doc["character"]) == character:
                return name
    raise FileNotFoundError(f"no shipped clip is made for the character {character!r}; give one with --motion "
                            "(wmimic retarget makes one from a BVH file)")


def motion_path(path_or_name: str | os.PathLike) -> str:
    """Resolves a shipped clip name (``walk``) or a path to a file path."""
    s = os.fspath(path_or_name)
    if os.path.exists(s) or os.sep in s or s.endswith((".npz", ".txt", ".json")):
        if not os.path.isfile(s):
            raise FileNotFoundError(f"{s}: no such motion file")
        return s
    shipped = shipped_motions()
    if s not in shipped:
        raise FileNotFoundError(f"unknown motion {s!r}: not a file, and the shipped clips are {shipped}")
    return str(importlib.resources.files("wmimic.motions") / f"{s}.npz")


def clip_hashes(clips: Motion | MotionLibrary) -> list[list[str]]:
    """[name, sha256 of its frames, times, loop and termination] per clip: what a checkpoint records of the clips
    it learned, so that resuming on other frames (or terminations) under the same names is refused."""
    out = []
    for c in clips.clips:
        h = hashlib.sha256()
        for a in (np.ascontiguousarray(c.qpos, dtype=np.float64), np.ascontiguousarray(c.frame_times, np.float64)):
            h.update(a.tobytes())
        h.update(c.loop.encode())
        h.update(repr(c.termination).encode())
        out.append([c.name, h.hexdigest()])
    return out


def read_manifest(path: str) -> list[tuple[str, float, dict]]:
    """A library's manifest, a TOML file of ``[[clip]]`` tables, each with ``file`` (a clip file, relative to the
    manifest's folder, or a shipped name) and optionally ``weight`` (its base weight in the draw, positive; 1) and
    the clip's termination overrides ``fall_contacts`` (body names; [] for none) and ``root_rot_fail`` (true or
    false)::

        [[clip]]
        file = "walk.npz"
        [[clip]]
        file = "humanoid3d_run"
        weight = 2.0
        root_rot_fail = false

    Returns (file, weight, overrides) per clip, overrides a dict of :class:`Termination`'s fields. Raises
    MotionError naming the file, the clip and the field."""
    import tomllib

    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such manifest file") from None
    except tomllib.TOMLDecodeError as e:
        raise MotionError(f"{path}: not a TOML manifest: {e}") from None
    entries = doc.get("clip")
    if not isinstance(entries, list) or not entries:
        raise MotionError(f"{path}: expected [[clip]] tables, each with a 'file' (and optionally a 'weight')")
    unknown = sorted(set(doc) - {"clip"})
    if unknown:
        raise MotionError(f"{path}: unknown keys {unknown}; a manifest has [[clip]] tables only")
    out = []
    for i, entry in enumerate(entries):
        where = f"{path}: clip {i + 1}"
        extra = sorted(set(entry) - {"file", "weight", "fall_contacts", "root_rot_fail"})
        if extra:
            raise MotionError(f"{where}: unknown fields {extra}; expected 'file', 'weight', 'fall_contacts' and "
                              f"'root_rot_fail'")
        if not isinstance(entry.get("file"), str):
            raise MotionError(f"{where}: field 'file' is missing or not a string")
        weight = entry.get("weight", 1.0)
        if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight > 0 or weight == float("inf"):
            raise MotionError(f"{where}: field 'weight' is {weight!r}, expected a positive finite number")
        overrides = {}
        if "fall_contacts" in entry:
            fc = entry["fall_contacts"]
            if not isinstance(fc, list) or not all(isinstance(b, str) for b in fc):
                raise MotionError(f"{where}: field 'fall_contacts' is {fc!r}, expected a list of body names")
            overrides["fall_contacts"] = tuple(fc)
        if "root_rot_fail" in entry:
            if not isinstance(entry["root_rot_fail"], bool):
                raise MotionError(f"{where}: field 'root_rot_fail' is {entry['root_rot_fail']!r}, expected true or "
                                  f"false")
            overrides["root_rot_fail"] = entry["root_rot_fail"]
        file = entry["file"]
        local = os.path.join(os.path.dirname(os.path.abspath(path)), file)
        out.append((local if os.path.exists(local) else file, float(weight), overrides))
    return out


def clip_files(spec: str) -> list[str]:
    """The clips of ``spec``: a folder (its ``.npz``, ``.txt`` and ``.json`` clips, sorted by name), a ``.toml``
    manifest (:func:`read_manifest`) or one or more clip files or shipped names separated by commas.

    Raises:
      FileNotFoundError: a folder with no clips in it.
    """
    if spec.endswith(".toml"):
        return [f for f, _, _ in read_manifest(spec)]
    if os.path.isdir(spec):
        clips = sorted(str(p) for p in pathlib.Path(spec).iterdir()
                       if p.suffix in (".npz", ".txt", ".json") and not p.name.endswith(".retarget.json"))
        if not clips:
            raise FileNotFoundError(f"{spec}: no clips (.npz, .txt, .json) in the folder")
        return clips
    return [c.strip() for c in spec.split(",") if c.strip()]


def load_clips(spec: str, m: Model) -> Motion | MotionLibrary:
    """One clip (a shipped name or a file: :func:`load_motion`), or a library of several (a folder, a ``.toml``
    manifest with per-clip weights, or names and files separated by commas: :func:`clip_files`) of the model
    ``m``."""
    spec = os.fspath(spec)
    if spec.endswith(".toml"):
        entries = read_manifest(spec)
        clips = []
        for f, _, overrides in entries:
            motion = load_motion(f, m)
            if overrides:
                unknown = [b for b in overrides.get("fall_contacts", ()) if b not in m.body_names[1:]]
                if unknown:
                    raise MotionError(f"{spec}: clip {os.path.basename(f)}: field 'fall_contacts' names {unknown}, "
                                      f"which are not bodies of the character")
                motion = dataclasses.replace(motion, termination=dataclasses.replace(motion.termination, **overrides),
                                             _device={})
            clips.append(motion)
        return MotionLibrary(tuple(clips), tuple(w for _, w, _ in entries))
    files = clip_files(spec)
    if len(files) == 1 and not os.path.isdir(spec):
        return load_motion(files[0], m)
    return MotionLibrary(tuple(load_motion(f, m) for f in files))


def load_motion(path_or_name: str | os.PathLike, m: Model) -> Motion:
    """Loads a clip for the model ``m``: a shipped clip by name, a wmimic ``.npz``, or a DeepMimic ``.txt``/``.json``.

    Returns:
      the :class:`Motion` with ``qpos`` (nframe, nq), ``frame_times``, ``loop`` and per-frame ``qvel``.

    Raises:
      MotionError: for a malformed file, naming the file, the frame or field and what was expected.
      FileNotFoundError: for a missing file or an unknown clip name.
    """
    path = motion_path(path_or_name)
    if path.endswith(".npz"):
        return load_npz(path, m)
    return load_deepmimic(path, m)


def save_motion(motion: Motion, path: str | os.PathLike):
    """Writes ``motion`` in the wmimic format, atomically (a temporary file renamed into place)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(suffix=".npz", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(
                f,
                format=np.array(FORMAT),
                version=np.array(VERSION),
                qpos=np.asarray(motion.qpos, dtype=np.float64),
                frame_times=np.asarray(motion.frame_times, dtype=np.float64),
                loop=np.array(motion.loop),
                source=np.array(motion.source),
                character=np.array(motion.character),
                root_rot_fail=np.array(bool(motion.termination.root_rot_fail)),
                **({} if motion.termination.fall_contacts is None
                   else {"fall_contacts": np.array(",".join(motion.termination.fall_contacts))}),
            )
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; a clip is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def loop_mismatch(mjm: mujoco.MjModel, qpos: np.ndarray) -> float:
    """The largest joint rotation [rad] between the first and last frame (hinges, ball joints; the root's tilt):
    how far a ``wrap`` clip jumps where it closes."""
    worst = 0.0
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == JNT_FREE:
            # The root's heading may change over a cycle; compare its tilt (the rotated +z axis).
            z0, z1 = (quat.rotate(qpos[f, 3:7], np.array([0.0, 0, 1])) for f in (0, -1))
            worst = max(worst, float(np.arccos(np.clip(z0 @ z1, -1, 1))))
        elif jtype == JNT_BALL:
            dq = quat.mul(quat.conj(qpos[0, adr : adr + 4]), qpos[-1, adr : adr + 4])
            worst = max(worst, float(np.linalg.norm(quat.log(dq))))
        elif jtype == JNT_HINGE:
            worst = max(worst, abs(float(qpos[-1, adr] - qpos[0, adr])))
    return worst


def best_cycle(mjm: mujoco.MjModel, qpos: np.ndarray, fps: float, min_seconds: float = 0.6) -> tuple[int, int, float]:
    """The segment of a clip that closes best as a loop: frames ``(first, last)``, at least ``min_seconds`` apart,
    whose poses differ least (mean joint rotation [rad] plus the root's height difference [m]); among segments
    within 20 % of the best score the longest is taken.

    Returns:
      first, last and the segment's :func:`loop_mismatch`.
    """
    n = qpos.shape[0]
    gap = int(np.ceil(min_seconds * fps))
    if n <= gap:
        raise MotionError(f"the clip has {n} frames at {fps:g} fps; a cycle needs more than {min_seconds:g} s")
    angles = []
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == JNT_BALL:
            angles.append(("ball", adr))
        elif jtype == JNT_HINGE:
            angles.append(("hinge", adr))
    score = np.full((n, n), np.inf)
    for i in range(n - gap):
        js = np.arange(i + gap, n)
        diff = np.abs(qpos[js, 2] - qpos[i, 2])
        for kind, adr in angles:
            if kind == "ball":
                dq = quat.mul(quat.conj(qpos[i, adr : adr + 4])[None], qpos[js, adr : adr + 4])
                diff = diff + np.linalg.norm(quat.log(dq), axis=-1) / len(angles)
            else:
                diff = diff + np.abs(qpos[js, adr] - qpos[i, adr]) / len(angles)
        score[i, js] = diff
    best = score.min()
    ok = np.argwhere(score <= 1.2 * best)
    first, last = max(ok, key=lambda ij: ij[1] - ij[0])
    return int(first), int(last), loop_mismatch(mjm, qpos[[first, last]])

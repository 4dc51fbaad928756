"""Retargeting BVH motion capture onto an MJCF character (``wmimic retarget``).

Joint map format, version 1 (JSON; ``maps/cmu.json`` and ``maps/mixamo.json`` are shipped, ``--map`` takes their
names or a path):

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
================ =========================================================================================

Method:

1. **Rest alignment.** The character is posed as the source's rest pose: each mapped body's frame is its zero-pose
   frame turned by the smallest rotation that takes ``char_aim`` onto the source's ``aim`` direction (both
   directions, ``aim`` exactly, with ``side``). This gives, per body, the constant rotation ``C`` from the source
   joint's rest frame to the character body's rest frame.
2. **Rotations.** At each frame a body's target global rotation is the source joint's global rotation times
   ``C``. Going down the tree from the achieved parent pose, a ball joint takes the local rotation that reaches it
   (clamped to its cone limit), a hinge the angle about its axis that best points the body's segment along the
   target segment (the projection of the target onto the plane of the hinge), clamped to its range.
3. **Root.** The root follows the scaled ``root_point``; source positions are scaled by the leg-length ratio. The
   clip is turned and moved so that the root starts at the origin facing +x, and lifted so that the lowest point
   of any geom over the clip is on the floor.
4. **Resampling** to the clip rate (positions linearly, rotations by slerp), over ``[start, end]``.
5. **Refinement** (optional, on by default): the joint angles of every frame are adjusted by gradient descent
   (Adam) through wmimic's forward kinematics under ``wp.Tape``, so that the keypoints meet the scaled source
   joints, with penalties on floor penetration and joint limits and a pull towards the direct solution and
   towards smoothness in time. All frames are worlds of one batch; it runs on the GPU when present.

:func:`report` measures the result: keypoint error against the scaled source (mean and max, per keypoint), foot
skating (horizontal foot speed while the foot is within 2 cm of the floor), the lowest point, joint-limit
violations and the clip's root speed against the scaled source's.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import os

import mujoco
import numpy as np

from wmimic import quat
from wmimic.bvh import BVH, _units, write_bvh
from wmimic.io import lowest_point, model_name
from wmimic.motion import Motion

MAP_FORMAT = "wmimic.jointmap"
MAP_VERSION = 1
REST_MODES = ("offsets", "first_frame")
REFINE_FLOOR_QUANTILE = 0.2
"""Before the refinement the clip stands so that this fraction of its frames reach below the floor (the rigid feet
of the character dip where the source's toes bend); the refinement's floor penalty lifts them."""
CONTACT_HEIGHT = 0.02
"""A foot lower than this above the floor [m] is in contact, for the skating measure."""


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
    """A joint map (see the module docstring)."""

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
    return sorted(p.name[:-5] for p in importlib.resources.files("wmimic.maps").iterdir() if p.name.endswith(".json"))


def _axis(text, where: str, key: str) -> np.ndarray:
    if not (isinstance(text, str) and len(text) == 2 and text[0] in "+-" and text[1] in "xyz"):
        raise RetargetError(f"{where}: field {key!r} is {text!r}, expected an axis such as '+y' or '-z'")
    v = np.zeros(3)
    v["xyz".index(text[1])] = 1.0 if text[0] == "+" else -1.0
    return v


def load_joint_map(name_or_path: str) -> JointMap:
    """Reads a joint map: a shipped one by name (``cmu``, ``mixamo``) or a JSON file."""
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
        units = _units(field("units"))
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


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation matrix taking the direction ``a`` onto ``b``."""
    a, b = _unit(a), _unit(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        return quat.to_matrix(quat.exp(np.pi * _unit(perp)))
    return quat.to_matrix(quat.exp(axis / s * np.arctan2(s, c)))


def _triad(aim: np.ndarray, side: np.ndarray) -> np.ndarray:
    """An orthonormal frame (columns) with its first axis along ``aim`` and ``side`` in its first two axes."""
    x = _unit(aim)
    z = _unit(np.cross(x, side))
    return np.stack([x, np.cross(z, x), z], axis=-1)


class _Character:
    """What retargeting needs of an MJCF character: its tree, joints and zero-pose frames."""

    def __init__(self, mjm: mujoco.MjModel):
        self.mjm = mjm
        self.model = model_name(mjm)
        model = self.model or "unnamed"
        self.names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(mjm.nbody)]
        d = mujoco.MjData(mjm)
        mujoco.mj_kinematics(mjm, d)
        self.xpos0 = d.xpos.copy()
        self.xmat0 = d.xmat.reshape(-1, 3, 3).copy()
        self.body_rot = quat.to_matrix(np.asarray(mjm.body_quat))
        free = [j for j in range(mjm.njnt) if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        if len(free) != 1 or mjm.jnt_qposadr[free[0]] != 0:
            raise RetargetError(f"character {model!r}: needs one free joint at qpos[0:7] (its root) to retarget onto")
        self.root = int(mjm.jnt_bodyid[free[0]])
        hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
        for b in range(1, mjm.nbody):
            types = [int(mjm.jnt_type[j]) for j in range(mjm.body_jntadr[b], mjm.body_jntadr[b] + mjm.body_jntnum[b])]
            if len(types) > 1 and any(t != hinge for t in types):
                raise RetargetError(f"character {model!r}: body {self.names[b]!r} has {len(types)} joints that are not "
                                    f"all hinges; retargeting takes one free, ball or hinge joint per body, or hinges")
            if types == [int(mujoco.mjtJoint.mjJNT_SLIDE)]:
                raise RetargetError(f"character {model!r}: body {self.names[b]!r}: slide joints are not retargeted")

    def body(self, name: str, where: str) -> int:
        if name not in self.names:
            raise RetargetError(f"{where}: {name!r} is not a body of the character (it has {self.names[1:]})")
        return self.names.index(name)

    def direction(self, b: int, spec, where: str) -> np.ndarray:
        """A direction on body ``b`` in its own frame: to a body, between two bodies, or a vector."""
        if isinstance(spec, str):
            spec = [self.names[b], spec]
        if len(spec) == 2 and all(isinstance(s, str) for s in spec):
            p0, p1 = (self.xpos0[self.body(s, where)] for s in spec)
            v = self.xmat0[b].T @ (p1 - p0)
        else:
            v = np.asarray(spec, dtype=np.float64)
        if v.shape != (3,) or np.linalg.norm(v) < 1e-9:
            raise RetargetError(f"{where}: {spec!r} is not a direction (a body, two bodies or a nonzero 3-vector)")
        return _unit(v)


def _chain_length(parents_of, start: int, end: int, length_of, where: str) -> float:
    total, j = 0.0, end
    while j != start:
        if j < 0:
            raise RetargetError(f"{where}: the leg's end is not below its start in the tree")
        total += length_of(j)
        j = parents_of(j)
    return total


def _source_joint(bvh: BVH, name: str, where: str) -> int:
    try:
        return bvh.index(name)
    except KeyError:
        raise RetargetError(f"{where}: the source {bvh.path} has no joint {name!r} (it has "
                            f"{', '.join(bvh.names)})") from None


@dataclasses.dataclass
class Retargeted:
    """The result of :func:`retarget`: the clip, the scaled source keypoint targets and what was done."""

    motion: Motion
    targets: np.ndarray
    """Scaled source positions of the map's keypoints per clip frame [m] (nframe, nkeypoint, 3)."""
    keypoints: tuple[Keypoint, ...]
    legs: tuple
    """The map's legs (source and character chains)."""
    source_root_speed: float
    """The scaled source's mean horizontal root speed over the clip [m/s]."""
    scale: float
    """Leg-length ratio, character over source."""
    floor_tilt: float = 0.0
    """The slope of the source's floor that was taken out [rad]."""
    refine_loss: tuple[float, float] | None = None
    """The refinement's objective before and after, when it ran."""


def retarget(bvh: BVH, mjm: mujoco.MjModel, jmap: JointMap, start: float = 0.0, end: float | None = None,
             fps: float = 30.0, loop: bool = False, refine: bool = True, iterations: int = 300,
             level: bool = True, device: str | None = None) -> Retargeted:
    """Retargets ``bvh`` (read with the map's units) onto the character ``mjm`` (see the module docstring).

    Args:
      start, end: the time range [s] of the source, counted after the map's ``skip_frames``.
      fps: the clip's frame rate.
      loop: mark the clip ``wrap`` (the caller picks a range that closes a cycle; :func:`loop_mismatch`).
      refine: run the gradient refinement through wmimic's kinematics.
      level: take out the slope of the source's floor (:func:`_level`).
    """
    where = jmap.path
    ch = _Character(mjm)
    A = source_axes(jmap)
    skip = jmap.skip_frames
    if bvh.nframe - skip < 2:
        raise RetargetError(f"{bvh.path}: {bvh.nframe} frames, of which the map skips {skip}; need 2 or more")
    duration = (bvh.nframe - skip - 1) * bvh.frame_time
    end = duration if end is None else min(end, duration)
    if not 0 <= start < end:
        raise RetargetError(f"{bvh.path}: time range [{start}, {end}] s is empty; the motion lasts {duration:.3f} s")
    first = skip + int(np.floor(start / bvh.frame_time + 1e-9))
    last = skip + int(np.ceil(end / bvh.frame_time - 1e-9))
    frames = bvh.values[first : last + 1]
    src_t = (np.arange(first, last + 1) - skip) * bvh.frame_time
    pos, rot = bvh.forward_kinematics(frames)
    rest_values = np.zeros((1, bvh.values.shape[1])) if jmap.rest == "offsets" else bvh.values[:1]
    rpos, rrot = bvh.forward_kinematics(rest_values)
    pos, rpos = pos @ A.T, rpos[0] @ A.T  # positions in the character's axes
    rot, rrot = A @ rot @ A.T, A @ rrot[0] @ A.T  # global frames, expressed in the character's axes
    nsrc = frames.shape[0]

    def src(name):
        return _source_joint(bvh, name, where)

    # Leg-length ratio.
    ratios = []
    for (s0, s1), (c0, c1) in jmap.legs:
        src_len = _chain_length(lambda j: int(bvh.parents[j]), src(s0), src(s1),
                                lambda j: float(np.linalg.norm(bvh.offsets[j])), where)
        char_len = _chain_length(lambda b: int(mjm.body_parentid[b]), ch.body(c0, where), ch.body(c1, where),
                                 lambda b: float(np.linalg.norm(mjm.body_pos[b])), where)
        ratios.append(char_len / src_len)
    if not ratios:
        raise RetargetError(f"{where}: field 'legs' is empty; the scale comes from the legs")
    k = float(np.mean(ratios))

    # 1. Rest alignment: per mapped body, C = R_src_rest^T R_char_rest.
    corr, joint_of = {}, {}
    for name, bm in jmap.bodies.items():
        b = ch.body(name, f"{where}: bodies")
        j = src(bm.joint)
        s_aim = rpos[src(bm.aim[1])] - rpos[src(bm.aim[0])]
        c_aim = ch.xmat0[b] @ ch.direction(b, bm.char_aim, f"{where}: bodies.{name}.char_aim")
        if bm.side is None:
            align = _min_rotation(c_aim, s_aim)
        else:
            s_side = rpos[src(bm.side[1])] - rpos[src(bm.side[0])]
            c_side = ch.xmat0[b] @ ch.direction(b, bm.char_side, f"{where}: bodies.{name}.char_side")
            align = _triad(s_aim, s_side) @ _triad(c_aim, c_side).T
        corr[b] = rrot[j].T @ align @ ch.xmat0[b]
        joint_of[b] = j
    if ch.root not in corr:
        raise RetargetError(f"{where}: bodies: the character's root {ch.names[ch.root]!r} must be mapped")

    # 2. Rotations down the tree.
    qpos = np.tile(np.asarray(mjm.qpos0, dtype=np.float64), (nsrc, 1))
    glob = np.zeros((mjm.nbody, nsrc, 3, 3))
    glob[0] = np.eye(3)
    for b in range(1, mjm.nbody):
        frame = glob[mjm.body_parentid[b]] @ ch.body_rot[b]
        target = rot[:, joint_of[b]] @ corr[b] if b in corr else None
        if mjm.body_jntnum[b] == 0:
            glob[b] = frame
            continue
        jid = int(mjm.body_jntadr[b])
        jtype, adr = mjm.jnt_type[jid], int(mjm.jnt_qposadr[jid])
        if mjm.body_jntnum[b] > 1:  # hinges only (checked by _Character): the angles that best make the rotation
            jids = range(jid, jid + mjm.body_jntnum[b])
            axes = np.asarray(mjm.jnt_axis[jid:jid + mjm.body_jntnum[b]], dtype=np.float64)
            local = np.broadcast_to(np.eye(3), (nsrc, 3, 3)) if target is None else \
                np.swapaxes(frame, -1, -2) @ target
            angles = _hinge_chain_angles(axes, local, [mjm.jnt_range[j] if mjm.jnt_limited[j] else None for j in jids])
            for i, j in enumerate(jids):
                qpos[:, mjm.jnt_qposadr[j]] = angles[:, i] + mjm.qpos0[mjm.jnt_qposadr[j]]
            glob[b] = frame @ _chain_rotation(axes, angles)
        elif jtype == mujoco.mjtJoint.mjJNT_FREE:
            glob[b] = target
            qpos[:, 3:7] = quat.from_matrix(target)
        elif jtype == mujoco.mjtJoint.mjJNT_BALL:
            local = np.eye(3) if target is None else np.swapaxes(frame, -1, -2) @ target
            q = _clamp_ball(quat.from_matrix(local), mjm, jid)
            qpos[:, adr : adr + 4] = q
            glob[b] = frame @ quat.to_matrix(q)
        else:  # hinge
            axis = np.asarray(mjm.jnt_axis[jid], dtype=np.float64)
            angle = np.zeros(nsrc)
            if target is not None:
                u = ch.direction(b, jmap.bodies[ch.names[b]].char_aim, where)
                want = np.einsum("nji,njk,k->ni", frame, target, u)  # the target segment in the joint's frame
                angle = _hinge_angle(axis, u, want)
                if mjm.jnt_limited[jid]:
                    angle = np.clip(angle, *mjm.jnt_range[jid])
            qpos[:, adr] = angle + mjm.qpos0[adr]
            glob[b] = frame @ quat.to_matrix(quat.exp(angle[:, None] * axis))

    # 3. Root position and the keypoint targets from the scaled source.
    root_src = np.mean([pos[:, src(n)] for n in jmap.root_point], axis=0)
    qpos[:, 0:3] = k * root_src
    targets = k * np.stack([pos[:, src(kp.joint)] for kp in jmap.keypoints], axis=1) if jmap.keypoints else \
        np.zeros((nsrc, 0, 3))
    src_root = k * root_src

    # 4. Resampling to the clip rate over [start, end].
    t_out = np.arange(int(np.floor((end - start) * fps + 0.01)) + 1) / fps  # 0.01: times given to the millisecond
    qpos, targets, src_root = _resample(mjm, src_t - start, qpos, targets, src_root, t_out)

    # Heading and start position: the root starts at the origin facing +x.
    yaw0 = float(quat.heading(qpos[0, 3:7]))
    turn = quat.yaw(-yaw0)
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    planar = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    origin = np.array([qpos[0, 0], qpos[0, 1], 0.0])
    qpos[:, 0:3] = (qpos[:, 0:3] - origin) @ planar.T
    qpos[:, 3:7] = quat.mul(turn, qpos[:, 3:7])
    targets = (targets - origin) @ planar.T
    src_root = (src_root - origin) @ planar.T

    motion = Motion(qpos=qpos, frame_times=t_out, loop="wrap" if loop else "none",
                    source=f"retargeted from {os.path.basename(bvh.path)} [{start:g}, {end:g}] s with joint map "
                           f"{os.path.basename(jmap.path)} (scale {k:.4f})",
                    character=ch.model)
    feet = [ch.body(c1, f"{where}: legs") for _, (_, c1) in jmap.legs]
    tilt = _level(mjm, motion.qpos, targets, feet) if level else 0.0
    loss = None
    if refine and jmap.keypoints:
        from wmimic.refine import refine_clip

        # Stand the clip on its typical lowest point; the refinement's floor term then lifts what goes below.
        _lift(mjm, motion.qpos, targets, quantile=REFINE_FLOOR_QUANTILE)
        loss = refine_clip(mjm, motion.qpos, targets, jmap, ch, iterations=iterations, device=device)
        _clamp_limits(mjm, motion.qpos)
    _lift(mjm, motion.qpos, targets)
    speed = float(np.mean(np.linalg.norm(np.diff(src_root[:, :2], axis=0), axis=1)) * fps)
    return Retargeted(motion=motion, targets=targets, keypoints=jmap.keypoints, legs=jmap.legs, source_root_speed=speed, scale=k,
                      floor_tilt=tilt, refine_loss=loss)


def _clamp_ball(q: np.ndarray, mjm: mujoco.MjModel, jid: int) -> np.ndarray:
    """Ball joint quaternions with their rotation angle limited to the joint's range (MuJoCo's cone)."""
    if not mjm.jnt_limited[jid]:
        return q
    v = quat.log(q)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    limit = float(mjm.jnt_range[jid][1])
    return quat.exp(np.where(angle > limit, v * (limit / np.maximum(angle, 1e-12)), v))


def _clamp_limits(mjm: mujoco.MjModel, qpos: np.ndarray):
    """Limited ball and hinge joints of every frame back into their ranges (after the refinement, whose limit
    term is a penalty)."""
    for j in range(mjm.njnt):
        adr = int(mjm.jnt_qposadr[j])
        if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
            qpos[:, adr : adr + 4] = _clamp_ball(qpos[:, adr : adr + 4], mjm, j)
        elif mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and mjm.jnt_limited[j]:
            qpos[:, adr] = np.clip(qpos[:, adr], *mjm.jnt_range[j])


def _chain_rotation(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """The rotation of hinges about ``axes`` (k, 3) applied in order (as MuJoCo applies a body's joints) by
    ``angles`` (n, k): (n, 3, 3)."""
    r = np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    for i, axis in enumerate(axes):
        r = r @ quat.to_matrix(quat.exp(angles[:, i:i + 1] * axis))
    return r


def _hinge_chain_angles(axes: np.ndarray, local: np.ndarray, ranges: list, iterations: int = 30) -> np.ndarray:
    """Angles (n, k) of hinges about ``axes`` (k, 3), applied in order, whose rotation is closest to ``local``
    (n, 3, 3): Gauss-Newton on the rotation vector of R(angles)^T local, frame by frame, each frame starting from
    the solution of the one before, within ``ranges`` (per hinge (low, high) or None). Three independent axes
    reach any rotation; fewer give the nearest in the least-squares sense."""
    n, k = local.shape[0], len(axes)
    angles = np.zeros((n, k))
    theta = np.zeros(k)
    for f in range(n):
        for _ in range(iterations):
            r = _chain_rotation(axes, theta[None])[0]
            err = quat.log(quat.from_matrix(r.T @ local[f]))
            # the angular velocity of the chain's end frame per unit angle of hinge i: later rotations carry it over
            jac = np.zeros((3, k))
            after = np.eye(3)
            for i in range(k - 1, -1, -1):
                jac[:, i] = after.T @ axes[i]
                after = quat.to_matrix(quat.exp(theta[i] * axes[i])) @ after
            step = np.linalg.lstsq(jac, err, rcond=1e-6)[0]
            theta = theta + step
            for i, rng in enumerate(ranges):
                if rng is not None:
                    theta[i] = np.clip(theta[i], *rng)
            if np.abs(step).max() < 1e-10:
                break
        angles[f] = theta
    return angles


def _hinge_angle(axis: np.ndarray, u: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Angles about ``axis`` that turn ``u`` closest to each ``want`` (n, 3): the angle between their projections
    on the plane normal to the axis."""
    axis = _unit(axis)
    u_p = u - (u @ axis) * axis
    w_p = want - (want @ axis)[:, None] * axis
    return np.arctan2(np.cross(u_p, w_p) @ axis, w_p @ u_p)


def _resample(mjm, t_src, qpos, targets, root, t_out):
    """Values at the times ``t_out`` from samples at ``t_src``: linear for positions and angles, slerp for the
    quaternions of free and ball joints."""
    i = np.clip(np.searchsorted(t_src, t_out, side="right") - 1, 0, len(t_src) - 2)
    a = np.clip((t_out - t_src[i]) / (t_src[i + 1] - t_src[i]), 0.0, 1.0)
    out = qpos[i] * (1 - a)[:, None] + qpos[i + 1] * a[:, None]
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        qa = adr + 3 if jtype == mujoco.mjtJoint.mjJNT_FREE else adr
        if jtype in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            out[:, qa : qa + 4] = quat.slerp(qpos[i, qa : qa + 4], qpos[i + 1, qa : qa + 4], a)
    lerp = a[:, None, None]
    return out, targets[i] * (1 - lerp) + targets[i + 1] * lerp, root[i] * (1 - a)[:, None] + root[i + 1] * a[:, None]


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


def character_poses(mjm: mujoco.MjModel, qpos: np.ndarray):
    """MuJoCo's forward kinematics of each frame: body positions, rotations, geom positions and rotations."""
    d = mujoco.MjData(mjm)
    n = qpos.shape[0]
    xpos, xmat = np.zeros((n, mjm.nbody, 3)), np.zeros((n, mjm.nbody, 3, 3))
    gpos, gmat = np.zeros((n, mjm.ngeom, 3)), np.zeros((n, mjm.ngeom, 3, 3))
    for f in range(n):
        d.qpos[:] = qpos[f]
        mujoco.mj_kinematics(mjm, d)
        xpos[f], xmat[f] = d.xpos, d.xmat.reshape(-1, 3, 3)
        gpos[f], gmat[f] = d.geom_xpos, d.geom_xmat.reshape(-1, 3, 3)
    return xpos, xmat, gpos, gmat


def _body_geoms(mjm: mujoco.MjModel) -> np.ndarray:
    return np.flatnonzero(np.asarray(mjm.geom_bodyid) > 0)


MAX_TILT = np.radians(5.0)
"""The steepest floor slope :func:`_level` takes out; a steeper fit is not trusted."""
MIN_TRAVEL = 1.0
"""Root travel [m] below which the floor's slope is not estimated (the footholds span too little ground)."""


def _level(mjm: mujoco.MjModel, qpos: np.ndarray, targets: np.ndarray, feet: list[int]) -> float:
    """Takes out the slope of the source's floor along the direction of travel (captures are often a degree or
    so off level, which over a few metres of walking lifts the feet by centimetres): a line fitted to the lowest
    foot point of the frames where a foot is down, against the distance travelled, and each frame moved down by
    the line's height under its root.

    Returns:
      the slope removed [rad]; 0 when the root travels less than :data:`MIN_TRAVEL` or the fit is steeper than
      :data:`MAX_TILT`.
    """
    travel = qpos[-1, :2] - qpos[0, :2]
    if np.linalg.norm(travel) < MIN_TRAVEL:
        return 0.0
    u = travel / np.linalg.norm(travel)
    _, _, gpos, gmat = character_poses(mjm, qpos)
    g = [i for i in _body_geoms(mjm) if mjm.geom_bodyid[i] in feet]
    low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], gpos[:, g], gmat[:, g])
    foot = np.argmin(low, axis=1)
    height = low[np.arange(len(low)), foot]
    design = np.column_stack([np.ones(len(height)), gpos[np.arange(len(low)), np.asarray(g)[foot], :2] @ u])
    keep = np.ones(len(height), dtype=bool)
    for _ in range(3):  # fit, then keep the frames near or below the line (a foot down), and fit again
        coef, *_ = np.linalg.lstsq(design[keep], height[keep], rcond=None)
        resid = height - design @ coef
        keep = resid <= np.quantile(resid, 0.4)
    slope = float(np.arctan(coef[1]))
    if abs(slope) > MAX_TILT:
        return 0.0
    shift = coef[1] * (qpos[:, :2] @ u)
    qpos[:, 2] -= shift
    targets[..., 2] -= shift[:, None]
    return slope


def _lift(mjm: mujoco.MjModel, qpos: np.ndarray, targets: np.ndarray, quantile: float = 0.0):
    """Moves the clip (and its targets) up or down so that the ``quantile`` of its frames' lowest geom points is on
    the floor: with 0, the lowest point over all frames, so nothing goes below the floor."""
    _, _, gpos, gmat = character_poses(mjm, qpos)
    g = _body_geoms(mjm)
    low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], gpos[:, g], gmat[:, g])
    shift = float(np.quantile(low.min(axis=1), quantile))
    qpos[:, 2] -= shift
    targets[..., 2] -= shift


def loop_mismatch(mjm: mujoco.MjModel, qpos: np.ndarray) -> float:
    """The largest joint rotation [rad] between the first and last frame (hinges, ball joints; the root's tilt):
    how far a ``wrap`` clip jumps where it closes."""
    worst = 0.0
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            # The root's heading may change over a cycle; compare its tilt (the rotated +z axis).
            z0, z1 = (quat.rotate(qpos[f, 3:7], np.array([0.0, 0, 1])) for f in (0, -1))
            worst = max(worst, float(np.arccos(np.clip(z0 @ z1, -1, 1))))
        elif jtype == mujoco.mjtJoint.mjJNT_BALL:
            dq = quat.mul(quat.conj(qpos[0, adr : adr + 4]), qpos[-1, adr : adr + 4])
            worst = max(worst, float(np.linalg.norm(quat.log(dq))))
        elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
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
        raise RetargetError(f"the clip has {n} frames at {fps:g} fps; a cycle needs more than {min_seconds:g} s")
    angles = []
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == mujoco.mjtJoint.mjJNT_BALL:
            angles.append(("ball", adr))
        elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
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


def report(result: Retargeted, mjm: mujoco.MjModel, feet: tuple[str, ...] | None = None) -> dict:
    """How faithful the clip is (see the module docstring). ``feet``: the bodies whose contact the skating
    measure follows (default: the ends of the map's legs)."""
    motion = result.motion
    ch = _Character(mjm)
    fps = 1.0 / float(np.mean(np.diff(motion.frame_times)))
    xpos, xmat, gpos, gmat = character_poses(mjm, motion.qpos)
    per = {}
    for i, kp in enumerate(result.keypoints):
        b = ch.body(kp.body, "keypoints")
        p = xpos[:, b] + np.einsum("nij,j->ni", xmat[:, b], np.asarray(kp.offset))
        err = np.linalg.norm(p - result.targets[:, i], axis=-1)
        label = kp.body if not any(kp.offset) else f"{kp.body}+({', '.join(f'{v:g}' for v in kp.offset)})"
        per[f"{label}<-{kp.joint}"] = {"mean_m": float(err.mean()), "max_m": float(err.max())}
    errs = [v["mean_m"] for v in per.values()]
    g = _body_geoms(mjm)
    gtype, gsize = np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g]
    low = lowest_point(gtype, gsize, gpos[:, g], gmat[:, g])
    if feet is None:
        feet = tuple(c1 for _, (_, c1) in result.legs)
    skating, contact_frac, within = {}, {}, {}
    for name in feet:
        b = ch.body(name, "feet")
        geoms = [i for i, gi in enumerate(g) if mjm.geom_bodyid[gi] == b]
        height = low[:, geoms].min(axis=1)
        touching = height < CONTACT_HEIGHT
        speed = np.linalg.norm(np.gradient(xpos[:, b, :2], 1.0 / fps, axis=0), axis=1)
        skating[name] = float(speed[touching].mean()) if touching.any() else 0.0
        contact_frac[name] = float(touching.mean())
        within[name] = float((height < 0.03).mean())
    violations, worst = 0, 0.0
    for j in range(mjm.njnt):
        if not mjm.jnt_limited[j]:
            continue
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == mujoco.mjtJoint.mjJNT_BALL:
            excess = np.linalg.norm(quat.log(motion.qpos[:, adr : adr + 4]), axis=-1) - mjm.jnt_range[j][1]
        elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
            lo, hi = mjm.jnt_range[j]
            excess = np.maximum(lo - motion.qpos[:, adr], motion.qpos[:, adr] - hi)
        else:
            continue
        violations += int((excess > 1e-6).sum())
        worst = max(worst, float(excess.max()))
    root_speed = float(np.mean(np.linalg.norm(np.diff(motion.qpos[:, :2], axis=0), axis=1)) * fps)
    return {
        "source": motion.source,
        "frames": motion.nframe,
        "fps": fps,
        "duration_s": motion.duration,
        "loop": motion.loop,
        "loop_mismatch_rad": loop_mismatch(mjm, motion.qpos),
        "scale": result.scale,
        "floor_tilt_deg": float(np.degrees(result.floor_tilt)),
        "keypoint_err_mean_m": float(np.mean(errs)) if errs else 0.0,
        "keypoint_err_max_m": max((v["max_m"] for v in per.values()), default=0.0),
        "keypoints": per,
        "foot_skating_m_s": skating,
        "foot_contact_frac": contact_frac,
        "foot_within_3cm_frac": within,
        "lowest_point_m": float(low.min()),
        "joint_limit_violations": violations,
        "joint_limit_max_excess_rad": worst,
        "root_speed_m_s": root_speed,
        "source_root_speed_m_s": result.source_root_speed,
        "refine_loss": list(result.refine_loss) if result.refine_loss else None,
    }

"""Retargeting BVH motion capture onto an MJCF character (``wmimic retarget``): :func:`retarget` poses the
character as the source frame by frame, through a joint map (:mod:`wmimic.jointmap`); the method is in its docstring.
:mod:`wmimic.retarget_report` measures the result."""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np

from wmimic import quat
from wmimic.bvh import BVH
from wmimic.mjcf import model_name
from wmimic.jointmap import JointMap, Keypoint, RetargetError, source_axes
from wmimic.motion import Motion, MotionError, best_cycle
from wmimic.poses import body_geoms, character_poses, foot_tracks, lowest_point
from wmimic.refine import refine_clip, stances


REFINE_FLOOR_QUANTILE = 0.2
"""Before the refinement the clip stands so that this fraction of its frames reach below the floor (the rigid feet
of the character dip where the source's toes bend); the refinement's floor penalty lifts them."""
MAX_TILT = np.radians(5.0)
"""The steepest floor slope :func:`_level` takes out; a steeper fit is not trusted."""
MIN_TRAVEL = 1.0
"""Root travel [m] below which the floor's slope is not estimated (the footholds span too little ground)."""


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


class Character:
    """What retargeting needs of an MJCF character: its tree, joints and zero-pose frames.

    Raises:
      RetargetError: for a character without one free joint at qpos[0:7], or with joints retargeting does not take.
    """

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
        """The index of the body ``name``; an error naming ``where`` when the character has none."""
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
    """The summed ``length_of`` the links from ``end`` up the tree (``parents_of``) to ``start``."""
    total, j = 0.0, end
    while j != start:
        if j < 0:
            raise RetargetError(f"{where}: the leg's end is not below its start in the tree")
        total += length_of(j)
        j = parents_of(j)
    return total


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
    unrefined_qpos: np.ndarray | None = None
    """The direct solution (steps 1 to 4, on the floor as the clip is), when the refinement ran: what the report
    compares the clip's foot skating with."""
    stance: np.ndarray | None = None
    """With the foot lock: the frames (nframe, nleg) where each of the legs' feet was held (1.0), else None."""


def retarget(bvh: BVH, mjm: mujoco.MjModel, jmap: JointMap, start: float = 0.0, end: float | None = None,
             fps: float = 30.0, loop: bool = False, refine: bool = True, iterations: int = 300,
             level: bool = True, foot_lock: bool = False, device: str | None = None) -> Retargeted:
    """Retargets ``bvh`` (read with the map's units) onto the character ``mjm``.

    Method:

    1. **Rest alignment.** The character is posed as the source's rest pose: each mapped body's frame is its
       zero-pose frame turned by the smallest rotation that takes ``char_aim`` onto the source's ``aim`` direction
       (both directions, ``aim`` exactly, with ``side``). This gives, per body, the constant rotation ``C`` from the
       source joint's rest frame to the character body's rest frame.
    2. **Rotations.** At each frame a body's target global rotation is the source joint's global rotation times
       ``C``. Going down the tree from the achieved parent pose, a ball joint takes the local rotation that reaches
       it (clamped to its cone limit), a hinge the angle about its axis that best points the body's segment along
       the target segment (the projection of the target onto the plane of the hinge), clamped to its range; a body
       with several hinges takes the angles whose rotation is closest to the target's.
    3. **Root.** The root follows the scaled ``root_point``; source positions are scaled by the leg-length ratio.
       The clip is turned and moved so that the root starts at the origin facing +x, the slope of the source's
       floor is taken out, and the clip is lifted so that the lowest point of any geom over the clip is on the floor.
    4. **Resampling** to the clip rate (positions linearly, rotations by slerp), over ``[start, end]``.
    5. **Refinement** (optional, on by default): the joint angles of every frame are adjusted by gradient descent
       (Adam) through wmimic's forward kinematics under ``wp.Tape`` (:mod:`wmimic.refine`), so that the keypoints
       meet the scaled source joints, with penalties on floor penetration and joint limits and a pull towards the
       direct solution and towards smoothness in time. With ``foot_lock``, each foot of the map's
       legs that stands in the direct solution (runs of frames near the floor and slow: :func:`wmimic.refine.stances`)
       is also pulled towards the mean position of its stance in the ground plane, which takes out foot skating.
       All frames are worlds of one batch.

    Args:
      start, end: the time range [s] of the source, counted after the map's ``skip_frames``.
      fps: the clip's frame rate.
      loop: mark the clip ``wrap`` (the caller picks a range that closes a cycle: :func:`cycle_range`).
      refine: run the gradient refinement through wmimic's kinematics.
      foot_lock: in the refinement, hold standing feet where they stand.
      level: take out the slope of the source's floor (:func:`_level`).

    Returns:
      the clip, in the character's qpos layout at ``fps``, with the scaled source's keypoints and what was done.
    """
    if foot_lock and not (refine and jmap.keypoints):
        raise RetargetError(f"{jmap.path}: the foot lock is a term of the refinement, which "
                            f"{'is off' if not refine else 'needs the map to have keypoints'}")
    ch = Character(mjm)
    src = _source(bvh, jmap, start, end)
    scale = _leg_scale(src, ch, jmap)
    qpos = _joint_angles(src, ch, jmap, *_rest_alignment(src, ch, jmap))
    # The root and the keypoint targets follow the scaled source.
    root = scale * np.mean([src.pos[:, src.joint(n)] for n in jmap.root_point], axis=0)
    qpos[:, 0:3] = root
    targets = scale * np.stack([src.pos[:, src.joint(kp.joint)] for kp in jmap.keypoints], axis=1) \
        if jmap.keypoints else np.zeros((src.nframe, 0, 3))
    t_out = np.arange(int(np.floor((src.end - src.start) * fps + 0.01)) + 1) / fps  # 0.01: times to the millisecond
    qpos, targets, root = _resample(mjm, src.times - src.start, qpos, targets, root, t_out)
    targets, root = _face_forward(qpos, targets, root)
    feet = [ch.body(c1, f"{jmap.path}: legs") for _, (_, c1) in jmap.legs]
    tilt = _level(mjm, qpos, targets, feet) if level else 0.0
    unrefined = loss = stance = None
    if refine and jmap.keypoints:
        unrefined = qpos.copy()
        _lift(mjm, unrefined, targets.copy())
        loss, stance = _refine(ch, qpos, targets, jmap, iterations, device, feet if foot_lock else None, fps)
    _lift(mjm, qpos, targets)
    motion = Motion(qpos=qpos, frame_times=t_out, loop="wrap" if loop else "none",
                    source=f"retargeted from {os.path.basename(bvh.path)} [{src.start:g}, {src.end:g}] s with joint "
                           f"map {os.path.basename(jmap.path)} (scale {scale:.4f})",
                    character=ch.model)
    speed = float(np.mean(np.linalg.norm(np.diff(root[:, :2], axis=0), axis=1)) * fps)
    return Retargeted(motion=motion, targets=targets, keypoints=jmap.keypoints, legs=jmap.legs,
                      source_root_speed=speed, scale=scale, floor_tilt=tilt, refine_loss=loss,
                      unrefined_qpos=unrefined, stance=stance)


def cycle_range(bvh: BVH, mjm: mujoco.MjModel, jmap: JointMap, start: float = 0.0, end: float | None = None,
                fps: float = 30.0) -> tuple[float, float, float]:
    """The segment of ``[start, end]`` whose direct retarget (no refinement) closes best as a loop
    (:func:`wmimic.motion.best_cycle`), to retarget again with ``loop=True``.

    Returns:
      the segment's start and end [s], on the time axis of ``start``, and its largest joint jump [rad].
    """
    rough = retarget(bvh, mjm, jmap, start=start, end=end, fps=fps, refine=False)
    try:
        first, last, mismatch = best_cycle(mjm, rough.motion.qpos, fps)
    except MotionError as e:
        raise RetargetError(str(e)) from None
    return start + first / fps, start + last / fps, mismatch


@dataclasses.dataclass
class _Source:
    """The source over the retargeted range, posed in the character's axes."""

    bvh: BVH
    where: str
    """The joint map's path, which errors name."""
    start: float
    """Start of the range [s], counted after the map's ``skip_frames``."""
    end: float
    """End of the range [s], within the take."""
    times: np.ndarray
    """Time of each source frame of the range [s] (nsrc,), on the axis of ``start``."""
    pos: np.ndarray
    """Global joint positions per frame [m] (nsrc, njoint, 3)."""
    rot: np.ndarray
    """Global joint rotations per frame (nsrc, njoint, 3, 3)."""
    rest_pos: np.ndarray
    """Joint positions in the rest pose [m] (njoint, 3)."""
    rest_rot: np.ndarray
    """Joint rotations in the rest pose (njoint, 3, 3)."""

    @property
    def nframe(self) -> int:
        return self.pos.shape[0]

    def joint(self, name: str) -> int:
        """The index of the source joint ``name``; an error naming the map and the file when it has none."""
        try:
            return self.bvh.index(name)
        except KeyError:
            raise RetargetError(f"{self.where}: the source {self.bvh.path} has no joint {name!r} (it has "
                                f"{', '.join(self.bvh.names)})") from None


def _source(bvh: BVH, jmap: JointMap, start: float, end: float | None) -> _Source:
    """The frames of ``bvh`` that cover ``[start, end]`` (after the map's ``skip_frames``), and its rest pose, by
    the BVH's forward kinematics turned into the character's axes (:func:`wmimic.jointmap.source_axes`)."""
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
    pos, rot = bvh.forward_kinematics(bvh.values[first : last + 1])
    rest_values = np.zeros((1, bvh.values.shape[1])) if jmap.rest == "offsets" else bvh.values[:1]
    rpos, rrot = bvh.forward_kinematics(rest_values)
    return _Source(bvh=bvh, where=jmap.path, start=start, end=end,
                   times=(np.arange(first, last + 1) - skip) * bvh.frame_time,
                   pos=pos @ A.T, rot=A @ rot @ A.T, rest_pos=rpos[0] @ A.T, rest_rot=A @ rrot[0] @ A.T)


def _leg_scale(src: _Source, ch: Character, jmap: JointMap) -> float:
    """The mean over the map's legs of the character's leg length over the source's."""
    bvh, mjm, where = src.bvh, ch.mjm, src.where
    ratios = []
    for (s0, s1), (c0, c1) in jmap.legs:
        src_len = _chain_length(lambda j: int(bvh.parents[j]), src.joint(s0), src.joint(s1),
                                lambda j: float(np.linalg.norm(bvh.offsets[j])), where)
        char_len = _chain_length(lambda b: int(mjm.body_parentid[b]), ch.body(c0, where), ch.body(c1, where),
                                 lambda b: float(np.linalg.norm(mjm.body_pos[b])), where)
        ratios.append(char_len / src_len)
    if not ratios:
        raise RetargetError(f"{where}: field 'legs' is empty; the scale comes from the legs")
    return float(np.mean(ratios))


def _rest_alignment(src: _Source, ch: Character, jmap: JointMap) -> tuple[dict[int, np.ndarray], dict[int, int]]:
    """Step 1 of the method: per mapped body ``b``, ``C = R_src_rest^T R_char_rest``.

    Returns:
      ``C`` per body index (3, 3), and the source joint that drives each body.
    """
    where, rpos = src.where, src.rest_pos
    corr, joint_of = {}, {}
    for name, bm in jmap.bodies.items():
        b = ch.body(name, f"{where}: bodies")
        j = src.joint(bm.joint)
        s_aim = rpos[src.joint(bm.aim[1])] - rpos[src.joint(bm.aim[0])]
        c_aim = ch.xmat0[b] @ ch.direction(b, bm.char_aim, f"{where}: bodies.{name}.char_aim")
        if bm.side is None:
            align = _min_rotation(c_aim, s_aim)
        else:
            s_side = rpos[src.joint(bm.side[1])] - rpos[src.joint(bm.side[0])]
            c_side = ch.xmat0[b] @ ch.direction(b, bm.char_side, f"{where}: bodies.{name}.char_side")
            align = _triad(s_aim, s_side) @ _triad(c_aim, c_side).T
        corr[b] = src.rest_rot[j].T @ align @ ch.xmat0[b]
        joint_of[b] = j
    if ch.root not in corr:
        raise RetargetError(f"{where}: bodies: the character's root {ch.names[ch.root]!r} must be mapped")
    return corr, joint_of


def _joint_angles(src: _Source, ch: Character, jmap: JointMap, corr: dict, joint_of: dict) -> np.ndarray:
    """Step 2 of the method: the joint angles of each source frame, going down the character's tree from the
    achieved parent pose.

    Returns:
      qpos (nsrc, nq), the root's position left at ``qpos0``'s.
    """
    mjm, nsrc = ch.mjm, src.nframe
    qpos = np.tile(np.asarray(mjm.qpos0, dtype=np.float64), (nsrc, 1))
    glob = np.zeros((mjm.nbody, nsrc, 3, 3))
    glob[0] = np.eye(3)
    for b in range(1, mjm.nbody):
        frame = glob[mjm.body_parentid[b]] @ ch.body_rot[b]
        target = src.rot[:, joint_of[b]] @ corr[b] if b in corr else None
        if mjm.body_jntnum[b] == 0:
            glob[b] = frame
            continue
        jid = int(mjm.body_jntadr[b])
        jtype, adr = mjm.jnt_type[jid], int(mjm.jnt_qposadr[jid])
        if mjm.body_jntnum[b] > 1:  # hinges only (checked by Character): the angles that best make the rotation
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
                u = ch.direction(b, jmap.bodies[ch.names[b]].char_aim, src.where)
                want = np.einsum("nji,njk,k->ni", frame, target, u)  # the target segment in the joint's frame
                angle = _hinge_angle(axis, u, want)
                if mjm.jnt_limited[jid]:
                    angle = np.clip(angle, *mjm.jnt_range[jid])
            qpos[:, adr] = angle + mjm.qpos0[adr]
            glob[b] = frame @ quat.to_matrix(quat.exp(angle[:, None] * axis))
    return qpos


def _face_forward(qpos: np.ndarray, targets: np.ndarray, root: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Turns and moves the clip ``qpos`` (in place) so that its root starts at the origin facing +x.

    Returns:
      ``targets`` and the source's ``root`` path [m], turned and moved the same way.
    """
    yaw0 = float(quat.heading(qpos[0, 3:7]))
    turn = quat.yaw(-yaw0)
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    planar = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    origin = np.array([qpos[0, 0], qpos[0, 1], 0.0])
    qpos[:, 0:3] = (qpos[:, 0:3] - origin) @ planar.T
    qpos[:, 3:7] = quat.mul(turn, qpos[:, 3:7])
    return (targets - origin) @ planar.T, (root - origin) @ planar.T


def _refine(ch: Character, qpos: np.ndarray, targets: np.ndarray, jmap: JointMap, iterations: int,
            device: str | None, feet: list[int] | None = None, fps: float = 30.0):
    """Step 5 of the method, in place: the clip stood on its typical lowest point (the refinement's floor term
    then lifts what goes below), refined (the ``feet`` bodies' stances on that floor held, when given), and its
    joints put back into their limits.

    Returns:
      the refinement's objective before and after, and the stance frames held (nframe, nfeet) or None.
    """
    _lift(ch.mjm, qpos, targets, quantile=REFINE_FLOOR_QUANTILE)
    lock = None
    if feet:
        lock = (np.asarray(feet), *stances(*foot_tracks(ch.mjm, qpos, fps, feet)))
    loss = refine_clip(ch.mjm, qpos, targets, jmap, ch, iterations=iterations, device=device, lock=lock)
    _clamp_limits(ch.mjm, qpos)
    return loss, (None if lock is None else lock[1])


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
    g = [i for i in body_geoms(mjm) if mjm.geom_bodyid[i] in feet]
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
    g = body_geoms(mjm)
    low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], gpos[:, g], gmat[:, g])
    shift = float(np.quantile(low.min(axis=1), quantile))
    qpos[:, 2] -= shift
    targets[..., 2] -= shift

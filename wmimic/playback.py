"""A clip played through the batched reference state and kinematics, as ``wmimic play-motion`` reports on it and
``wmimic export-bvh`` samples it."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from wmimic.io import make_data
from wmimic.motion import Motion
from wmimic.poses import lowest_point
from wmimic.reference import reference_state
from wmimic.smooth import kinematics
from wmimic.types import Model


@dataclasses.dataclass
class Playback:
    """What :func:`play_motion` measured and recorded."""

    nframe: int
    """Frames played."""
    lowest: float
    """The lowest point of the geoms (floor planes excluded) over every frame and world [m]."""
    travelled: np.ndarray
    """Horizontal distance of the root body from its first position to its last, per world [m] (nworld,)."""
    xpos: np.ndarray | None = None
    """Body positions per frame [m] (nframe, nworld, nbody, 3), when recorded."""
    xquat: np.ndarray | None = None
    """Body quaternions per frame, w, x, y, z (nframe, nworld, nbody, 4), when recorded."""


def play_motion(mjm: mujoco.MjModel, m: Model, motion: Motion, num_envs: int, seconds: float, fps: float,
                record: bool = False) -> Playback:
    """Plays ``motion`` for ``seconds`` at ``fps`` in ``num_envs`` worlds, world ``i`` starting at ``i / num_envs`` of
    the clip's duration, through :func:`wmimic.reference_state` and :func:`wmimic.kinematics` on ``m``'s device.

    Returns:
      the frames played, the lowest geom point [m], the root's travel per world [m] and, with ``record``, the
      bodies' poses of every frame.
    """
    d = make_data(m, num_envs)
    offsets = np.arange(num_envs) * motion.duration / num_envs
    nframe = round(seconds * fps) + 1
    floor = [g for g in range(m.ngeom) if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    bodies = [g for g in range(m.ngeom) if g not in floor]
    gtype = np.asarray(mjm.geom_type)[bodies]
    gsize = np.asarray(mjm.geom_size)[bodies]
    low = np.inf
    root0 = None
    frames_pos, frames_quat = [], []
    for i in range(nframe):
        d.time.assign(offsets + i / fps)
        reference_state(m, d, motion)
        kinematics(m, d)
        z = lowest_point(gtype, gsize, d.geom_xpos.numpy()[:, bodies], d.geom_xmat.numpy()[:, bodies])
        low = min(low, float(z.min()))
        if root0 is None:
            root0 = d.xpos.numpy()[:, 1].copy()
        if record:  # copies: on Warp's CPU device numpy() is a view that the next frame overwrites
            frames_pos.append(d.xpos.numpy().copy())
            frames_quat.append(d.xquat.numpy().copy())
    travelled = np.linalg.norm((d.xpos.numpy()[:, 1] - root0)[:, :2], axis=1)
    if not record:
        return Playback(nframe=nframe, lowest=low, travelled=travelled)
    return Playback(nframe=nframe, lowest=low, travelled=travelled, xpos=np.stack(frames_pos),
                    xquat=np.stack(frames_quat))


def clip_qpos(m: Model, motion: Motion, fps: float) -> np.ndarray:
    """The clip's reference qpos at ``fps`` from its start to its end (one cycle of a ``wrap`` clip), as
    :func:`wmimic.reference_state` interpolates it.

    Returns:
      qpos per frame at times ``0, 1 / fps, ...`` (nframe, nq), float64.
    """
    times = np.arange(int(np.floor(motion.duration * fps + 1e-6)) + 1) * (1.0 / fps)
    d = make_data(m, len(times))
    d.time.assign(times)
    reference_state(m, d, motion)
    return d.qpos.numpy().astype(np.float64)

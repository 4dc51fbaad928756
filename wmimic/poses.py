"""A character's poses over a clip's frames, by MuJoCo's kinematics, and the lowest point of its geoms (the host
side of ``kernels/geom.geom_lowest``, which the retargeting refinement differentiates)."""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from wmimic.kernels import geom as _geom


def character_poses(mjm: mujoco.MjModel, qpos: np.ndarray):
    """MuJoCo's forward kinematics of each frame of ``qpos`` (nframe, nq).

    Returns:
      body positions [m] (nframe, nbody, 3), body rotation matrices (nframe, nbody, 3, 3), geom positions [m]
      (nframe, ngeom, 3) and geom rotation matrices (nframe, ngeom, 3, 3).
    """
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


def body_geoms(mjm: mujoco.MjModel) -> np.ndarray:
    """The geoms (indices) of the character's bodies: every geom but the world body's (the floor)."""
    return np.flatnonzero(np.asarray(mjm.geom_bodyid) > 0)


def lowest_point(geom_type: np.ndarray, geom_size: np.ndarray, geom_xpos: np.ndarray,
                 geom_xmat: np.ndarray) -> np.ndarray:
    """Height of the lowest point of each geom [m], as ``kernels/geom.geom_lowest`` computes it (spheres,
    capsules, boxes, cylinders, ellipsoids; other types give their centre), in float64 on Warp's CPU device.

    Args:
      geom_type, geom_size: the geoms' MuJoCo types (ngeom,) and sizes [m] (ngeom, 3).
      geom_xpos, geom_xmat: their positions [m] (..., ngeom, 3) and rotation matrices (..., ngeom, 3, 3), any
        leading axes (frames, worlds).

    Returns:
      the heights [m] (..., ngeom), float64.
    """
    lead = geom_xpos.shape[:-2]
    ngeom = len(geom_type)
    nframe = int(np.prod(lead, dtype=np.int64))
    out = wp.empty((nframe, ngeom), dtype=wp.float64, device="cpu")
    wp.launch(_geom.lowest_point, dim=(nframe, ngeom), device="cpu",
              inputs=[wp.array(np.asarray(geom_type, dtype=np.int32), dtype=int, device="cpu"),
                      wp.array(np.asarray(geom_size, dtype=np.float64), dtype=wp.vec3d, device="cpu"),
                      wp.array(np.asarray(geom_xpos, dtype=np.float64).reshape(nframe, ngeom, 3), dtype=wp.vec3d,
                               device="cpu"),
                      wp.array(np.asarray(geom_xmat, dtype=np.float64).reshape(nframe, ngeom, 3, 3),
                               dtype=wp.mat33d, device="cpu")],
              outputs=[out])
    return out.numpy().reshape(*lead, ngeom)


def foot_tracks(mjm: mujoco.MjModel, qpos: np.ndarray, fps: float, bodies, poses: tuple | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of ``qpos`` (nframe, nq) at ``fps`` and per body of ``bodies`` (indices): the lowest point of the
    body's geoms above the floor [m], the body's horizontal speed [m/s] (central differences) and its position [m].
    ``poses``: :func:`character_poses` of ``qpos`` when the caller has them.

    Returns:
      heights (nframe, nbodies), speeds (nframe, nbodies), positions (nframe, nbodies, 3).
    """
    xpos, _, gpos, gmat = character_poses(mjm, qpos) if poses is None else poses
    bodies = [int(b) for b in bodies]
    height = []
    for b in bodies:
        g = np.flatnonzero(np.asarray(mjm.geom_bodyid) == b)
        low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], gpos[:, g], gmat[:, g])
        height.append(low.min(axis=1))
    pos = xpos[:, bodies]
    speed = np.linalg.norm(np.gradient(pos[..., :2], 1.0 / fps, axis=0), axis=-1)
    return np.stack(height, axis=1), speed, pos

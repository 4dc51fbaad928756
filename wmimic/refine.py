"""The retargeting refinement: joint angles of every frame adjusted by gradient descent through wmimic's
differentiable forward kinematics (``wp.Tape``), all frames at once as the worlds of one batch."""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp
import warp.optim

from wmimic.kernels import retarget as _k

WEIGHTS = {"floor": 100.0, "limits": 10.0, "offset": 0.01, "smooth": 1.0, "foot_lock": 100.0}
"""Weights of the objective's terms beside the keypoints' own (per keypoint, from the joint map): floor
penetration [1/m^2], joint-limit excess [1/rad^2], the offsets from the direct solution and their change from one
frame to the next [1/rad^2 or 1/m^2], a standing foot's distance from its stance's anchor [1/m^2]."""
STANCE_HEIGHT = 0.05
"""A foot whose geoms come lower than this [m] above the floor ..."""
STANCE_SPEED = 1.0
"""... and that moves slower than this [m/s] horizontally stands (in the direct solution)."""
STANCE_MIN_FRAMES = 3
"""A stance is at least this many frames long; shorter ones are not locked."""


def stances(height: np.ndarray, speed: np.ndarray, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The stances of feet tracked over a clip (heights, speeds (nframe, nfoot), positions (nframe, nfoot, 3), as
    wmimic.poses.foot_tracks gives them): runs of at least STANCE_MIN_FRAMES frames lower than STANCE_HEIGHT and
    slower than STANCE_SPEED.

    Returns:
      stance (nframe, nfoot) 1.0 in a stance's frames, else 0.0; anchor (nframe, nfoot, 3): in a stance's frames the
      foot's mean position over that stance.
    """
    standing = (height < STANCE_HEIGHT) & (speed < STANCE_SPEED)
    stance = np.zeros(height.shape)
    anchor = np.zeros(pos.shape)
    for k in range(height.shape[1]):
        f = 0
        while f < height.shape[0]:
            if not standing[f, k]:
                f += 1
                continue
            e = f
            while e < height.shape[0] and standing[e, k]:
                e += 1
            if e - f >= STANCE_MIN_FRAMES:
                stance[f:e, k] = 1.0
                anchor[f:e, k] = pos[f:e, k].mean(axis=0)
            f = e
    return stance, anchor
LEARNING_RATE = 0.01
"""Adam's first step [rad or m]; it decreases linearly to a tenth over the iterations."""


def refine_clip(mjm: mujoco.MjModel, qpos: np.ndarray, targets: np.ndarray, jmap, ch, iterations: int = 300,
                device: str | None = None, lock: tuple | None = None) -> tuple[float, float]:
    """Refines ``qpos`` (nframe, nq) in place so that the map's keypoints meet ``targets`` (nframe, nkeypoint, 3);
    ``lock`` = (foot bodies (nfoot,), stance (nframe, nfoot), anchor (nframe, nfoot, 3), as :func:`stances` gives
    them) holds standing feet at their anchors.

    Returns:
      the objective before and after.
    """
    import wmimic

    m = wmimic.put_model(mjm, device=device)
    dev = m.device
    n = qpos.shape[0]
    d = wmimic.make_data(m, n, requires_grad=True)
    qpos_init = wp.array(qpos, dtype=float, device=dev)
    delta = wp.zeros((n, m.nv), dtype=float, device=dev, requires_grad=True)
    loss = wp.zeros(1, dtype=float, device=dev, requires_grad=True)
    kps = jmap.keypoints
    kp_body = wp.array([ch.body(kp.body, "keypoints") for kp in kps], dtype=int, device=dev)
    kp_offset = wp.array([kp.offset for kp in kps], dtype=wp.vec3, device=dev)
    kp_weight = wp.array([kp.weight for kp in kps], dtype=float, device=dev)
    target = wp.array(targets, dtype=wp.vec3, device=dev)
    limited = wp.array(np.asarray(mjm.jnt_limited, dtype=np.int32), dtype=int, device=dev)
    geom_size = wp.array(np.asarray(mjm.geom_size), dtype=wp.vec3, device=dev)
    opt = warp.optim.Adam([delta.flatten()], lr=LEARNING_RATE)
    if lock is not None:
        lock_body = wp.array(np.asarray(lock[0], dtype=np.int32), dtype=int, device=dev)
        stance = wp.array(np.asarray(lock[1], dtype=np.float32), dtype=float, device=dev)
        anchor = wp.array(np.asarray(lock[2], dtype=np.float32), dtype=wp.vec3, device=dev)

    def objective():
        wp.launch(_k.apply_offsets, dim=(n, m.njnt), inputs=[m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, qpos_init,
                                                               delta], outputs=[d.qpos], device=dev)
        wmimic.kinematics(m, d)
        wp.launch(_k.keypoint_loss, dim=(n, len(kps)), inputs=[kp_body, kp_offset, kp_weight, d.xpos, d.xmat, target],
                  outputs=[loss], device=dev)
        wp.launch(_k.floor_loss, dim=(n, m.ngeom), inputs=[m.geom_type, m.geom_bodyid, geom_size, WEIGHTS["floor"],
                                                            d.geom_xpos, d.geom_xmat], outputs=[loss], device=dev)
        wp.launch(_k.limit_loss, dim=(n, m.njnt), inputs=[m.jnt_type, m.jnt_qposadr, limited, m.jnt_range,
                                                           WEIGHTS["limits"], d.qpos], outputs=[loss], device=dev)
        wp.launch(_k.offset_loss, dim=(n, m.nv), inputs=[WEIGHTS["offset"], WEIGHTS["smooth"], delta],
                  outputs=[loss], device=dev)
        if lock is not None:
            wp.launch(_k.foot_lock_loss, dim=(n, len(lock[0])), inputs=[lock_body, WEIGHTS["foot_lock"], stance,
                                                                       anchor, d.xpos], outputs=[loss], device=dev)

    first, best, best_delta = None, np.inf, delta.numpy().copy()
    for i in range(iterations + 1):
        loss.zero_()
        tape = wp.Tape()
        with tape:
            objective()
        value = float(loss.numpy()[0])
        first = value if first is None else first
        if value < best:  # Adam's steps do not always go down; the best iterate is kept
            best, best_delta = value, delta.numpy().copy()
        if i == iterations:
            break
        tape.backward(loss)
        opt.lr = LEARNING_RATE * (1.0 - 0.9 * i / iterations)
        opt.step([delta.grad.flatten()])
        tape.zero()
    delta.assign(best_delta)
    objective()
    qpos[:] = d.qpos.numpy()
    _normalize_quats(mjm, qpos)
    return first, best


def _normalize_quats(mjm: mujoco.MjModel, qpos: np.ndarray):
    for j in range(mjm.njnt):
        jtype, adr = mjm.jnt_type[j], int(mjm.jnt_qposadr[j])
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            adr += 3
        elif jtype != mujoco.mjtJoint.mjJNT_BALL:
            continue
        qpos[:, adr : adr + 4] /= np.linalg.norm(qpos[:, adr : adr + 4], axis=1, keepdims=True)

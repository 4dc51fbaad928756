"""The imitation reward and the pose-difference metrics (host side)."""

from __future__ import annotations

import numpy as np
import warp as wp

from wmimic.kernels import metrics as _metrics
from wmimic.kernels.math import JNT_FREE
from wmimic.kernels import reward as _reward
from wmimic.smooth import com_pos, com_vel
from wmimic.types import Data, Model

PRESETS = {"deepmimic": _reward.PRESET_DEEPMIMIC, "paper": _reward.PRESET_PAPER}
"""Reward presets: ``deepmimic`` (DeepMimic's released code, the default) and ``paper`` (Peng et al. 2018)."""

REWARD_TERMS = ("pose", "vel", "end_eff", "root", "com")
"""The imitation reward's terms, DeepMimic's names."""
ERROR_TERMS = ("pose_err", "vel_err", "end_eff_err", "root_err", "com_err")
"""The errors that the terms exponentiate, in the same order."""


def root_body(m: Model) -> int:
    """Returns the body id of the model's first free joint (the character's root), else 1."""
    for j in range(m.njnt):
        if m.host["jnt_type"][j] == JNT_FREE:
            return int(m.host["jnt_bodyid"][j])
    return 1


def reward_buffers(m: Model, nworld: int, requires_grad: bool = False) -> dict[str, wp.array]:
    """Returns preallocated outputs of :func:`imitation_reward` for ``nworld`` worlds: a zeroed (nworld,) array
    per term, error and ``total``, and the (nworld,) vec3 ``com_delta``."""
    out = {k: wp.zeros(nworld, dtype=float, device=m.device, requires_grad=requires_grad)
           for k in REWARD_TERMS + ERROR_TERMS + ("total",)}
    out["com_delta"] = wp.zeros(nworld, dtype=wp.vec3, device=m.device, requires_grad=requires_grad)
    return out


def imitation_reward(
    m: Model, d: Data, d_ref: Data, preset: str = "deepmimic", out: dict[str, wp.array] | None = None
) -> dict[str, wp.array]:
    """The DeepMimic imitation reward of the simulated state ``d`` against the reference ``d_ref``.

    Both must have had :func:`wmimic.kinematics` run on their ``qpos``; this function runs ``com_pos`` and
    ``com_vel`` on both (overwriting their ``cdof``, ``cvel``, ...) to get velocities from ``qvel``.

    Args:
      m: the model; joint weights are its ``body_diffweight``, end effectors its ``body_endeff``.
      d: simulated state.
      d_ref: reference state.
      preset: ``"deepmimic"`` or ``"paper"`` (see kernels/reward.py for both formulas).
      out: buffers from :func:`reward_buffers`, reused between calls; allocated when None.

    Returns:
      (nworld,) arrays: the term rewards ``pose``, ``vel``, ``end_eff``, ``root`` (0 for the paper preset),
      ``com``, their errors ``pose_err``, ``vel_err``, ``end_eff_err`` [m^2], ``root_err``, ``com_err``, and
      ``total`` in [0, 1].
    """
    if preset not in PRESETS:
        raise ValueError(f"unknown reward preset {preset!r}; expected one of {sorted(PRESETS)}")
    code = PRESETS[preset]
    if out is None:
        out = reward_buffers(m, d.nworld, requires_grad=d.qpos.requires_grad)
    for k in ("pose_err", "vel_err", "end_eff_err", "root_err", "com_delta"):
        out[k].zero_()
    for x in (d, d_ref):
        com_pos(m, x)
        com_vel(m, x)
    weights = m.host["body_diffweight"]
    wsum = float(weights[m.host["jnt_bodyid"]].sum()) if m.njnt else 1.0
    if preset == "deepmimic":
        # DeepMimic normalizes over all its joints, the jointless wrists (weight 0) included.
        wsum = float(weights[1:].sum())
    wp.launch(
        _reward.joint_errors,
        dim=d.nworld,
        inputs=[
            code, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, m.jnt_bodyid, m.body_diffweight, max(wsum, 1e-12),
            d.qpos, d.qvel, d_ref.qpos, d_ref.qvel,
        ],
        outputs=[out["pose_err"], out["vel_err"], out["root_err"]],
        device=m.device,
    )
    wp.launch(
        _reward.body_errors,
        dim=d.nworld,
        inputs=[
            code, root_body(m), m.ground_height, m.body_rootid, m.body_mass, m.body_endeff,
            float(m.host["body_mass"].sum()), d.xpos, d.xquat, d.xipos, d.subtree_com, d.cvel,
            d_ref.xpos, d_ref.xquat, d_ref.xipos, d_ref.subtree_com, d_ref.cvel,
        ],
        outputs=[out["end_eff_err"], out["com_delta"]],
        device=m.device,
    )
    wp.launch(
        _reward.reward_total,
        dim=d.nworld,
        inputs=[code, out["pose_err"], out["vel_err"], out["end_eff_err"], out["root_err"], out["com_delta"]],
        outputs=[out["com_err"], out["pose"], out["vel"], out["end_eff"], out["root"], out["com"], out["total"]],
        device=m.device,
    )
    return out


def pose_metrics(m: Model, d: Data, d_ref: Data) -> dict[str, np.ndarray]:
    """Imitation-quality metrics per world, both states after :func:`wmimic.kinematics`.

    Returns numpy arrays:
      ``joint_rot_err`` (nworld, njnt) [rad]: geodesic angle between the joint rotations (|angle difference| for
      hinges, |offset difference| [m] for slides);
      ``body_pos_err`` (nworld,) [m]: mean over bodies of the world-frame distance between body origins;
      ``body_pos_err_local`` (nworld,) [m]: the same for positions relative to the root body (DiffMimic's pose
      error); ``body_pos_err_heading`` (nworld,) [m]: relative to the root body in its heading frame (each state's
      own yaw removed, so heading drift from the clip does not count);
      ``end_eff_err`` (nworld,) [m]: mean distance of the end effectors, and ``end_eff_err_local`` relative to the
      root body;
      ``com_err`` (nworld,) [m]: distance between the centres of mass;
      ``root_pos_err`` (nworld,) [m] (world frame), ``root_height_err`` (nworld,) [m] and ``heading_err``
      (nworld,) [rad] of the root body.
    """
    n = d.nworld
    out = {k: wp.zeros(n, dtype=float, device=m.device) for k in (  # in the kernel's output order
        "body_pos_err", "body_pos_err_local", "body_pos_err_heading", "end_eff_err", "end_eff_err_local", "com_err",
        "root_pos_err", "root_height_err", "heading_err")}
    jre = wp.zeros((n, m.njnt), dtype=float, device=m.device)
    wp.launch(
        _metrics.pose_metrics,
        dim=n,
        inputs=[
            m.nbody, m.njnt, root_body(m), m.jnt_type, m.jnt_qposadr, m.body_mass, m.body_endeff,
            d.qpos, d.xpos, d.xquat, d.xipos, d_ref.qpos, d_ref.xpos, d_ref.xquat, d_ref.xipos,
        ],
        outputs=[jre, *out.values()],
        device=m.device,
    )
    res = {k: v.numpy() for k, v in out.items()}
    res["joint_rot_err"] = jre.numpy()
    return res

"""Filling Data with the reference state of a clip at per-world times."""

from __future__ import annotations

import warp as wp

from wmimic.kernels import reference as _r
from wmimic.motion import Motion
from wmimic.types import Data, Model


def reference_state(m: Model, d: Data, motion: Motion, time: wp.array | None = None):
    """Sets ``d.qpos`` and ``d.qvel`` to the clip's reference state at ``time`` (nworld,) [s], ``d.time`` if None.

    Interpolation and loop semantics are described in :mod:`wmimic.motion`; run :func:`wmimic.kinematics` after
    it for body poses.
    """
    arrays = motion.device_arrays(m.device)
    wp.launch(
        _r.reference_state,
        dim=d.nworld,
        inputs=[
            m.njnt, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, motion.nframe, int(motion.loop == "wrap"),
            int(motion.free_root), arrays["qpos"], arrays["qvel"], arrays["frame_times"], arrays["cycle"],
            d.time if time is None else time,
        ],
        outputs=[d.qpos, d.qvel],
        device=m.device,
    )

"""Filling Data with the reference state of a clip, or of each world's clip of a library, at per-world times."""

from __future__ import annotations

import warp as wp

from wmimic.kernels import reference as _r
from wmimic.motion import Motion, MotionLibrary
from wmimic.types import Data, Model


def reference_state(m: Model, d: Data, motion: Motion | MotionLibrary, time: wp.array | None = None,
                    clip: wp.array | None = None):
    """Sets ``d.qpos`` and ``d.qvel`` to the clip's reference state at ``time`` (nworld,) [s], ``d.time`` if None;
    for a library, world i follows clip ``clip[i]`` (nworld,) int (clip 0 of a single clip if None).

    Interpolation and loop semantics are described in :mod:`wmimic.motion`; run :func:`wmimic.kinematics` after
    it for body poses.
    """
    a = motion.device_arrays(m.device)
    if clip is None:
        if len(motion.clips) != 1:
            raise ValueError(f"reference_state: a library of {len(motion.clips)} clips needs each world's clip")
        key = ("clip0", d.nworld)
        if key not in a:
            a[key] = wp.zeros(d.nworld, dtype=int, device=m.device)
        clip = a[key]
    wp.launch(
        _r.reference_state,
        dim=d.nworld,
        inputs=[
            m.njnt, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, a["clip_adr"], a["clip_nframe"], a["clip_wrap"],
            a["clip_free_root"], a["clip_cycle"], a["qpos"], a["qvel"], a["frame_times"], clip,
            d.time if time is None else time,
        ],
        outputs=[d.qpos, d.qvel],
        device=m.device,
    )

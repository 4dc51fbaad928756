"""How faithful a retargeted clip is (``wmimic retarget``'s report, printed and written beside the clip as
``CLIP.retarget.json``): keypoint error against the scaled source (mean and max, per keypoint), foot skating
(horizontal foot speed while the foot is within :data:`CONTACT_HEIGHT` of the floor), the lowest point, joint-limit
violations and the clip's root speed against the scaled source's."""

from __future__ import annotations

import mujoco
import numpy as np

from wmimic import quat
from wmimic.motion import loop_mismatch
from wmimic.poses import body_geoms, character_poses, foot_tracks, lowest_point
from wmimic.retarget import Character, Retargeted

CONTACT_HEIGHT = 0.02
"""A foot lower than this above the floor [m] is in contact, for the skating measure."""


def report(result: Retargeted, mjm: mujoco.MjModel, feet: tuple[str, ...] | None = None) -> dict:
    """How faithful the clip of ``result`` is (see the module docstring). ``feet``: the bodies whose contact the
    skating measure follows (default: the ends of the map's legs).

    Returns:
      the measures, by name with their units (``_m``, ``_m_s``, ``_rad``, ``_deg``, ``_frac``), as JSON values.
    """
    motion = result.motion
    ch = Character(mjm)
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
    g = body_geoms(mjm)
    gtype, gsize = np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g]
    low = lowest_point(gtype, gsize, gpos[:, g], gmat[:, g])
    if feet is None:
        feet = tuple(c1 for _, (_, c1) in result.legs)
    bodies = [ch.body(name, "feet") for name in feet]
    heights, speeds, _ = foot_tracks(mjm, motion.qpos, fps, bodies, poses=(xpos, xmat, gpos, gmat))
    skating = dict(zip(feet, _skating(heights, speeds)))
    contact_frac = {name: float((heights[:, k] < CONTACT_HEIGHT).mean()) for k, name in enumerate(feet)}
    within = {name: float((heights[:, k] < 0.03).mean()) for k, name in enumerate(feet)}
    unrefined = {}
    if result.unrefined_qpos is not None:
        unrefined = dict(zip(feet, _skating(*foot_tracks(mjm, result.unrefined_qpos, fps, bodies)[:2])))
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
        "foot_skating_unrefined_m_s": unrefined or None,
        "foot_contact_frac": contact_frac,
        "foot_within_3cm_frac": within,
        "lowest_point_m": float(low.min()),
        "joint_limit_violations": violations,
        "joint_limit_max_excess_rad": worst,
        "root_speed_m_s": root_speed,
        "source_root_speed_m_s": result.source_root_speed,
        "refine_loss": list(result.refine_loss) if result.refine_loss else None,
    }


def _skating(heights: np.ndarray, speeds: np.ndarray) -> list[float]:
    """Each foot's mean horizontal speed [m/s] over the frames it is within CONTACT_HEIGHT of the floor (0 if
    none), from :func:`wmimic.poses.foot_tracks`' heights and speeds (nframe, nfoot)."""
    touching = heights < CONTACT_HEIGHT
    return [float(speeds[touching[:, k], k].mean()) if touching[:, k].any() else 0.0 for k in range(heights.shape[1])]


def format_report(rep: dict) -> str:
    """The lines that ``wmimic retarget`` prints of a :func:`report`, from the clip's source to the refinement.

    Returns:
      the text, one measure a line, without a final newline.
    """
    lines = [f"  {rep['source']}",
             (f"  keypoint error against the scaled source: mean {rep['keypoint_err_mean_m']:.3f} m, max "
              f"{rep['keypoint_err_max_m']:.3f} m")]
    for name, e in rep["keypoints"].items():
        lines.append(f"    {name:<40} mean {e['mean_m']:.3f} m  max {e['max_m']:.3f} m")
    for foot, v in rep["foot_skating_m_s"].items():
        before = rep.get("foot_skating_unrefined_m_s") or {}
        was = f" ({before[foot]:.3f} before the refinement)" if foot in before else ""
        lines.append(f"  {foot}: skating {v:.3f} m/s{was} while within {100 * CONTACT_HEIGHT:g} cm of the floor "
                     f"({100 * rep['foot_contact_frac'][foot]:.0f} % of frames), within 3 cm "
                     f"{100 * rep['foot_within_3cm_frac'][foot]:.0f} % of frames")
    lines.append(f"  lowest point {rep['lowest_point_m']:+.4f} m; floor slope removed "
                 f"{rep['floor_tilt_deg']:.2f} deg")
    lines.append(f"  joint-limit violations {rep['joint_limit_violations']} (largest "
                 f"{rep['joint_limit_max_excess_rad']:.4f} rad)")
    lines.append(f"  root speed {rep['root_speed_m_s']:.3f} m/s, the scaled source's "
                 f"{rep['source_root_speed_m_s']:.3f} m/s")
    if rep["loop"] == "wrap":
        lines.append(f"  loop: largest joint jump where the clip closes {rep['loop_mismatch_rad']:.3f} rad")
    if rep["refine_loss"]:
        lines.append(f"  refinement objective {rep['refine_loss'][0]:.5f} -> {rep['refine_loss'][1]:.5f}")
    return "\n".join(lines)

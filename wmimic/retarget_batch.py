"""``wmimic retarget`` of one BVH file or of every take in a folder: the clip, its report beside it, and for a
folder one ``report.csv`` with a row per take (a take that fails is reported there and skipped)."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import pathlib

import mujoco

from wmimic.bvh import read_bvh
from wmimic.jointmap import JointMap, RetargetError
from wmimic.motion import save_motion
from wmimic.retarget import cycle_range, retarget
from wmimic.retarget_report import report

REPORT_COLUMNS = ("take", "status", "frames", "seconds", "loop", "keypoint_err_mean_m", "keypoint_err_max_m",
                  "foot_skating_max_m_s", "lowest_point_m", "floor_tilt_deg", "loop_mismatch_rad", "root_speed_m_s",
                  "source_root_speed_m_s", "error")
"""The columns of a folder's ``report.csv``: the take's file name, ``ok`` or ``failed``, the clip's length, and the
measures of :func:`wmimic.retarget_report.report` (the fastest-skating foot's speed; the loop jump of a looping
clip), or the error that stopped the take."""


@dataclasses.dataclass(frozen=True)
class RetargetOptions:
    """The settings of ``wmimic retarget`` that apply to each take."""

    units: float | str | None = None
    start: float = 0.0
    end: float | None = None
    fps: float = 30.0
    loop: bool = False
    cycle: bool = False
    refine: bool = True
    iterations: int = 300
    foot_lock: bool = False
    device: str | None = None


def retarget_file(bvh_path: str | os.PathLike, out: str | os.PathLike, jmap: JointMap, mjm: mujoco.MjModel,
                  model: str, opts: RetargetOptions) -> dict:
    """Retargets one BVH file onto the character ``mjm`` (its file ``model``), writes the clip to ``out`` and the
    report beside it (``.retarget.json``); returns the report with ``cycle`` (the chosen range and its loop jump,
    with ``opts.cycle``), ``report_path``, ``frames`` and ``seconds`` added."""
    bvh = read_bvh(bvh_path, opts.units if opts.units is not None else jmap.units)
    start, end, loop, cycle = opts.start, opts.end, opts.loop, None
    try:
        if opts.cycle:
            start, end, mismatch = cycle_range(bvh, mjm, jmap, start=start, end=end, fps=opts.fps)
            loop, cycle = True, {"start_s": start, "end_s": end, "mismatch_rad": mismatch}
        result = retarget(bvh, mjm, jmap, start=start, end=end, fps=opts.fps, loop=loop, refine=opts.refine,
                          iterations=opts.iterations, foot_lock=opts.foot_lock, device=opts.device)
    except RetargetError as e:
        raise (RetargetError(f"{model}: {e}") if str(e).startswith("character ") else e) from None
    save_motion(result.motion, out)
    rep = report(result, mjm)
    rep.update(bvh=os.path.abspath(bvh_path), map=jmap.path, clip=os.path.abspath(out))
    path = os.path.splitext(os.fspath(out))[0] + ".retarget.json"
    with open(path, "w") as f:
        json.dump(rep, f, indent=2)
    return {**rep, "cycle": cycle, "report_path": path, "frames": result.motion.nframe,
            "seconds": float(result.motion.duration)}


def report_row(take: str, rep: dict | None, error: str = "") -> dict:
    """A ``report.csv`` row (:data:`REPORT_COLUMNS`) of a take's report, or of its error."""
    if rep is None:
        return {**dict.fromkeys(REPORT_COLUMNS, ""), "take": take, "status": "failed", "error": error}
    return {"take": take, "status": "ok", "frames": rep["frames"], "seconds": round(rep["seconds"], 4),
            "loop": rep["loop"], "keypoint_err_mean_m": rep["keypoint_err_mean_m"],
            "keypoint_err_max_m": rep["keypoint_err_max_m"],
            "foot_skating_max_m_s": max(rep["foot_skating_m_s"].values(), default=0.0),
            "lowest_point_m": rep["lowest_point_m"], "floor_tilt_deg": rep["floor_tilt_deg"],
            "loop_mismatch_rad": rep["loop_mismatch_rad"] if rep["loop"] == "wrap" else "",
            "root_speed_m_s": rep["root_speed_m_s"], "source_root_speed_m_s": rep["source_root_speed_m_s"],
            "error": ""}


def summary_line(row: dict) -> str:
    """One line on a take: its clip's length and the report's main measures, or why it failed."""
    if row["status"] != "ok":
        return f"{row['take']}: failed: {row['error']}"
    loop = f", loop jump {row['loop_mismatch_rad']:.3f} rad" if row["loop"] == "wrap" else ""
    return (f"{row['take']}: {row['frames']} frames, {row['seconds']:.2f} s; keypoint error {row['keypoint_err_mean_m']:.3f} "
            f"m (max {row['keypoint_err_max_m']:.3f}), foot skating {row['foot_skating_max_m_s']:.3f} m/s, lowest "
            f"point {row['lowest_point_m']:+.3f} m, root speed {row['root_speed_m_s']:.2f} m/s{loop}")


def bvh_takes(bvh_dir: str | os.PathLike) -> list[pathlib.Path]:
    """The ``*.bvh`` files of a folder, sorted by name.

    Raises:
      FileNotFoundError: the folder holds none.
    """
    takes = sorted(p for p in pathlib.Path(bvh_dir).iterdir() if p.suffix.lower() == ".bvh" and p.is_file())
    if not takes:
        raise FileNotFoundError(f"{bvh_dir}: no .bvh files in the folder")
    return takes


def retarget_folder(bvh_dir: str | os.PathLike, out_dir: str | os.PathLike, jmap: JointMap, mjm: mujoco.MjModel,
                    model: str, opts: RetargetOptions, progress=print) -> list[dict]:
    """Retargets every ``*.bvh`` of ``bvh_dir`` (sorted by name) into ``out_dir`` (made if missing): ``<take>.npz``
    and its report per take, and ``report.csv`` with a row per take. A take that fails is reported (its row's
    ``error``) and skipped; ``progress`` gets each take's :func:`summary_line` as it is done. Returns the rows.

    Raises:
      FileNotFoundError: ``bvh_dir`` holds no ``.bvh`` file.
    """
    takes = bvh_takes(bvh_dir)
    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    for take in takes:
        try:
            rep = retarget_file(take, out_dir / f"{take.stem}.npz", jmap, mjm, model, opts)
            row = report_row(take.name, rep)
        except (ValueError, KeyError, FileNotFoundError, RuntimeError) as e:  # BVHError and RetargetError included
            row = report_row(take.name, None, str(e).splitlines()[0] if str(e) else type(e).__name__)
        rows.append(row)
        progress(summary_line(row))
    with open(out_dir / "report.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, REPORT_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    return rows

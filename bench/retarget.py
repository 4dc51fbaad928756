"""Retargeting quality with and without the gradient refinement, per BVH take: the table of bench/RESULTS.md.

    python bench/retarget.py ../shared/mocap/cmu/*.bvh --map cmu [--device cuda]

For each file, the whole take (after the map's skipped frames) is retargeted twice, by the direct joint mapping
alone and with the refinement through wmimic's kinematics, and both are measured by ``wmimic.retarget_report.report``.
"""

from __future__ import annotations

import argparse
import os
import time

import warp as wp

wp.config.quiet = True

import wmimic
from wmimic.bvh import read_bvh
from wmimic.jointmap import load_joint_map
from wmimic.retarget import retarget
from wmimic.retarget_report import report


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bvh", nargs="+")
    ap.add_argument("--map", default="cmu")
    ap.add_argument("--device", default=None)
    args = ap.parse_args()
    jmap = load_joint_map(args.map)
    mjm = wmimic.load_mjcf(wmimic.character_path("humanoid"))
    print("| take | refined | keypoint err mean / max [m] | feet err [m] | hands err [m] | head err [m] | "
          "feet within 3 cm [% of frames] | skating [m/s] | lowest [m] | floor slope [deg] | root speed / source "
          "[m/s] | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for path in args.bvh:
        bvh = read_bvh(path, jmap.units)
        for refine in (False, True):
            t0 = time.time()
            res = retarget(bvh, mjm, jmap, refine=refine, device=args.device)
            wall = time.time() - t0
            rep = report(res, mjm)
            kp = rep["keypoints"]

            def mean(word, kp=kp):
                vals = [v["mean_m"] for k, v in kp.items() if word in k]
                return sum(vals) / len(vals)

            within = "/".join(f"{100 * v:.0f}" for v in rep["foot_within_3cm_frac"].values())
            skating = "/".join(f"{v:.2f}" for v in rep["foot_skating_m_s"].values())
            print(f"| {os.path.basename(path)} | {'yes' if refine else 'no'} | {rep['keypoint_err_mean_m']:.3f} / "
                  f"{rep['keypoint_err_max_m']:.3f} | {mean('ankle'):.3f} | {mean('wrist'):.3f} | {mean('neck'):.3f} "
                  f"| {within} | {skating} | {rep['lowest_point_m']:+.3f} | {rep['floor_tilt_deg']:.2f} | "
                  f"{rep['root_speed_m_s']:.2f} / {rep['source_root_speed_m_s']:.2f} | {wall:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

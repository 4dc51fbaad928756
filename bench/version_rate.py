"""Steps per second of ``wmimic.step`` of whichever wmimic is on the path (any version since the stages took (m, d)):
the humanoid standing or falling, with ``bench/step.py``'s initial states and timing (its functions, from this
checkout's bench/step.py or the copy ``bench/versions.py`` puts beside this file). Run by ``bench/versions.py``
for each prepared version; prints one JSON line.

    python bench/version_rate.py --scenario stand --worlds 8192 --steps 100 [--device cuda] [--record DIR]

``--profile N`` (CUDA): also the device time of each kernel over 10 steps launched one by one (no graph, as
bench/profile_step.py times them), the N largest, so that two versions' tables show which kernels grew.

``--record DIR`` (on a machine without a GPU): the steps run on the CPU for two worlds while every launch is
recorded, then each module variant is compiled to sm_90 cubins in the kernel cache DIR (the recorder of
wmimic.precompile, imported from this checkout's copy beside this file).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import mujoco
import numpy as np
import warp as wp

if wp.config.cuda_output is None:
    wp.config.cuda_output = "cubin"  # what a precompiled cache holds (today's wmimic sets it; older ones did not)

import wmimic  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # bench/step.py, or its copy beside this file
import step  # noqa: E402


def rate(name: str, nworld: int, nstep: int, device: str, top: int = 0) -> dict:
    """bench/step.py's wmimic column for one scenario and world count: its initial states and its timing."""
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))
    qpos, qvel, ctrl = step.initial_states(mjm, name, nworld)
    m = wmimic.put_model(mjm, device=device)
    d = wmimic.make_data(m, nworld)
    steps_per_s, final = step.timed(lambda: wmimic.step(m, d), d, qpos, qvel, ctrl, nstep, device)
    result = {"scenario": name, "worlds": nworld, "steps": nstep, "device": device, "steps_per_s": steps_per_s,
            "finite": bool(np.isfinite(final).all()), "wmimic": os.path.dirname(wmimic.__file__)}
    if top:
        result["kernels"] = kernel_times(lambda: wmimic.step(m, d), top, device)
    return result


def kernel_times(step_fn, top: int, device: str, nstep: int = 10) -> list:
    """[name, launches per step, ms per step] of the ``top`` kernels with the most device time over ``nstep`` steps
    launched one by one (Warp's timing API), then the whole kernel time per step as ["total", ..]."""
    wp.synchronize_device(device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    for _ in range(nstep):
        step_fn()
    results = wp.timing_end()
    total, count = {}, {}
    for r in results:
        name = r.name.split("kernel ")[-1].split("(")[0].strip()
        total[name] = total.get(name, 0.0) + r.elapsed
        count[name] = count.get(name, 0) + 1
    rows = sorted(total, key=lambda k: -total[k])[:top]
    return [[k, count[k] / nstep, round(total[k] / nstep, 4)] for k in rows] + [
        ["total", sum(count.values()) / nstep, round(sum(total.values()) / nstep, 4)]]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", choices=("stand", "fall"), default="stand")
    p.add_argument("--worlds", type=int, default=8192)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--device", default=None)
    p.add_argument("--record", default=None, metavar="DIR")
    p.add_argument("--profile", type=int, default=0, metavar="N", help="also the N kernels taking most time (CUDA)")
    args = p.parse_args()
    if args.record:
        from precompile_helper import compile_variants, recorded_launches

        with recorded_launches() as variants:
            for name in ("stand", "fall"):
                rate(name, 2, 2, "cpu")
        done = compile_variants(variants, 90, os.path.join(args.record, wp.config.version))
        print(json.dumps({"recorded": len(done), "compiled": sum(1 for _, _, s in done if s > 0),
                          "cache": args.record}))
        return
    device = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    print(json.dumps(rate(args.scenario, args.worlds, args.steps, device, args.profile)))


if __name__ == "__main__":
    main()

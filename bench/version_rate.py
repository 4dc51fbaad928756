"""Steps per second of ``wmimic.step`` of whichever wmimic is on the path (any version since the stages took (m, d)):
the humanoid standing or falling, with ``bench/step.py``'s initial states and timing (its functions, from this
checkout's bench/step.py or the copy ``bench/versions.py`` puts beside this file). Run by ``bench/versions.py``
for each prepared version; prints one JSON line.

    python bench/version_rate.py --scenario stand --worlds 8192 --steps 100 [--device cuda] [--record DIR]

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


def rate(name: str, nworld: int, nstep: int, device: str) -> dict:
    """bench/step.py's wmimic column for one scenario and world count: its initial states and its timing."""
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))
    qpos, qvel, ctrl = step.initial_states(mjm, name, nworld)
    m = wmimic.put_model(mjm, device=device)
    d = wmimic.make_data(m, nworld)
    steps_per_s, final = step.timed(lambda: wmimic.step(m, d), d, qpos, qvel, ctrl, nstep, device)
    return {"scenario": name, "worlds": nworld, "steps": nstep, "device": device, "steps_per_s": steps_per_s,
            "finite": bool(np.isfinite(final).all()), "wmimic": os.path.dirname(wmimic.__file__)}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", choices=("stand", "fall"), default="stand")
    p.add_argument("--worlds", type=int, default=8192)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--device", default=None)
    p.add_argument("--record", default=None, metavar="DIR")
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
    print(json.dumps(rate(args.scenario, args.worlds, args.steps, device)))


if __name__ == "__main__":
    main()

"""Steps per second of ``wmimic.step`` of whichever wmimic is on the path (any version since the stages took (m, d)):
the humanoid standing or falling, as ``bench/step.py`` sets them up, timed as it times them (on CUDA the steps
captured in one graph). Run by ``bench/versions.py`` for each prepared version; prints one JSON line.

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
import time

import mujoco
import numpy as np
import warp as wp

if wp.config.cuda_output is None:
    wp.config.cuda_output = "cubin"  # what a precompiled cache holds (today's wmimic sets it; older ones did not)

import wmimic  # noqa: E402


def scenario(name: str, nworld: int, seed: int = 0):
    """The humanoid's initial states: ``stand`` in its MJCF pose with small velocities, ``fall`` tipped 0.3 rad
    from 10 cm up (bench/step.py's setups); small random controls."""
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))
    rng = np.random.default_rng(seed)
    qpos = np.tile(mjm.qpos0, (nworld, 1))
    qvel = rng.normal(size=(nworld, mjm.nv)) * 0.1
    if name == "stand":
        qvel *= 0.2
    else:
        qpos[:, 2] += 0.1
        qpos[:, 3:7] = [np.cos(0.15), np.sin(0.15), 0.0, 0.0]
        qvel *= 5
    ctrl = rng.uniform(-0.01, 0.01, size=(nworld, mjm.nu)) * mjm.actuator_ctrlrange[:, 1]
    return mjm, qpos, qvel, ctrl


def rate(name: str, nworld: int, nstep: int, device: str) -> dict:
    mjm, qpos, qvel, ctrl = scenario(name, nworld)
    m = wmimic.put_model(mjm, device=device)
    d = wmimic.make_data(m, nworld)

    def reset():
        d.qpos.assign(qpos)
        d.qvel.assign(qvel)
        d.ctrl.assign(ctrl)
        d.qacc_warmstart.zero_()

    reset()
    wmimic.step(m, d)
    wp.synchronize_device(device)
    graph = None
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            for _ in range(nstep):
                wmimic.step(m, d)
        graph = capture.graph
    reset()
    wp.synchronize_device(device)
    t = time.perf_counter()
    if graph is not None:
        wp.capture_launch(graph)
    else:
        for _ in range(nstep):
            wmimic.step(m, d)
    wp.synchronize_device(device)
    elapsed = time.perf_counter() - t
    final = d.qpos.numpy()
    return {"scenario": name, "worlds": nworld, "steps": nstep, "device": device, "steps_per_s": nworld * nstep / elapsed,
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
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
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

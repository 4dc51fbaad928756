"""Where a step's time goes: device time per kernel of wmimic.step, summed over a few steps (Warp's timing API).

    python bench/profile_step.py [--scenario stand] [--worlds 8192] [--steps 10] [--device cuda]

Kernels run one after another without graph capture, as in bench/step.py's scenarios; the table lists each kernel's
share of the summed kernel time (launch gaps excluded), largest first, so that optimization starts where the time is.
"""

from __future__ import annotations

import argparse
import collections
import sys

import warp as wp

import wmimic
from step import SCENARIOS, _problem


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default="stand")
    p.add_argument("--worlds", type=int, default=8192)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--device", default="cuda")
    p.add_argument("--top", type=int, default=25, help="rows of the table")
    args = p.parse_args(argv)
    if not wp.get_device(args.device).is_cuda:
        p.error(f"--device {args.device}: Warp times kernels on CUDA devices only")
    mjm, qpos, qvel, ctrl = _problem(args.scenario, args.worlds)
    m = wmimic.put_model(mjm, device=args.device)
    d = wmimic.make_data(m, args.worlds)
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    d.ctrl.assign(ctrl)
    wmimic.step(m, d)  # compiles and loads the kernels
    wp.synchronize_device(args.device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    for _ in range(args.steps):
        wmimic.step(m, d)
    results = wp.timing_end()
    total = collections.defaultdict(float)
    count = collections.Counter()
    for r in results:
        name = r.name.split("kernel ")[-1].split("(")[0].strip()
        total[name] += r.elapsed
        count[name] += 1
    whole = sum(total.values())
    print(f"{args.scenario}, {args.worlds} worlds, {args.steps} steps on {wp.get_device(args.device).name}: "
          f"{whole / args.steps:.3f} ms of kernel time per step, {args.worlds * args.steps / whole * 1e3:,.0f} "
          "steps/s if launches cost nothing")
    print("| kernel | launches per step | ms per step | share |")
    print("|---|---:|---:|---:|")
    for name, t in sorted(total.items(), key=lambda kv: -kv[1])[:args.top]:
        print(f"| {name} | {count[name] / args.steps:.1f} | {t / args.steps:.3f} | {100 * t / whole:.1f}% |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

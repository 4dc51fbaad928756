"""Runs a ``wmimic`` command (``python bench/precompile_check.py train --motion ... --minutes 5``) and reports which
Warp modules it loaded from the kernel cache and which it compiled, with the seconds spent compiling: on a GPU
machine given a cache from ``wmimic precompile`` (``WARP_CACHE_PATH``), the second list should be empty.

Writes the report as JSON to ``--report`` (default ``precompile_check.json``), then exits with the command's status.
"""

from __future__ import annotations

import json
import sys
import time

import warp as wp
import warp._src.context as _wp_context

import wmimic  # noqa: F401  (initializes Warp as every wmimic command does)
from wmimic.cli import main


def run(argv: list[str], report: str) -> int:
    loads = []
    compile_ = _wp_context.Module._compile

    def timed_compile(self, device=None, *args, **kwargs):
        t0 = time.perf_counter()
        compiled = compile_(self, device, *args, **kwargs)
        loads.append({"module": self.name, "device": str(device), "compiled": bool(compiled),
                      "seconds": time.perf_counter() - t0})
        return compiled

    _wp_context.Module._compile = timed_compile
    t0 = time.perf_counter()
    try:
        code = main(argv)
    finally:
        _wp_context.Module._compile = compile_
    compiled = [x for x in loads if x["compiled"]]
    out = {"command": ["wmimic", *argv], "kernel_cache": wp.config.kernel_cache_dir, "warp": wp.config.version,
           "seconds": time.perf_counter() - t0, "loaded_from_cache": sum(not x["compiled"] for x in loads),
           "compiled": len(compiled), "compile_seconds": sum(x["seconds"] for x in compiled), "loads": loads}
    with open(report, "w") as f:
        json.dump(out, f, indent=2)
    print(f"precompile_check: {out['loaded_from_cache']} module loads from the cache {out['kernel_cache']}, "
          f"{out['compiled']} compiled ({out['compile_seconds']:.1f} s): "
          f"{', '.join(x['module'] for x in compiled) or 'none'}")
    return code


if __name__ == "__main__":
    args = sys.argv[1:]
    report = "precompile_check.json"
    if "--report" in args:
        i = args.index("--report")
        report = args[i + 1]
        del args[i:i + 2]
    sys.exit(run(args, report))

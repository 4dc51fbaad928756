"""``wmimic precompile``: CUDA binaries written on a machine without a GPU, where a GPU machine's Warp looks for them.

Warp finds a module's binary by the module's hash, which covers the block size of the launch: a CPU launch resolves
to one thread per block, a CUDA launch to the block size it asks (256 when none), so the CPU variant's hash is not
the CUDA one and cannot be compared with it. What is checked instead: the modules recorded are every module Warp
loaded in the CPU run; a fresh interpreter that only builds the model (as a GPU run would, before its first launch)
computes the same CUDA-variant hashes, hence the same cache paths; and the files there are CUDA ELF binaries.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

RECORD = r"""
import json, sys
import warp as wp
import warp._src.context as ctx
from wmimic.precompile import compile_variants, recorded_launches, run_workload
with recorded_launches() as variants:
    run_workload(("humanoid",), tasks=("none",))
loaded = sorted(m.name for m in ctx.user_modules.values() if m.execs)
cheap = [v for v in variants if v.module.name in ("wmimic.kernels.env", "wmimic.kernels.metrics")
         or v.module.name.startswith("cholesky_kernels")]
done = compile_variants(cheap, 90, sys.argv[1])
print(json.dumps({"loaded": loaded,
                  "variants": sorted([v.module.name, v.block_dim, v.module.get_module_hash(v.block_dim).hex()]
                                     for v in variants),
                  "written": [[v.module.name, v.block_dim, str(p)] for v, p, _ in done]}))
"""

FRESH = r"""
import json, sys
import warp._src.context as ctx
import wmimic, wmimic.train, wmimic.evaluation
from wmimic.kernels import dynamics, solver
m = wmimic.put_model(wmimic.load_mjcf(wmimic.character_file("")), "cpu")
dynamics.cholesky_kernels(m.nv), solver.newton_kernel(m.nv)
hashes = {}
for name, block_dim in json.loads(sys.argv[1]):
    hashes[f"{name}/{block_dim}"] = ctx.user_modules[name].get_module_hash(block_dim).hex()
print(json.dumps(hashes))
"""


def _python(code: str, *args: str) -> dict:
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_precompiled_binaries_are_where_a_fresh_process_looks(tmp_path):
    rec = _python(RECORD, str(tmp_path))
    recorded = {name for name, _, _ in rec["variants"]}
    wmimic_loaded = {n for n in rec["loaded"] if n.startswith("wmimic.") or "__locals__" in n}
    assert wmimic_loaded == recorded  # every module of wmimic's that Warp loaded, none that it did not
    assert {"wmimic.kernels.solver", "wmimic.kernels.collision", "wmimic.kernels.kinematics",
            "wmimic.kernels.env", "wmimic.kernels.reward"} <= recorded
    assert any(n.startswith("cholesky_kernels") for n in recorded) and any(n.startswith("newton_kernel")
                                                                           for n in recorded)
    # the solver's tiled kernels run 32 threads per world and the others Warp's 256: two variants of one module
    assert {b for n, b, _ in rec["variants"] if n == "wmimic.kernels.solver"} == {32, 256}

    fresh = _python(FRESH, json.dumps([[n, b] for n, b, _ in rec["variants"]]))
    assert fresh == {f"{n}/{b}": h for n, b, h in rec["variants"]}

    assert len(rec["written"]) == 3
    for name, block_dim, path in rec["written"]:
        h = fresh[f"{name}/{block_dim}"][:7]
        expected = tmp_path / f"wp_{name}_{h}" / f"wp_{name}_{h}.sm90.cubin"
        assert path == str(expected)
        assert expected.read_bytes()[:4] == b"\x7fELF"
        assert (expected.parent / f"wp_{name}_{h}.meta").exists()

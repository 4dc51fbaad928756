"""The step rate of several commits on one card, each from a kernel cache compiled beforehand on the CPU, for
finding what made the step slower (issue 39's regression hunt).

On the development machine (no GPU needed):

    python bench/versions.py prepare --commits b3fd084,07dd99e,a94a42e,2909612,52e71f2,d2d795f --out .dev-versions

writes, per commit, ``OUT/<commit>/pkg`` (its package laid out as installed: wmimic/ with kernels/, characters/,
motions/ inside) and ``OUT/<commit>/cache`` (the CUDA binaries its step loads, from bench/version_rate.py
--record), and copies of this checkout's bench/version_rate.py, bench/step.py (the states and timing) and
wmimic/precompile.py (the recorder) beside them. On the GPU machine,
with OUT carried (about 10 MB a commit) and warp-lang and mujoco installed:

    python OUT/version_rate.py ...            # one version, or all of them:
    python bench/versions.py time --out OUT --scenario stand,fall --worlds 4096,8192,32768 --steps 100

prints a table of steps/s per commit, scenario and world count, every version timed in the same call.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import shutil
import subprocess
import sys
import tarfile
import tempfile

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent


def prepare(commits: list[str], out: pathlib.Path):
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(HERE / "version_rate.py", out / "version_rate.py")
    shutil.copy(HERE / "step.py", out / "step.py")
    shutil.copy(ROOT / "wmimic" / "precompile.py", out / "precompile_helper.py")
    for commit in commits:
        dest = out / commit
        if dest.exists():
            shutil.rmtree(dest)
        with tempfile.TemporaryDirectory() as tmp:
            archive = pathlib.Path(tmp) / "tree.tar"
            subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), commit, "wmimic", "kernels",
                            "characters", "motions"], check=True)
            with tarfile.open(archive) as tar:
                tar.extractall(pathlib.Path(tmp) / "tree", filter="data")
            pkg = dest / "pkg" / "wmimic"
            shutil.copytree(pathlib.Path(tmp) / "tree" / "wmimic", pkg)
            for d in ("kernels", "characters", "motions"):
                if (pathlib.Path(tmp) / "tree" / d).is_dir():
                    shutil.copytree(pathlib.Path(tmp) / "tree" / d, pkg / d, dirs_exist_ok=True)
        env = {**os.environ, "PYTHONPATH": str(dest / "pkg")}
        r = subprocess.run([sys.executable, str(out / "version_rate.py"), "--record", str(dest / "cache")], env=env,
                           capture_output=True, text=True, cwd=tempfile.gettempdir())
        if r.returncode != 0:
            raise SystemExit(f"{commit}: recording failed:\n{r.stderr[-3000:]}")
        print(f"{commit}: {r.stdout.strip().splitlines()[-1]}")
        order = (out / "commits.txt").read_text().split() if (out / "commits.txt").is_file() else []
        (out / "commits.txt").write_text("\n".join([c for c in order if c != commit] + [commit]) + "\n")


def time_versions(out: pathlib.Path, scenarios: list[str], worlds: list[int], steps: int, profile: int = 0):
    rows = []
    order = (out / "commits.txt").read_text().split() if (out / "commits.txt").is_file() else []
    prepared = [p for p in out.iterdir() if (p / "pkg").is_dir()]
    for dest in sorted(prepared, key=lambda p: (order.index(p.name) if p.name in order else len(order), p.name)):
        path = os.pathsep.join([str(dest / "pkg")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
                                                      if p and not p.rstrip("/").endswith("pkg")])
        env = {**os.environ, "PYTHONPATH": path, "WARP_CACHE_PATH": str(dest / "cache")}
        for name in scenarios:
            for n in worlds:
                cmd = [sys.executable, str(out / "version_rate.py"), "--scenario", name, "--worlds", str(n),
                       "--steps", str(steps), "--profile", str(profile)]
                r = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
                res = json.loads(r.stdout.strip().splitlines()[-1]) if r.returncode == 0 else {"error": r.stderr[-300:]}
                rows.append({"commit": dest.name, "scenario": name, "worlds": n, **res})
                print(json.dumps(rows[-1]), flush=True)
    print(f"{'commit':<10} {'scenario':<8} {'worlds':>7} {'steps/s':>12}")
    for row in rows:
        rate = f"{row['steps_per_s']:>12,.0f}" if "steps_per_s" in row else f"{'failed':>12}"
        print(f"{row['commit']:<10} {row['scenario']:<8} {row['worlds']:>7} {rate}")
    if profile:
        _kernel_table(rows)


def _kernel_table(rows: list[dict]):
    """ms per step of each kernel (rows) in each version (columns), per scenario and world count."""
    for name, n in dict.fromkeys((r["scenario"], r["worlds"]) for r in rows):
        group = [r for r in rows if (r["scenario"], r["worlds"]) == (name, n) and "kernels" in r]
        kernels = list(dict.fromkeys(k for r in group for k, _, _ in r["kernels"]))
        print(f"\nms of kernel time per step, {name}, {n} worlds (launches per step in brackets)")
        print("| kernel | " + " | ".join(r["commit"] for r in group) + " |")
        print("|---|" + "---:|" * len(group))
        for k in kernels:
            cells = []
            for r in group:
                hit = [(c, t) for kk, c, t in r["kernels"] if kk == k]
                cells.append(f"{hit[0][1]:.3f} ({hit[0][0]:g})" if hit else "-")
            print(f"| {k} | " + " | ".join(cells) + " |")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    a = sub.add_parser("prepare")
    a.add_argument("--commits", required=True)
    a.add_argument("--out", default=".dev-versions")
    b = sub.add_parser("time")
    b.add_argument("--out", default=".dev-versions")
    b.add_argument("--scenario", default="stand,fall")
    b.add_argument("--worlds", default="4096,8192,32768")
    b.add_argument("--steps", type=int, default=100)
    b.add_argument("--profile", type=int, default=0, metavar="N",
                   help="also each version's N most costly kernels (ms per step, launched one by one)")
    args = p.parse_args()
    out = pathlib.Path(args.out).resolve()  # the subprocesses run elsewhere
    if args.cmd == "prepare":
        prepare(args.commits.split(","), out)
    else:
        worlds = [int(v) for v in args.worlds.split(",")]
        time_versions(out, args.scenario.split(","), worlds, args.steps, args.profile)


if __name__ == "__main__":
    main()

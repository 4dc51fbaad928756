"""DeepMimic's skills side by side: train several clips at once on one GPU, evaluate each, and print the table of
bench/RESULTS.md and the README.

    python bench/skills.py --out runs/skills --budget-s 560 run spinkick backflip     # the shipped clips
    python bench/skills.py --clips DIR --out runs/skills --budget-s 560 run spinkick backflip
    python bench/skills.py --clips DIR --out runs/skills walk walk:--obs=deepmimic cartwheel
    python bench/skills.py --clips DIR --out runs/heading walk:--task=heading run:--task=heading
    python bench/skills.py --clips DIR --out runs/heading --resume --budget-s 500 walk:--task=heading ...

Each skill is ``NAME`` (the shipped clip ``humanoid3d_NAME``; with ``--clips DIR`` the clip
``DIR/humanoid3d_NAME.txt``, or ``DIR/NAME.npz``, e.g. a retargeted CMU take) or
``NAME:ARG,ARG`` with extra ``wmimic train`` arguments (its run is then ``NAME-ARG...``). :func:`main` describes
the budget, the evaluations and the outputs.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import os
import pathlib
import subprocess
import sys
import time


PAPER = {"walk": (0.985, 61), "run": (0.951, 53), "backflip": (0.729, 72), "spinkick": (0.748, 67),
         "cartwheel": (0.804, 51)}
"""DeepMimic's Table 2 (humanoid): normalized return and samples [millions], transcribed from a secondary
source."""


STRIKE_EPISODES = 128
"""Episodes of a strike run's evaluations at least: the paper counts hits over at least 100."""


def _task(extra: list[str]) -> str | None:
    """The ``--task`` of a run's extra arguments (``--task=strike`` or ``--task``, ``strike``), or None."""
    words = " ".join(extra).replace("=", " ").split()
    return words[words.index("--task") + 1] if "--task" in words[:-1] else None


def _wmimic(*args: str) -> list[str]:
    return [sys.executable, "-m", "wmimic", *args]


def _clip(folder: str | None, name: str) -> str:
    """The clip of a skill: DeepMimic's ``humanoid3d_NAME.txt`` in ``folder``, else a wmimic clip ``NAME.npz``
    there (``wmimic retarget``'s output); without a folder the shipped clip ``humanoid3d_NAME`` (or ``NAME``), so
    that the checkpoints name a clip every install has."""
    if folder is None:
        from wmimic.motion import shipped_motions

        return f"humanoid3d_{name}" if f"humanoid3d_{name}" in shipped_motions() else name
    txt = os.path.join(folder, f"humanoid3d_{name}.txt")
    return txt if os.path.isfile(txt) else os.path.join(folder, f"{name}.npz")


def _run_all(cmds: dict[str, list[str]], logs: pathlib.Path) -> dict[str, int]:
    """Runs the commands at once, each logging to ``logs/NAME.log``; returns their exit codes."""
    with contextlib.ExitStack() as stack:
        procs = {name: subprocess.Popen(cmd, stdout=stack.enter_context(open(logs / f"{name}.log", "w")),
                                        stderr=subprocess.STDOUT)
                 for name, cmd in cmds.items()}
        return {name: p.wait() for name, p in procs.items()}


def main() -> int:
    """Trains the skills concurrently, one process each (the GPU's time per iteration is mostly outside the physics
    kernels, so several runs overlap), for the same wall-clock budget: what is left of ``--budget-s`` after a
    one-iteration warm-up run that fills Warp's kernel cache and ``--eval-reserve-s``. Then every run's ``best.pt``
    (picked by its evaluations during training) and ``last.pt`` are evaluated deterministically (``wmimic eval``:
    ``--episodes`` episodes of ``--seconds`` for a looping clip, the clip's length otherwise); ``best.pt`` is the
    one reported and exported as ``OUT/NAME.pt`` (``last.pt``'s normalized return is shown beside it), and
    ``OUT/skills.json`` holds every figure. Runs of a task get a second table of its metrics (at least ``STRIKE_EPISODES``, 128, episodes
    for the strike task: the paper counts hits over at least 100). ``--resume`` continues the runs already in
    ``OUT`` for the budget (no warm-up). Returns the exit status, 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("skills", nargs="+")
    ap.add_argument("--clips", default=None,
                    help="folder of DeepMimic humanoid3d_*.txt clips or wmimic .npz clips (default: the shipped clips)")
    ap.add_argument("--out", default="runs/skills")
    ap.add_argument("--budget-s", type=float, default=560.0, help="wall-clock for everything [s]")
    ap.add_argument("--eval-reserve-s", type=float, default=75.0, help="kept for the evaluations [s]")
    ap.add_argument("--episodes", type=int, default=64)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--train-args", default="--eval-every 40 --eval-envs 32 --eval-seconds 10 --save-every 10",
                    help="extra wmimic train arguments for every run")
    ap.add_argument("--resume", action="store_true", help="continue the runs in OUT")
    args = ap.parse_args()
    t0 = time.time()
    out = pathlib.Path(args.out)
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    skills = {}
    for spec in args.skills:
        name, _, extra = spec.partition(":")
        extra_args = [a for a in extra.split(",") if a]
        run = "-".join([name, *(a.lstrip("-").replace("=", "_") for a in extra_args)])
        skills[run] = (name, extra_args)
    first, first_extra = next(iter(skills.values()))
    if not args.resume:
        warm = _wmimic("train", "--motion", _clip(args.clips, first), "--iterations", "1",
                       "--num-envs", "64", "--eval-every", "1", "--eval-envs", "2", "--eval-seconds", "0.2", "--out",
                       str(out / "warmup"), "--no-progress", *first_extra)
        subprocess.run(warm, check=True, stdout=subprocess.DEVNULL)
    minutes = (args.budget_s - (time.time() - t0) - args.eval_reserve_s) / 60.0
    print(f"warm-up done after {time.time() - t0:.0f} s; training {len(skills)} runs for {minutes:.2f} min each",
          flush=True)
    train = {run: (["--out", str(out / run), "--resume"] if args.resume else
                   ["--motion", _clip(args.clips, name), "--out", str(out / run),
                    *args.train_args.split(), *extra])
             for run, (name, extra) in skills.items()}
    codes = _run_all({run: _wmimic("train", "--minutes", f"{minutes:.3f}", "--no-progress", *a)
                      for run, a in train.items()}, logs)
    evals = {}
    for which in ("best", "last"):
        cmds = {f"{run}.{which}": _wmimic("eval", "--checkpoint", str(out / run / f"{which}.pt"), "--episodes",
                                          str(max(args.episodes, STRIKE_EPISODES) if _task(extra) == "strike"
                                              else args.episodes),
                                          "--seconds", str(args.seconds), "--json",
                                          str(out / run / f"{which}.eval.json"))
                for run, (_, extra) in skills.items() if codes[run] == 0 and (out / run / f"{which}.pt").is_file()}
        _run_all(cmds, logs)
        for key in cmds:
            run = key.rsplit(".", 1)[0]
            path = out / run / f"{which}.eval.json"
            if path.is_file():
                res = json.loads(path.read_text())
                if "rows" in res:  # a library's table: its task's run over all clips, else the clips' mean
                    res = {**res["mean"], **res.get("library", {}), "clips": res["rows"]}
                evals.setdefault(run, {})[which] = res
    rows = []
    for run, (name, _) in skills.items():
        if run not in evals:
            rows.append({"run": run, "error": f"exit {codes[run]}, see logs/{run}.log"})
            continue
        which = "best" if "best" in evals[run] else "last"
        res = evals[run][which]
        last_nr = evals[run].get("last", {}).get("normalized_return", float("nan"))
        with open(out / run / "metrics.csv") as f:
            hist = list(csv.DictReader(f))

        from wmimic.checkpoint import load_checkpoint

        it = load_checkpoint(out / run / f"{which}.pt")["iteration"]
        row = hist[it - 1] if it > 0 else {"env_steps": 0, "wall_s": 0.0}
        subprocess.run(_wmimic("export", "--checkpoint", str(out / run / f"{which}.pt"), "--out",
                               str(out / f"{run}.pt")), check=True, stdout=subprocess.DEVNULL)
        rows.append({"run": run, "skill": name, **res, "checkpoint": which, "iteration": it,
                     "last_normalized_return": last_nr,
                     "samples_M": float(row["env_steps"]) / 1e6, "wall_min": float(row["wall_s"]) / 60,
                     "run_samples_M": float(hist[-1]["env_steps"]) / 1e6,
                     "run_wall_min": float(hist[-1]["wall_s"]) / 60,
                     "paper_normalized_return": PAPER.get(name, (None, None))[0],
                     "paper_samples_M": PAPER.get(name, (None, None))[1]})
    (out / "skills.json").write_text(json.dumps(rows, indent=2))
    print("| skill | samples [M] | train min | normalized return (last.pt) | paper (samples) | falls "
          "| body err world [m] | body err heading [m] | root drift mean / end [m] |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if "error" in r:
            print(f"| {r['run']} | {r['error']} |")
            continue
        paper = f"{r['paper_normalized_return']} ({r['paper_samples_M']} M)" if r["paper_normalized_return"] else ""
        print(f"| {r['run']} ({r['checkpoint']}.pt, it {r['iteration']}) | {r['samples_M']:.1f} | {r['wall_min']:.1f} | "
              f"{r['normalized_return']:.3f} ({r['last_normalized_return']:.3f}) | {paper} | {r['fall_rate']:.2f} | {r['body_pos_err_world']:.3f} | "
              f"{r['body_pos_err_heading']:.3f} | {r.get('root_pos_err', float('nan')):.2f} / {r['root_pos_err_final']:.2f} |")
    strikes = [r for r in rows if "goal_hit_rate" in r]
    if strikes:
        print("\n| skill | hit rate | time to hit [s] | gap before the hit [m] | falls | normalized imitation return |")
        print("|---|---|---|---|---|---|")
        for r in strikes:
            print(f"| {r['run']} | {r['goal_hit_rate']:.3f} ({r['episodes']} episodes) | {r['goal_hit_time_s']:.2f} | "
                  f"{r['goal_distance']:.3f} | {r['fall_rate']:.2f} | {r['normalized_imitation_return']:.3f} |")
    tasks = [r for r in rows if "goal_heading_err" in r]
    if tasks:
        print("\n| skill | heading err [rad] | time within 1 rad | speed along target / target [m/s] | falls "
              "| body err heading [m] |")
        print("|---|---|---|---|---|---|")
        for r in tasks:
            print(f"| {r['run']} | {r['goal_heading_err']:.3f} | {r['goal_within_1rad']:.3f} | "
                  f"{r['goal_speed']:.2f} / {r['goal_target_speed']:.2f} | {r['fall_rate']:.2f} | "
                  f"{r['body_pos_err_heading']:.3f} |")
    print(f"total {time.time() - t0:.0f} s on {os.environ.get('WMIMIC_CARD', 'this machine')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

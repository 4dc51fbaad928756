"""Learning curves of training runs (``wmimic plot``): the columns of each run's ``metrics.csv`` against samples and
against training wall-clock, several runs on one figure (matplotlib, drawn without a display)."""

from __future__ import annotations

import csv
import math
import os
import pathlib

PANELS = (
    ("episode_return", "episode return"),
    ("reward", "mean reward per step (1 at most)"),
    ("episode_length", "episode length [steps]"),
    ("fall_rate", "worlds that fell in the iteration"),
)
"""(column, axis label) of the curves drawn, in order; ``eval_*`` columns, when a run has them, follow."""


def read_metrics(run_dir: str | os.PathLike) -> dict[str, list[float]]:
    """The numeric columns of ``RUN_DIR/metrics.csv`` (empty cells and text become NaN)."""
    path = pathlib.Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file (is {run_dir} a run directory of wmimic train?)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no iterations logged yet")
    for key in ("env_steps", "steps_per_s"):
        if key not in rows[0]:
            raise ValueError(f"{path}: no column {key!r}: not a metrics.csv of wmimic train")

    def number(text):
        try:
            return float(text)
        except (TypeError, ValueError):
            return math.nan

    cols = {k: [number(r[k]) for r in rows] for k in rows[0]}
    if "wall_s" not in cols:  # runs of wmimic 0.1.0 before the column: the iterations' own times, summed
        steps = [0.0, *cols["env_steps"]]
        times = [(b - a) / r for a, b, r in zip(steps, steps[1:], cols["steps_per_s"])]
        cols["wall_s"] = [sum(times[: i + 1]) for i in range(len(times))]
    return cols


def plot_runs(run_dirs: list[str | os.PathLike], out: str | os.PathLike, smooth: int = 1) -> dict:
    """Draws the curves of every run in ``run_dirs`` to ``out`` (PNG, SVG or PDF by extension), one row per metric,
    samples on the left, wall-clock on the right; ``smooth`` averages each curve over that many iterations.
    Returns what was drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {str(d): read_metrics(d) for d in run_dirs}
    evals = sorted({k for cols in runs.values() for k in cols if k.startswith("eval_")})
    panels = [p for p in PANELS if any(p[0] in cols for cols in runs.values())] + [(k, k) for k in evals]
    fig, axes = plt.subplots(len(panels), 2, figsize=(11, 2.6 * len(panels)), squeeze=False, sharex="col")
    for name, cols in runs.items():
        label = pathlib.Path(name).name or name
        samples = [x / 1e6 for x in cols["env_steps"]]
        minutes = [x / 60.0 for x in cols["wall_s"]]
        for row, (key, ylabel) in enumerate(panels):
            if key not in cols:
                continue
            sparse = key.startswith("eval_")  # evaluations: their own rows only, each drawn as a point
            y = cols[key] if sparse else _moving_average(cols[key], smooth)
            keep = [i for i, v in enumerate(y) if math.isfinite(v)] if sparse else range(len(y))
            for col, x in enumerate((samples, minutes)):
                ax = axes[row][col]
                ax.plot([x[i] for i in keep], [y[i] for i in keep], label=label, linewidth=1.2,
                        marker="o" if sparse else None, markersize=3)
                ax.set_ylabel(ylabel)
                ax.grid(alpha=0.3)
    axes[-1][0].set_xlabel("samples [millions]")
    axes[-1][1].set_xlabel("training wall-clock [min]")
    axes[0][0].legend(loc="best", fontsize="small")
    fig.tight_layout()
    fig.savefig(os.fspath(out), dpi=80)
    plt.close(fig)
    return {"path": os.fspath(out), "runs": list(runs), "panels": [p[0] for p in panels],
            "iterations": {k: len(v["env_steps"]) for k, v in runs.items()}}


def _moving_average(values: list[float], n: int) -> list[float]:
    """Mean of the last ``n`` finite values at each point (NaN where there is none)."""
    out = []
    for i in range(len(values)):
        window = [v for v in values[max(0, i - n + 1) : i + 1] if math.isfinite(v)]
        out.append(sum(window) / len(window) if window else math.nan)
    return out

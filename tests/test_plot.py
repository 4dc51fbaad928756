"""wmimic plot: what each panel draws, read back from the figure."""

from __future__ import annotations

import csv
import math

import matplotlib.figure

from wmimic.plot import plot_runs


def _write_run(path, n, evals):
    """A metrics.csv of ``n`` iterations whose eval columns hold a value only at the iterations in ``evals``."""
    path.mkdir()
    with open(path / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["iteration", "env_steps", "steps_per_s", "wall_s", "episode_return", "eval_fall_rate"])
        for i in range(1, n + 1):
            w.writerow([i, 1000 * i, 100.0, 10.0 * i, 0.5 * i, evals.get(i, "")])


def test_a_single_evaluation_is_drawn_as_a_point(tmp_path, monkeypatch):
    _write_run(tmp_path / "run", 6, {4: 0.25})
    drawn = {}

    def keep(fig, *args, **kwargs):  # the figure as it is saved
        for ax in fig.axes:
            for line in ax.get_lines():
                drawn.setdefault(ax.get_ylabel(), []).append((list(line.get_xdata()), list(line.get_ydata()),
                                                              line.get_marker()))

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    info = plot_runs([tmp_path / "run"], tmp_path / "out.png")
    assert info["panels"] == ["episode_return", "eval_fall_rate"]
    # samples (millions) on the left, minutes on the right: iteration 4 is 4000 samples and 40 s
    assert drawn["eval_fall_rate"] == [([0.004], [0.25], "o"), ([40 / 60], [0.25], "o")]
    x, y, _ = drawn["episode return"][0]
    assert len(x) == 6 and not any(math.isnan(v) for v in y)

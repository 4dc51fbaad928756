"""A task defined here, in one class and one TASKS entry, with no edit anywhere else: ``wmimic train`` gets its
``--task`` choice and option flag, ``wmimic eval`` its metric, ``wmimic play`` its sphere in the USD file."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
import warp as wp
from conftest import DEVICE

from wmimic.tasks import TASKS
from wmimic.tasks.base import Task, option
from wmimic.usd import Sphere


@dataclasses.dataclass(frozen=True)
class RootHeightOptions:
    height: float = option(0.9, "the root height to hold [m]", low=0.3, high=1.5)


class RootHeightTask(Task):
    """Hold the root at a height."""

    name = "root_height"
    Options = RootHeightOptions
    METRICS = ("height_err",)

    def __init__(self, env, options: dict):
        super().__init__(env, options)
        self._err = torch.zeros(env.num_envs, device=env.torch_device)

    @property
    def goal_dim(self) -> int:
        return 1

    def _root_pos(self) -> torch.Tensor:
        return wp.to_torch(self.env.d.xpos)[:, self.env.root]

    def reward(self) -> torch.Tensor:
        self._err = (self._root_pos()[:, 2] - self.options.height).abs()
        return torch.exp(-10.0 * self._err ** 2)

    def observe(self, obs: wp.array, col0: int):
        wp.to_torch(obs)[:, col0] = self.options.height - self._root_pos()[:, 2]

    def metrics(self):
        return {"height_err": self._err.clone()}, None

    def goal_frames(self) -> dict[str, torch.Tensor]:
        target = self._root_pos().clone()
        target[:, 2] = self.options.height
        return {"target": target}

    def visuals(self, goals: dict, xpos) -> list:
        return [Sphere(goals["target"], np.zeros(goals["target"].shape[:2], dtype=bool), 0.05)]

    def describe_visuals(self) -> str:
        return "the target height as a small sphere"


def _main(capsys, *argv):
    from wmimic.cli import main

    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.slow
def test_a_task_in_one_class_trains_evaluates_and_plays(tmp_path, monkeypatch, capsys):
    from pxr import Usd, UsdGeom

    monkeypatch.setitem(TASKS, "root_height", RootHeightTask)
    run = tmp_path / "run"
    code, out, err = _main(capsys, "train", "--task", "root_height", "--root-height-height", "1.0", "--iterations",
                           "1", "--num-envs", "4", "--eval-every", "1", "--eval-envs", "2", "--eval-seconds", "0.2",
                           "--device", DEVICE, "--no-progress", "--out", str(run))
    assert code == 0, err
    assert "task root_height: Hold the root at a height." in out
    config = json.loads((run / "config.json").read_text())
    assert config["env"]["task"] == "root_height" and config["env"]["task_options"] == {"height": 1.0}
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "eval_height_err" in header

    code, out, err = _main(capsys, "eval", "--checkpoint", str(run / "last.pt"), "--episodes", "2", "--seconds",
                           "0.2", "--device", DEVICE, "--json", str(tmp_path / "e.json"))
    assert code == 0, err
    res = json.loads((tmp_path / "e.json").read_text())
    assert res["task"] == "root_height" and 0.0 < res["height_err"] < 1.0  # the humanoid's root stands near 0.9 m

    usd = tmp_path / "p.usda"
    code, out, err = _main(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--seconds",
                           "0.2", "--device", DEVICE)
    assert code == 0, err
    assert "and the target height as a small sphere" in out
    stage = Usd.Stage.Open(str(usd))
    sphere = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/target_sphere")).GetOrderedXformOps()[0].Get(3)
    root = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/sim/root")).GetOrderedXformOps()[0].Get(3)
    assert sphere[2] == pytest.approx(1.0) and sphere[0] == pytest.approx(root[0]) and sphere[1] == \
        pytest.approx(root[1])


def test_a_task_s_options_are_checked_before_anything_runs(tmp_path, monkeypatch, capsys):
    """The option's range is checked as the command line is read: nothing trains, no run folder is made; the help
    lists the task and its flag."""
    monkeypatch.setitem(TASKS, "root_height", RootHeightTask)
    with pytest.raises(SystemExit) as e:
        _main(capsys, "train", "--task", "root_height", "--root-height-height", "3", "--out", str(tmp_path / "r"))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert ("argument --root-height-height: task root_height: task_options.height: '3', expected a number >= 0.3 "
            "and <= 1.5") in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit):
        _main(capsys, "train", "--help")
    out = capsys.readouterr().out
    assert "root_height" in out and "--root-height-height X" in out and "the root height to hold [m]" in out
    with pytest.raises(ValueError, match=r"task root_height: task_options.height: 0.1, expected a number >= 0.3"):
        from wmimic.env import EnvConfig, ImitationEnv

        ImitationEnv(EnvConfig(num_envs=1, task="root_height", task_options={"height": 0.1}), device=DEVICE)

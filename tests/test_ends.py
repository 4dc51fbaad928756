"""One meaning of an episode's end: training, ``wmimic eval`` and ``wmimic play`` end a world's episode by the same
termination and report the same reason and time."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEVICE
from test_env import _clip
from test_train import _cfg

from wmimic import env as env_mod
from wmimic.evaluation import end_summary, evaluate, rollout
from wmimic.kernels.env import EndKind
from wmimic.motion import Termination
from wmimic.train import train

DT = 1.0 / 30.0


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A policy of one iteration on a 0.5 s clip of the walk that does not loop (root-rotation failure on, the
    humanoid's fall set: every body but the feet)."""
    tmp = tmp_path_factory.mktemp("ends")
    clip = _clip(tmp, loop="none", seconds=0.5, termination=Termination(root_rot_fail=True))
    train(_cfg(tmp / "run", 1, motion=clip), progress=False)
    return tmp / "run" / "last.pt"


def _perturbed(monkeypatch):
    """After the physics of control step 3 of an episode, world 0's root drops to 5 cm (its pelvis in the floor: a
    contact); after step 5, world 1's root turns 180 degrees about the vertical (no contact: the root-rotation
    failure); after step 7, world 2's first hinge angle is NaN. World 3 is left alone."""
    substeps = env_mod.ImitationEnv._substeps

    def perturbed(self):
        substeps(self)
        steps = self._steps.cpu().numpy()  # steps the episode had taken before this one
        qpos = self.d.qpos.numpy().copy()
        if steps[0] == 2:
            qpos[0, 2] = 0.05
        if steps[1] == 4:
            w, x, y, z = qpos[1, 3:7]
            qpos[1, 3:7] = (-z, -y, x, w)  # (0, 0, 0, 1) * q: half a turn about z
        if steps[2] == 6:
            qpos[2, 7] = np.nan
        self.d.qpos.assign(qpos)

    monkeypatch.setattr(env_mod.ImitationEnv, "_substeps", perturbed)


@pytest.mark.parametrize("seconds, last", [(1.0, EndKind.CLIP_END), (0.3, EndKind.TIME_LIMIT)])
def test_play_and_eval_report_the_same_end_for_each_kind(checkpoint, monkeypatch, seconds, last):
    """Each world driven into one kind of end; world 3 runs to the end of the 0.5 s clip, or to a 0.3 s time
    limit. ``evaluate`` (whose worlds restart) and ``rollout`` (whose worlds play on) give the same lines."""
    _perturbed(monkeypatch)
    ev = evaluate(checkpoint, episodes=4, device=DEVICE, seconds=seconds)
    play = rollout(checkpoint, num_envs=4, seconds=seconds, device=DEVICE)
    kinds = [e.kind for e in play["ends"]]
    assert kinds == [EndKind.CONTACT, EndKind.ROOT_ROTATION, EndKind.NOT_FINITE, last]
    ends = play["ends"]
    assert ends[0].body and ends[0].body not in ("right_ankle", "left_ankle")  # a body of the fall set
    if DEVICE == "cpu":  # MuJoCo's physics: the contact of the perturbed state is found in the step that made it
        assert [e.time_s for e in ends[:3]] == pytest.approx([3 * DT, 5 * DT, 7 * DT])
    assert ends[1].root_angle_deg == pytest.approx(180.0, abs=20.0)
    assert ends[3].time_s == pytest.approx(0.5 if last == EndKind.CLIP_END else 0.3, abs=DT / 2)
    assert [e.describe() for e in ends if e.kind != EndKind.TIME_LIMIT] == ev["episode_ends"]
    assert end_summary(ends) == ev["ends"]
    assert play["falls"] == 3 and ev["fall_rate"] == 0.75
    assert ev["episode_ends"][1].startswith("world 1: root rotation 1") and ev["episode_ends"][1].endswith("at 0.17 s")


def test_play_prints_why_each_world_ended(checkpoint, monkeypatch, tmp_path, capsys):
    """``wmimic play`` prints a line per world that ended before the time limit, as ``wmimic eval`` does."""
    from wmimic.cli import main

    _perturbed(monkeypatch)
    assert main(["play", "--checkpoint", str(checkpoint), "--num-envs", "4", "--seconds", "1", "--device", DEVICE,
                 "--usd", str(tmp_path / "p.usda")]) == 0
    played = capsys.readouterr().out
    assert main(["eval", "--checkpoint", str(checkpoint), "--episodes", "4", "--seconds", "1", "--device", DEVICE,
                 "--json", str(tmp_path / "e.json")]) == 0
    evaluated = capsys.readouterr().out
    lines = [line.strip() for line in played.splitlines() if line.strip().startswith("world ")]
    assert len(lines) == 4 and "(3 fell)" in played
    assert lines[0].startswith("world 0: contact of ") and lines[2].startswith("world 2: state not finite at 0.23")
    assert lines[3] == "world 3: end of the clip at 0.50 s"
    assert lines == [line.strip() for line in evaluated.splitlines() if line.strip().startswith("world ")]


def test_play_reports_a_fall_after_the_clip_s_end(checkpoint, monkeypatch):
    """A world whose episode ended at the clip's end and that then falls as it plays on: its end stays the clip's
    (not a fall, as in eval) and the later fall is reported beside it."""
    substeps = env_mod.ImitationEnv._substeps

    def late_drop(self):
        substeps(self)
        qpos = self.d.qpos.numpy().copy()
        if self._steps.cpu().numpy()[0] == 20:  # after the 0.5 s clip's 15 steps
            qpos[0, 2] = 0.05
        self.d.qpos.assign(qpos)

    monkeypatch.setattr(env_mod.ImitationEnv, "_substeps", late_drop)
    play = rollout(checkpoint, num_envs=1, seconds=1.0, device=DEVICE)
    assert play["ends"][0].kind == EndKind.CLIP_END and play["falls"] == 0
    later = play["later_falls"][0]
    assert later is not None and later.kind == EndKind.CONTACT
    if DEVICE == "cpu":
        assert later.time_s == pytest.approx(21 * DT)

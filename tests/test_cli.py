"""The wmimic command line, end to end."""

from __future__ import annotations

import pathlib
import signal
import subprocess
import sys
import time

import pytest
from conftest import DEEPMIMIC, needs_deepmimic


def _run(*args):
    return subprocess.run([sys.executable, "-m", "wmimic", *args], capture_output=True, text=True, timeout=300)


def test_help_lists_commands():
    r = _run("--help")
    assert r.returncode == 0
    assert "play-motion" in r.stdout


def test_play_motion_default():
    r = _run("play-motion", "--device", "cpu", "--seconds", "2")
    assert r.returncode == 0, r.stderr
    assert "motion walk" in r.stdout and "played 61 frames" in r.stdout
    travelled = float(r.stdout.split("root travelled ")[1].split(" m")[0])
    assert travelled > 1.0


@needs_deepmimic
def test_play_deepmimic_clip():
    r = _run("play-motion", "--device", "cpu", "--motion", str(DEEPMIMIC / "motions" / "humanoid3d_run.txt"))
    assert r.returncode == 0, r.stderr
    assert "motion humanoid3d_run" in r.stdout


@pytest.mark.slow
def test_bad_inputs_give_clear_errors(tmp_path):
    r = _run("play-motion", "--device", "cpu", "--motion", "sprint")
    assert r.returncode == 2 and "unknown motion 'sprint'" in r.stderr
    bad = tmp_path / "bad.txt"
    bad.write_text('{"Loop": "wrap", "Frames": [[1, 2, 3]]}')
    r = _run("play-motion", "--device", "cpu", "--motion", str(bad))
    assert r.returncode == 2 and "bad.txt: frame 0 has 3 values, expected 44" in r.stderr


@pytest.mark.parametrize("argv, message", [
    (["train", "--num-envs", "0"], "argument --num-envs: must be at least 1, got 0"),
    (["train", "--iterations", "0"], "argument --iterations: must be at least 1, got 0"),
    (["train", "--iterations", "-5"], "argument --iterations: must be at least 1, got -5"),
    (["train", "--minutes", "0"], "argument --minutes: must be greater than 0, got 0"),
    (["train", "--time-limit", "nan"], "argument --time-limit: must be a finite number, got nan"),
    (["train", "--seed", "-1"], "argument --seed: must be at least 0, got -1"),
    (["train", "--nproc", "0"], "argument --nproc: must be at least 1, got 0"),
    (["play", "--checkpoint", "walk", "--usd", "x.usda", "--seconds", "-1"],
     "argument --seconds: must be greater than 0, got -1"),
    (["play", "--checkpoint", "walk", "--usd", "x.usda", "--num-envs", "0"],
     "argument --num-envs: must be at least 1, got 0"),
    (["play-motion", "--fps", "0"], "argument --fps: must be greater than 0, got 0"),
    (["eval", "--checkpoint", "walk", "--episodes", "0"], "argument --episodes: must be at least 1, got 0"),
    (["eval", "--checkpoint", "walk", "--seconds", "inf"], "argument --seconds: must be a finite number, got inf"),
    (["render", "--usd", "a.usda", "--png", "a.png", "--frame", "-2"], "argument --frame: must be at least 0"),
    (["train", "--num-envs", "many"], "argument --num-envs: expected an integer, got 'many'"),
])
def test_numeric_options_are_checked_at_parse_time(argv, message, capsys, tmp_path, monkeypatch):
    from wmimic.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [], "a refused command wrote files"


@pytest.mark.slow
def test_version_and_defaults_in_help():
    r = _run("--version")
    assert r.returncode == 0 and r.stdout.startswith("wmimic ")
    train = _run("train", "--help").stdout
    assert "(default: 20.0)" in train and "(default: 0)" in train  # --time-limit, --seed
    play = _run("play", "--help").stdout
    assert "(default: 5.0)" in play and "(default: 1)" in play  # --seconds, --num-envs
    evaluate = _run("eval", "--help").stdout
    assert "(default: 16)" in evaluate  # --episodes
    assert "(default: 30.0)" in _run("play-motion", "--help").stdout  # --fps
    assert "render" in _run("--help").stdout


@pytest.mark.slow
def test_failed_train_leaves_no_run_folder(tmp_path):
    r = _run("train", "--device", "cpu", "--motion", "sprint", "--out", str(tmp_path / "run"))
    assert r.returncode == 2 and "unknown motion 'sprint'" in r.stderr
    assert not (tmp_path / "run").exists()
    r = _run("train", "--device", "cpu", "--out", str(tmp_path / "none"), "--resume")
    assert r.returncode == 2 and "no such file" in r.stderr
    assert not (tmp_path / "none").exists()


@pytest.mark.slow
def test_bad_clip_messages(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"hello")
    r = _run("play-motion", "--device", "cpu", "--motion", str(junk))
    assert r.returncode == 2 and "junk.npz: not a wmimic clip" in r.stderr and "pickle" not in r.stderr
    chain = str(pathlib.Path(__file__).parent / "models" / "chain.xml")
    r = _run("play-motion", "--device", "cpu", "--model", chain, "--seconds", "0.1")
    assert r.returncode == 2, r.stderr
    assert "no shipped clip is made for the character 'chain'; give one with --motion" in r.stderr
    r = _run("play-motion", "--device", "cpu", "--model", chain, "--motion", "walk", "--seconds", "0.1")
    assert r.returncode == 2, r.stderr
    assert "the clip was made for character 'humanoid'; this model is 'chain'" in r.stderr


@pytest.mark.slow
def test_ctrl_c_stops_training_cleanly_and_resumes(tmp_path, capsys):
    """SIGINT mid-run: no traceback, exit status 130, a last.pt of a whole iteration that matches metrics.csv, a
    message naming the resume command, and the resume goes on from there."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "wmimic", "train", "--device", "cpu", "--num-envs", "4", "--iterations", "100000",
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if (out / "metrics.csv").is_file() and len((out / "metrics.csv").read_text().splitlines()) >= 3:
            break
        time.sleep(0.2)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    assert "--resume" in stderr and "holds iteration" in stderr
    from wmimic.checkpoint import load_checkpoint

    saved = load_checkpoint(out / "last.pt")["iteration"]
    rows = (out / "metrics.csv").read_text().splitlines()[1:]
    assert saved >= 2 and len(rows) == saved and rows[-1].startswith(f"{saved},")
    assert list(out.glob(".*tmp*")) == []
    from wmimic.cli import main

    assert main(["train", "--out", str(out), "--resume", "--iterations", str(saved + 1), "--no-progress"]) == 0
    assert load_checkpoint(out / "last.pt")["iteration"] == saved + 1
    capsys.readouterr()
    assert main(["train", "--out", str(out), "--resume", "--iterations", str(saved)]) == 2
    assert f"is at iteration {saved + 1} already" in capsys.readouterr().err


@pytest.mark.slow
def test_plot_of_two_runs(tmp_path, capsys):
    """A 2-iteration training, resumed to 3, and a second run: one figure with both, whose run folder is read back.
    In one process (main), as the other training tests: the command line's own parsing is tested by _run above."""
    from PIL import Image

    from wmimic.cli import main

    for name, iterations in (("a", "2"), ("b", "1")):
        assert main(["train", "--device", "cpu", "--num-envs", "2", "--iterations", iterations, "--out",
                     str(tmp_path / name), "--no-progress"]) == 0
    assert main(["train", "--out", str(tmp_path / "a"), "--resume", "--iterations", "3", "--no-progress"]) == 0
    rows = (tmp_path / "a" / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    wall = [float(row.split(",")[header.index("wall_s")]) for row in rows[1:]]
    assert len(wall) == 3 and wall[0] > 0 and wall[0] < wall[1] < wall[2], "wall_s must grow over the resume"
    out = tmp_path / "curves.png"
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "a (3 iterations), " in stdout and "b (1 iterations)" in stdout
    width, height = Image.open(out).size
    assert width > 600 and height > 600
    r = _run("plot", str(tmp_path / "nothing"))
    assert r.returncode == 2 and "metrics.csv: no such file" in r.stderr


@pytest.mark.slow
def test_train_options_of_termination_observation_and_evaluation(tmp_path):
    """The options reach the run's configuration, the environment that trains and the evaluation that writes
    best.pt; a body that is not the character's is refused, naming it."""
    from wmimic.checkpoint import load_checkpoint
    from wmimic.cli import main

    out = tmp_path / "run"
    assert main(["train", "--device", "cpu", "--num-envs", "2", "--iterations", "2", "--obs", "deepmimic",
                 "--fall-contacts", "root,chest,neck", "--root-rot-fail", "off", "--eval-every", "1",
                 "--eval-envs", "2", "--eval-seconds", "0.2", "--out", str(out), "--no-progress"]) == 0
    env = load_checkpoint(out / "last.pt")["config"]["env"]
    assert env["obs"] == "deepmimic" and tuple(env["fall_contacts"]) == ("root", "chest", "neck")
    assert env["root_rot_fail"] is False
    assert load_checkpoint(out / "best.pt")["eval"]["iteration"] in (1, 2)
    header = (out / "metrics.csv").read_text().splitlines()[0]
    assert "eval_normalized_return" in header and "eval_root_pos_err" in header
    r = _run("train", "--device", "cpu", "--fall-contacts", "root,hand", "--out", str(tmp_path / "bad"))
    assert r.returncode == 2 and "fall_contacts: no bodies ['hand']" in r.stderr
    r = _run("train", "--device", "cpu", "--root-rot-fail", "maybe", "--out", str(tmp_path / "bad"))
    assert r.returncode == 2 and "expected on or off, got 'maybe'" in r.stderr


@pytest.mark.slow
def test_check_reports_a_model_and_its_steps_beside_mujoco(tmp_path):
    """wmimic check on the tendon test model: what put_model built (contact slots by geom types, rows by kind) and
    20 steps beside mj_step (qpos within 1e-4 of MuJoCo's); a model with the RK4 integrator is refused naming the
    option, and an MJCF MuJoCo cannot compile names the file."""
    import json

    from conftest import TESTS

    out = tmp_path / "check.json"
    r = _run("check", "--model", str(TESTS / "models" / "tendon.xml"), "--steps", "20", "--worlds", "2",
             "--device", "cpu", "--json", str(out))
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["model"] == "tendon" and res["constraint_rows"]["limit"] == 2 * 6 + 2 * 4  # 6 hinges, 4 tendons
    assert res["contact_slots"]["plane - capsule"] == 2 * 5 and "capsule - capsule" in res["contact_slots"]
    assert max(res["mujoco"]["qpos_diff"].values()) < 1e-4
    assert "qpos within" in r.stdout and "PD targets: 6 (none)" in r.stdout
    refused = tmp_path / "refused.xml"
    refused.write_text('<mujoco><option integrator="RK4"/><worldbody><body><freejoint/><geom size=".1"/></body>'
                       '</worldbody></mujoco>')
    r = _run("check", "--model", str(refused), "--device", "cpu")
    assert r.returncode == 2 and 'option integrator="RK4": wmimic steps with the Euler and implicitfast' in r.stderr
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><geom type='capsule' size='0.1'/></worldbody></mujoco>")
    r = _run("check", "--model", str(broken), "--device", "cpu")
    assert r.returncode == 2 and "broken.xml: MuJoCo could not compile this MJCF" in r.stderr


def test_check_controls_stay_in_the_middle_of_ctrlrange():
    """wmimic check's random controls: within the middle 20% of a limited actuator's ctrlrange, 0 for an actuator
    without limits, and the same float32 numbers that wmimic's ctrl array holds."""
    import mujoco
    import numpy as np

    from wmimic.check import random_controls

    mjm = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="j" axis="1 0 0"/><geom size=".1"/></body></worldbody><actuator>'
        '<motor joint="j" ctrlrange="0 2"/><motor joint="j" ctrllimited="false"/></actuator></mujoco>')
    u = random_controls(mjm, 500, np.random.default_rng(0))
    assert u.shape == (500, 2) and np.all(u[:, 1] == 0.0)
    assert 0.8 <= u[:, 0].min() < 0.82 and 1.18 < u[:, 0].max() <= 1.2
    np.testing.assert_array_equal(u, u.astype(np.float32))


def test_play_lists_the_shipped_policies(capsys):
    """Each shipped policy with its clip, task and where it was trained, read from its file."""
    from wmimic.cli import main

    assert main(["play", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    walk = next(line for line in lines if line.startswith("walk "))
    assert "humanoid3d_walk" in walk and "cuda" in walk and "23.3M" in walk and "normalized return 0.953" in walk
    assert any(line.startswith("walk_heading ") and " heading " in line and " cpu " in line for line in lines)
    spinkick = next(line for line in lines if line.startswith("spinkick "))
    assert "humanoid3d_spinkick" in spinkick and "cuda" in spinkick and "50.3M" in spinkick
    run = next(line for line in lines if line.startswith("run "))
    assert "humanoid3d_run" in run and "cuda" in run and "52.4M" in run
    cartwheel = next(line for line in lines if line.startswith("cartwheel "))
    assert "humanoid3d_cartwheel" in cartwheel and "cuda" in cartwheel and "36.7M" in cartwheel
    punch = next(line for line in lines if line.startswith("punch_strike "))
    assert "humanoid3d_punch" in punch and " strike " in punch and "cuda" in punch and "26.5M" in punch

"""The wmimic command line, end to end."""

from __future__ import annotations

import subprocess
import sys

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


def test_bad_inputs_give_clear_errors(tmp_path):
    r = _run("play-motion", "--device", "cpu", "--motion", "sprint")
    assert r.returncode == 2 and "unknown motion 'sprint'" in r.stderr
    bad = tmp_path / "bad.txt"
    bad.write_text('{"Loop": "wrap", "Frames": [[1, 2, 3]]}')
    r = _run("play-motion", "--device", "cpu", "--motion", str(bad))
    assert r.returncode == 2 and "bad.txt: frame 0 has 3 values, expected 44" in r.stderr

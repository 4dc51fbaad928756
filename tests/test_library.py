"""A motion library: one policy, several clips of one character (``wmimic train --motion DIR`` or a comma list);
each world follows its own clip, drawn more often the more that clip fails, and training resumes exactly."""

from __future__ import annotations

import csv
import dataclasses
import shutil

import numpy as np
import pytest
import torch
import warp as wp
from conftest import DEVICE, train_with_a_break

import wmimic
from wmimic.checkpoint import TrainingError, load_checkpoint
from wmimic.cli import main
from wmimic.config import TrainConfig
from wmimic.env import EnvConfig, ImitationEnv
from wmimic.motion import MotionError, MotionLibrary, load_clips, motion_path
from wmimic.ppo import PPOConfig
from wmimic.train import train

LIBRARY = "humanoid3d_walk,humanoid3d_run"


def test_library_reference_follows_each_worlds_clip():
    """World i of a library gets clip clip[i]'s reference, as that clip alone gives it (whose interpolation
    tests/test_reference.py checks against numpy), wraps and cycle transforms included."""
    m = wmimic.put_model(wmimic.load_mjcf(wmimic.character_file("")), device=DEVICE)
    lib = load_clips(LIBRARY, m)
    assert isinstance(lib, MotionLibrary) and lib.names == ["humanoid3d_walk", "humanoid3d_run"]
    clip = np.array([0, 1, 1, 0, 1], dtype=np.int32)
    time = np.array([0.1, 0.3, 1.7, 2.9, 5.05], dtype=np.float32)  # the last three past a cycle's end
    d = wmimic.make_data(m, len(clip))
    wmimic.reference_state(m, d, lib, wp.array(time, dtype=float, device=DEVICE),
                           wp.array(clip, dtype=int, device=DEVICE))
    for c, motion in enumerate(lib.clips):
        one = wmimic.make_data(m, len(clip))
        wmimic.reference_state(m, one, motion, wp.array(time, dtype=float, device=DEVICE))
        rows = clip == c
        np.testing.assert_allclose(d.qpos.numpy()[rows], one.qpos.numpy()[rows], rtol=0, atol=1e-6)
        np.testing.assert_allclose(d.qvel.numpy()[rows], one.qvel.numpy()[rows], rtol=0, atol=1e-5)
    with pytest.raises(ValueError, match="a library of 2 clips needs each world's clip"):
        wmimic.reference_state(m, d, lib, wp.array(time, dtype=float, device=DEVICE))


def test_library_refuses_mixed_characters():
    m = wmimic.put_model(wmimic.load_mjcf(wmimic.character_file("")), device=DEVICE)
    walk = load_clips("humanoid3d_walk", m)
    with pytest.raises(MotionError, match=r"one character; these are for \['humanoid', 'other'\]"):
        MotionLibrary((walk, dataclasses.replace(walk, character="other")))


def test_library_clips_keep_their_own_termination(tmp_path):
    """Each world ends as its clip says: a clip without contact falls and without the root-rotation failure (as a
    manifest's overrides give it) never ends in a fall, while the same frames with the character's fall set do,
    under the same large random actions."""
    shutil.copy(motion_path("humanoid3d_walk"), tmp_path / "walk.npz")
    manifest = tmp_path / "lib.toml"
    manifest.write_text('[[clip]]\nfile = "walk.npz"\n\n[[clip]]\nfile = "humanoid3d_walk"\nfall_contacts = []\n'
                        'root_rot_fail = false\n')
    env = ImitationEnv(EnvConfig(motion=str(manifest), num_envs=64), device=DEVICE, seed=4)
    assert env.terminations[1].fall_contacts == () and not env.terminations[1].root_rot_fail
    assert env.terminations[0].root_rot_fail and "chest" in env.terminations[0].fall_contacts
    env.reset()
    rng = np.random.default_rng(1)
    falls = np.zeros(2)
    for _ in range(40):
        clips = env.clip_of_worlds().cpu().numpy()
        _, _, _, info = env.step(torch.as_tensor(rng.normal(size=(64, env.action_dim)) * 3, dtype=torch.float32,
                                                 device=env.torch_device))
        falls += np.bincount(clips[info["fall"].cpu().numpy()], minlength=2)
    assert falls[0] > 5 and falls[1] == 0, falls
    manifest.write_text('[[clip]]\nfile = "walk.npz"\nfall_contacts = ["tail"]\n')
    with pytest.raises(MotionError, match=r"clip walk\.npz: field 'fall_contacts' names \['tail'\]"):
        load_clips(str(manifest), env.m)
    manifest.write_text('[[clip]]\nfile = "walk.npz"\nroot_rot_fail = "no"\n')
    with pytest.raises(MotionError, match=r"field 'root_rot_fail' is 'no', expected true or false"):
        load_clips(str(manifest), env.m)


def test_library_draws_clips_and_phases_by_their_failures():
    """A restart draws each world's (clip, start phase bin) with chance half uniform over the bins and half in
    proportion to the failure rate (falls + 1) / (episodes + 2) of the episodes that started there; the counts come
    from the episodes that end, per clip and bin."""
    env = ImitationEnv(EnvConfig(motion=LIBRARY, num_envs=400), device=DEVICE, seed=3)
    nbin = env.PHASE_BINS
    assert nbin == 8
    env.reset()
    env._clip_episodes.fill_(10.0)
    falls = torch.zeros(2, nbin, dtype=torch.float64)
    falls[1] = 8.0
    env._clip_falls.copy_(falls.flatten())
    # by hand: rates 1/12 (walk's bins) and 9/12 (run's), shares 0.1 and 0.9, clip weights 0.25 + 0.05, 0.25 + 0.45
    np.testing.assert_allclose(env.clip_weights().cpu().numpy(), [0.3, 0.7], rtol=1e-12)
    env.reset()
    share = float((env.clip_of_worlds() == 1).double().mean())
    assert abs(share - 0.7) < 0.07, share  # 400 draws: 3 standard deviations
    falls.zero_()
    falls[0, 3] = 10.0
    env._clip_falls.copy_(falls.flatten())
    # by hand: 15 bins at 1/12 and one (walk's bin 3) at 11/12; that one's chance 0.5 / 16 + 0.5 (11/12) / (26/12)
    expect = 0.5 / 16 + 0.5 * 11 / 26
    assert float(env.cell_weights()[3]) == pytest.approx(expect, rel=1e-12)
    env.reset()
    walk = env.clip_of_worlds().cpu().numpy() == 0
    t0 = env._t0.cpu().numpy()
    duration = env.clips.clips[0].duration
    in_bin3 = walk & (t0 >= 3 / 8 * duration) & (t0 < 4 / 8 * duration)
    assert abs(in_bin3.mean() - expect) < 0.065, in_bin3.mean()
    env._clip_episodes.zero_()
    env._clip_falls.zero_()
    rng = np.random.default_rng(0)
    ended = np.zeros(2 * nbin)
    fell = np.zeros(2 * nbin)
    for _ in range(40):  # large random actions: worlds fall
        clips = env.clip_of_worlds().cpu().numpy()
        durations = np.array([c.duration for c in env.clips.clips], dtype=np.float32)[clips]
        phase = np.clip(env._t0.cpu().numpy().astype(np.float32) / durations, 0, 1)  # float32, as the env's
        start_bin = np.minimum((phase * np.float32(nbin)).astype(int), nbin - 1)
        cells = clips * nbin + start_bin
        _, _, done, info = env.step(torch.as_tensor(rng.normal(size=(400, env.action_dim)) * 3, dtype=torch.float32,
                                                    device=env.torch_device))
        ended = ended * env.CLIP_DECAY + np.bincount(cells[done.cpu().numpy()], minlength=2 * nbin)
        fell = fell * env.CLIP_DECAY + np.bincount(cells[info["fall"].cpu().numpy()], minlength=2 * nbin)
    assert fell.sum() > 10
    np.testing.assert_allclose(env._clip_episodes.cpu().numpy(), ended, rtol=1e-12)
    np.testing.assert_allclose(env._clip_falls.cpu().numpy(), fell, rtol=1e-12)


def test_library_manifest(tmp_path):
    """A TOML manifest names the clips (files beside it or shipped names) and their base weights: with no
    failures counted yet, the draw's chances are the weights' shares; bad entries are refused by field."""
    shutil.copy(motion_path("humanoid3d_walk"), tmp_path / "walk.npz")
    manifest = tmp_path / "lib.toml"
    manifest.write_text('[[clip]]\nfile = "walk.npz"\n\n[[clip]]\nfile = "humanoid3d_run"\nweight = 3\n')
    env = ImitationEnv(EnvConfig(motion=str(manifest), num_envs=4), device=DEVICE)
    assert env.clips.names == ["walk", "humanoid3d_run"]
    np.testing.assert_allclose(env.clip_weights().cpu().numpy(), [0.25, 0.75], rtol=1e-12)
    m = env.m
    for text, error in (('[[clip]]\nweight = 2\n', r"lib\.toml: clip 1: field 'file' is missing"),
                        ('[[clip]]\nfile = "walk.npz"\nweight = -1\n', r"clip 1: field 'weight' is -1, expected a "
                                                                            r"positive finite number"),
                        ('[[clip]]\nfile = "walk.npz"\nspeed = 1\n', r"clip 1: unknown fields \['speed'\]"),
                        ('clips = 3\n', r"expected \[\[clip\]\] tables"), ('[[clip\n', r"not a TOML manifest")):
        manifest.write_text(text)
        with pytest.raises(MotionError, match=error):
            load_clips(str(manifest), m)


def test_library_refuses_a_one_clip_task_and_needs_the_tracking_observation():
    with pytest.raises(ValueError, match=r"task strike: it trains on one clip; --motion .* is a library of 2 clips "
                                         r"\(the tasks that steer over a library: heading\)"):
        ImitationEnv(EnvConfig(motion=LIBRARY, num_envs=2, task="strike"), device=DEVICE)
    with pytest.raises(ValueError, match="obs deepmimic: a library of 2 clips needs the tracking observation"):
        ImitationEnv(EnvConfig(motion=LIBRARY, num_envs=2, obs="deepmimic"), device=DEVICE)


def test_clip_that_does_not_loop_starts_a_step_before_its_end(tmp_path):
    """A single clip that does not loop: a start time past its end is held at duration - dt, computed in double
    precision as before the library (one clip draws as it always did)."""
    with np.load(motion_path("humanoid3d_walk")) as z:
        doc = {k: z[k] for k in z.files}
    np.savez(tmp_path / "once.npz", **{**doc, "loop": np.array("none")})
    env = ImitationEnv(EnvConfig(motion=str(tmp_path / "once.npz"), num_envs=3), device=DEVICE)
    duration = float(doc["frame_times"][-1])
    env.reset(torch.tensor([0.2, duration, 10.0]))
    np.testing.assert_array_equal(env._t0.cpu().numpy(), np.float32([0.2, duration - env.dt, duration - env.dt]))


def test_library_trains_from_the_command_line(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--motion", LIBRARY, "--iterations", "1", "--num-envs", "4", "--device", DEVICE,
                 "--eval-every", "0", "--out", str(run), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "library of 2 clips: humanoid3d_walk (1.27 s, loop wrap), humanoid3d_run (0.80 s, loop wrap)" in out
    assert [c[0] for c in load_checkpoint(run / "last.pt")["clips"]] == ["humanoid3d_walk", "humanoid3d_run"]


def _cfg(out, motion, iterations):
    return TrainConfig(env=EnvConfig(motion=motion, num_envs=6, time_limit=1.0),
                       ppo=PPOConfig(num_steps=4, num_minibatches=2, num_epochs=2, hidden=(32, 32)),
                       iterations=iterations, device=DEVICE, out=str(out), seed=5, eval_every=2, eval_envs=4,
                       eval_seconds=0.3)


@pytest.mark.slow
def test_library_training_resumes_exactly_and_evaluates_per_clip(tmp_path, capsys):
    """Training on a folder of two clips logs each clip's weight, records the clips (names and frames) in its
    checkpoints, resumes to the same parameters as a run without a break, refuses to resume once a clip's frames
    changed, and `wmimic eval` of its policy prints a row per clip."""
    lib = tmp_path / "clips"
    lib.mkdir()
    for name in ("humanoid3d_walk", "humanoid3d_run"):
        shutil.copy(motion_path(name), lib / f"{name}.npz")
    a, b = train_with_a_break(lambda out, n: _cfg(out, str(lib), n), tmp_path)
    assert [c[0] for c in a["clips"]] == ["humanoid3d_run", "humanoid3d_walk"]
    with open(tmp_path / "a" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    weights = [float(rows[-1][f"clip_weight/{n}"]) for n in ("humanoid3d_run", "humanoid3d_walk")]
    assert all(w >= 0.25 for w in weights) and sum(weights) == pytest.approx(1.0)
    shutil.copy(motion_path("humanoid3d_spinkick"), lib / "humanoid3d_walk.npz")
    with pytest.raises(TrainingError, match=r"other frames under the names \['humanoid3d_walk'\]"):
        train(_cfg(tmp_path / "b", str(lib), 4), resume=True, progress=False)
    shutil.copy(motion_path("humanoid3d_walk"), lib / "humanoid3d_walk.npz")
    capsys.readouterr()
    assert main(["eval", "--checkpoint", str(tmp_path / "a" / "last.pt"), "--episodes", "2", "--seconds", "0.3",
                 "--json", str(tmp_path / "lib.json")]) == 0
    out = capsys.readouterr().out
    assert "humanoid3d_run.npz" in out and "humanoid3d_walk.npz" in out and "mean" in out


def _pose_angle2(a: np.ndarray, b: np.ndarray, m) -> float:
    """Sum over the joints but the root of the squared angle between two qpos (numpy, one joint at a time)."""
    total = 0.0
    for j in range(m.njnt):
        jtype, adr = int(m.host["jnt_type"][j]), int(m.host["jnt_qposadr"][j])
        if jtype == 0:  # free
            continue
        if jtype == 1:  # ball: the angle of q_a^-1 q_b
            qa, qb = a[adr:adr + 4], b[adr:adr + 4]
            total += (2.0 * np.arccos(min(1.0, abs(float(np.dot(qa, qb)))))) ** 2
        else:
            total += float(a[adr] - b[adr]) ** 2
    return total


def test_phase_match_finds_the_same_pose_in_a_shifted_clip():
    """The walk against itself with its frames rolled by 7: each frame's match is the frame holding the same pose."""
    from wmimic.motion import load_motion, phase_match

    m = wmimic.put_model(wmimic.load_mjcf(wmimic.character_path("humanoid")), device="cpu")
    walk = load_motion("humanoid3d_walk", m)
    rolled = dataclasses.replace(walk, qpos=np.roll(walk.qpos, -7, axis=0))
    n = walk.nframe
    np.testing.assert_array_equal(phase_match(walk, rolled, m), (np.arange(n) - 7) % n)
    np.testing.assert_array_equal(phase_match(walk, walk, m), np.arange(n))


def test_heading_over_a_library_switches_clip_by_the_speed_asked():
    """--task heading over walk and run with the schedule 0:0@walk's speed, 0.5:90@run's speed: the worlds walk, then
    at 0.5 s switch to the run at the frame whose joint pose is nearest the walk's there (numpy), keeping the
    reference's direction of travel, its root on the simulated root; under random goals every world follows the
    clip nearest its target speed."""
    import math

    from wmimic.tasks.heading import parse_schedule

    env = ImitationEnv(EnvConfig(motion=LIBRARY, num_envs=3, task="heading"), device=DEVICE, seed=1)
    walk, run = env.clips.clips
    speeds = env.task._clip_speeds.cpu().numpy()
    assert env.task.steer and speeds[1] > 3 * speeds[0]
    items = parse_schedule(f"0:0@{speeds[0]:.4f},0.5:90@{speeds[1]:.4f}")
    times, headings, target = zip(*items)
    env.task.set_schedule(times, headings, target)
    env.reset(torch.tensor([0.1, 0.4, 0.9]), torch.tensor([1, 0, 1]))  # the schedule's walk speed picks the walk
    assert env.clip_of_worlds().tolist() == [0, 0, 0]
    switched = None
    for step in range(25):
        before_t = (env._t0 + env._episode_time).cpu().numpy().copy()
        yaw_before = env.task.ref_yaw.cpu().numpy() + env.task._clip_yaw().cpu().numpy()
        env.step(torch.zeros(3, env.action_dim, device=env.torch_device))
        clips = env.clip_of_worlds().tolist()
        if switched is None and clips != [0, 0, 0]:
            switched = step
            assert clips == [1, 1, 1]
            assert float(env._episode_time[0]) == pytest.approx(0.5, abs=env.dt / 2 + 1e-6)
            # the run picks up where its pose is nearest the walk's at the step before the switch... its frame now
            t_walk = np.remainder(before_t + env.dt, walk.duration)
            t_run = (env._t0 + env._episode_time).cpu().numpy()
            for w in range(3):
                i = int(np.argmin(np.abs(walk.frame_times - t_walk[w])))
                best = min(range(run.nframe), key=lambda j: _pose_angle2(walk.qpos[i], run.qpos[j], env.m))
                assert t_run[w] == pytest.approx(float(run.frame_times[best]), abs=1e-5)
            yaw_after = env.task.ref_yaw.cpu().numpy() + env.task._clip_yaw().cpu().numpy()
            np.testing.assert_allclose(np.cos(yaw_after - yaw_before), 1.0, atol=1 - math.cos(0.15 + 1e-3))
        np.testing.assert_allclose(env.d_ref.qpos.numpy()[:, :2], env.d.qpos.numpy()[:, :2], atol=1e-5)
    assert switched is not None
    # random goals: a world's clip is always the one nearest its target speed
    env = ImitationEnv(EnvConfig(motion=LIBRARY, num_envs=16, task="heading",
                                 task_options={"change_seconds": (0.1, 0.3)}), device=DEVICE, seed=2)
    env.reset()
    changed = 0
    for _ in range(20):
        env.step(torch.zeros(16, env.action_dim, device=env.torch_device))
        nearest = np.argmin(np.abs(speeds[None, :] - env.task.speed.cpu().numpy()[:, None]), axis=1)
        np.testing.assert_array_equal(env.clip_of_worlds().cpu().numpy(), nearest)
        changed += int((nearest == 1).sum())
    assert 0 < changed < 16 * 20  # both gaits are followed


def test_heading_schedule_with_speeds_parses_and_refuses_mixes():
    import argparse
    import math

    from wmimic.tasks.heading import parse_schedule

    assert parse_schedule("0:0,4:90") == [(0.0, 0.0, None), (4.0, math.radians(90), None)]
    assert parse_schedule("0:0@1.0,4:90@3.0") == [(0.0, 0.0, 1.0), (4.0, math.radians(90), 3.0)]
    for bad, match in (("0:0@1,4:90", "with every item or with none"), ("0:0@-1", "speed '-1'"),
                       ("0:0@fast", "SECONDS:DEGREES@SPEED"), ("1:0@1", "must start at 0")):
        with pytest.raises(argparse.ArgumentTypeError, match=match):
            parse_schedule(bad)


@pytest.mark.slow
def test_steering_over_a_library_from_the_command_line(tmp_path, capsys):
    """Train the heading task over walk and run for an iteration, evaluate it, and play it walking then turning and
    running (the schedule's speeds pick the clips)."""
    run = tmp_path / "steer"
    assert main(["train", "--motion", LIBRARY, "--task", "heading", "--iterations", "1", "--num-envs", "4",
                 "--device", DEVICE, "--eval-every", "0", "--out", str(run), "--no-progress"]) == 0
    assert "the clip nearest the target speed is followed" in capsys.readouterr().out
    assert main(["eval", "--checkpoint", str(run / "last.pt"), "--episodes", "2", "--seconds", "0.5", "--json",
                 str(tmp_path / "e.json")]) == 0
    table = __import__("json").loads((tmp_path / "e.json").read_text())
    assert [r["clip"] for r in table["rows"]] == ["humanoid3d_walk", "humanoid3d_run"]
    lib = table["library"]  # the task's episodes over the library, switching clips
    assert lib["task"] == "heading" and lib["episodes"] == 2 and 0.0 <= lib["goal_within_1rad"] <= 1.0
    assert "over the library with its task (heading" in capsys.readouterr().out
    usd = tmp_path / "s.usda"
    assert main(["play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--seconds", "1", "--num-envs",
                 "1", "--device", DEVICE, "--heading-schedule", "0:0@1.0,0.5:90@3.0"]) == 0
    assert usd.is_file()


@pytest.mark.slow
def test_steering_training_resumes_exactly(tmp_path):
    """The heading task over walk and run with goals changing every 0.1 to 0.3 s (clip switches in every rollout):
    2 iterations and a resume to 3 end with the parameters, the worlds' clips and their clip times of 3 without a
    break."""
    def cfg(out, iterations):
        c = _cfg(out, LIBRARY, iterations)
        c.env.task, c.env.task_options = "heading", {"change_seconds": (0.1, 0.3)}
        return c

    a, b = train_with_a_break(cfg, tmp_path)
    for k in ("clip_id", "t0"):
        torch.testing.assert_close(a["env_state"][k], b["env_state"][k], rtol=0, atol=0, msg=k)
    assert 0 < int(a["env_state"]["clip_id"].sum()) < len(a["env_state"]["clip_id"])  # both gaits in use

"""Motion I/O: DeepMimic files, the wmimic format, reference velocities and bad input."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from conftest import DEEPMIMIC, DEVICE, needs_deepmimic

import wmimic
from wmimic.motion import MotionError, shipped_motions
from wmimic.poses import lowest_point

CLIPS = sorted(p.name for p in (DEEPMIMIC / "motions").glob("*.txt")) if (DEEPMIMIC / "motions").is_dir() else []
# Clips that lie, roll or crawl on the floor: their mocap puts body origins a few centimetres into it.
ON_FLOOR = {"humanoid3d_crawl.txt", "humanoid3d_roll.txt", "humanoid3d_getup_faceup.txt",
            "humanoid3d_sideflip.txt"}


@pytest.fixture(scope="module")
def model():
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))
    return mjm, wmimic.put_model(mjm, device=DEVICE)


def _play(m, motion, times):
    d = wmimic.make_data(m, len(times))
    d.time.assign(np.asarray(times, dtype=np.float32))
    wmimic.reference_state(m, d, motion)
    wmimic.kinematics(m, d)
    return d


@needs_deepmimic
@pytest.mark.parametrize("clip", CLIPS)
def test_deepmimic_clip_plays_on_the_floor(model, clip):
    mjm, m = model
    motion = wmimic.load_motion(DEEPMIMIC / "motions" / clip, m)
    assert motion.qpos.shape == (motion.nframe, 43)
    d = _play(m, motion, motion.frame_times)
    feet = [m.geom_names.index("right_ankle"), m.geom_names.index("left_ankle")]
    z = lowest_point(np.asarray(mjm.geom_type)[feet], np.asarray(mjm.geom_size)[feet],
                      d.geom_xpos.numpy()[:, feet], d.geom_xmat.numpy()[:, feet]).min(axis=1)
    contact = z < 0.05
    assert contact.any(), "no frame with a foot near the floor"
    assert abs(np.median(z[contact])) < 0.04, f"median foot height on contact frames {np.median(z[contact]):.3f} m"
    lowest_origin = d.xpos.numpy()[:, 1:, 2].min()
    assert lowest_origin > (-0.06 if clip in ON_FLOOR else 0.0), f"a body origin at {lowest_origin:.3f} m"


@needs_deepmimic
def test_deepmimic_walk_wraps_forward(model):
    _, m = model
    motion = wmimic.load_motion(DEEPMIMIC / "motions" / "humanoid3d_walk.txt", m)
    assert motion.loop == "wrap"
    t = np.arange(6) * motion.duration
    d = _play(m, motion, t)
    x = d.qpos.numpy()[:, 0]
    assert np.all(np.diff(x) > 0.5 * (x[1] - x[0])), x
    # Each cycle boundary repeats the clip's own first-to-last displacement, rotated by the accumulated heading.
    q = d.qpos.numpy()
    assert np.linalg.norm(q[1, :2] - q[0, :2]) == pytest.approx(np.linalg.norm(motion.qpos[-1, :2] - motion.qpos[0, :2]),
                                                                abs=1e-4)


@needs_deepmimic
def test_velocities_match_mujoco_differentiate(model):
    mjm, m = model
    motion = wmimic.load_motion(DEEPMIMIC / "motions" / "humanoid3d_spinkick.txt", m)
    for i in (1, 10, motion.nframe - 2):
        dt = motion.frame_times[i + 1] - motion.frame_times[i - 1]
        v = np.zeros(mjm.nv)
        mujoco.mj_differentiatePos(mjm, v, dt, motion.qpos[i - 1], motion.qpos[i + 1])
        np.testing.assert_allclose(motion.qvel[i], v, atol=1e-9)


def test_shipped_clips_roundtrip(model, tmp_path):
    _, m = model
    assert {"walk", "stand"} <= set(shipped_motions())
    walk = wmimic.load_motion("walk", m)
    path = tmp_path / "copy.npz"
    wmimic.save_motion(walk, path)
    again = wmimic.load_motion(path, m)
    np.testing.assert_array_equal(again.qpos, walk.qpos)
    np.testing.assert_array_equal(again.frame_times, walk.frame_times)
    assert (again.loop, again.source) == (walk.loop, walk.source)


def test_shipped_walk_moves_forward_on_its_feet(model):
    mjm, m = model
    walk = wmimic.load_motion("walk", m)
    d = _play(m, walk, np.linspace(0, 3 * walk.duration, 100))
    g = [i for i in range(m.ngeom) if i != m.geom_names.index("floor")]
    z = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], d.geom_xpos.numpy()[:, g],
                      d.geom_xmat.numpy()[:, g])
    assert np.all(np.abs(z.min(axis=1)) < 0.01), "one foot on the floor in every frame"
    assert np.all(np.diff(d.qpos.numpy()[:, 0]) > 0)


def _write_dm(path, frames, loop="wrap"):
    path.write_text(json.dumps({"Loop": loop, "Frames": frames}))
    return path


def _frame():
    f = [0.1, 0, 0.9, 0, 1, 0, 0, 0]
    for _, n in wmimic.motion.DEEPMIMIC_JOINTS:
        f += [1, 0, 0, 0] if n == 4 else [0.2]
    return f


@pytest.mark.parametrize(
    "frames, loop, match",
    [
        ([_frame(), _frame()[:-1]], "wrap", r"frame 1 has 43 values, expected 44"),
        ([], "wrap", "'Frames' is empty"),
        ([_frame(), _frame()], "sometimes", "'Loop' is 'sometimes'"),
        ([_frame()[:4] + [0, 0, 0, 0] + _frame()[8:], _frame()], "wrap", "frame 0, joint 'root': quaternion norm"),
        ([[0.0] + _frame()[1:], _frame()], "wrap", "frame 0: duration 0.0"),
    ],
)
def test_bad_deepmimic_files(model, tmp_path, frames, loop, match):
    _, m = model
    path = _write_dm(tmp_path / "bad.txt", frames, loop)
    with pytest.raises(MotionError, match=match) as e:
        wmimic.load_motion(path, m)
    assert "bad.txt" in str(e.value)


def test_bad_wmimic_files(model, tmp_path):
    _, m = model
    walk = wmimic.load_motion("walk", m)
    walk.qpos = walk.qpos.copy()
    walk.qpos[3, 7:11] *= 1.1
    path = tmp_path / "scaled.npz"
    wmimic.save_motion(walk, path)
    with pytest.raises(MotionError, match=r"scaled.npz: frame 3, joint 'chest': quaternion norm"):
        wmimic.load_motion(path, m)
    np.savez(tmp_path / "other.npz", format="something")
    with pytest.raises(MotionError, match="'format' is 'something'"):
        wmimic.load_motion(tmp_path / "other.npz", m)
    (tmp_path / "junk.txt").write_text("{not json")
    with pytest.raises(MotionError, match="junk.txt: not a JSON"):
        wmimic.load_motion(tmp_path / "junk.txt", m)
    with pytest.raises(FileNotFoundError, match="unknown motion 'sprint'"):
        wmimic.load_motion("sprint", m)

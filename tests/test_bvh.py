"""The BVH reader (wmimic.bvh): hand-built files with hand-computed poses, CMU's files in ../shared, and the
errors for malformed input."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from wmimic.bvh import UNITS, BVHError, euler_angles, read_bvh, write_bvh

CMU = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "mocap", "cmu")
needs_cmu = pytest.mark.skipif(not os.path.isdir(CMU), reason="CMU BVH takes not found in ../shared/mocap/cmu")

TWO_JOINTS = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Knee
  {
    OFFSET 0 -2 0
    CHANNELS 3 {order}
    End Site
    {
      OFFSET 0 -3 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
1 2 3 90 0 0 0 0 0
0 10 0 0 0 0 {angles}
"""


def _rot(axis, degrees):
    """Rotation matrix about a coordinate axis by MuJoCo's own axis-angle conversion (independent of wmimic)."""
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.eye(3)[axis], np.radians(degrees))
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _write(tmp_path, text, name="x.bvh"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_hand_built_file(tmp_path):
    path = _write(tmp_path, TWO_JOINTS.replace("{order}", "Xrotation Zrotation Yrotation").replace("{angles}",
                                                                                                   "90 90 0"))
    bvh = read_bvh(path, units="cm")
    assert bvh.names == ["Hips", "Knee", "Knee_End"]
    assert bvh.parents.tolist() == [-1, 0, 1]
    assert bvh.frame_time == 0.5 and bvh.nframe == 2
    pos, rot = bvh.forward_kinematics()
    # Frame 0: root at (1, 2, 3) cm turned 90 degrees about z; the knee 2 cm below along the turned -y, which is +x.
    np.testing.assert_allclose(pos[0, 0], [0.01, 0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(pos[0, 1], [0.01 + 0.02, 0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(pos[0, 2], [0.01 + 0.05, 0.02, 0.03], atol=1e-12)
    # Frame 1: the knee turns X 90 then Z 90 (in that order, intrinsic): the shin (0, -3, 0) becomes Rx Rz (0, -3, 0).
    shin = _rot(0, 90) @ _rot(2, 90) @ np.array([0.0, -0.03, 0.0])
    np.testing.assert_allclose(pos[1, 2], np.array([0, 0.1 - 0.02, 0]) + shin, atol=1e-12)
    np.testing.assert_allclose(rot[1, 1], _rot(0, 90) @ _rot(2, 90), atol=1e-12)


def test_channel_order_matters(tmp_path):
    a = read_bvh(_write(tmp_path, TWO_JOINTS.replace("{order}", "Xrotation Zrotation Yrotation")
                        .replace("{angles}", "90 90 0"), "a.bvh"))
    b = read_bvh(_write(tmp_path, TWO_JOINTS.replace("{order}", "Zrotation Xrotation Yrotation")
                        .replace("{angles}", "90 90 0"), "b.bvh"))
    pa, pb = a.forward_kinematics()[0][1, 2], b.forward_kinematics()[0][1, 2]
    np.testing.assert_allclose(pb, np.array([0, 8, 0]) + _rot(2, 90) @ _rot(0, 90) @ np.array([0, -3.0, 0]),
                               atol=1e-12)
    assert np.linalg.norm(pa - pb) > 1.0


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_angles_recover_each_order(order):
    rng = np.random.default_rng(3)
    angles = rng.uniform([-3, -1.4, -3], [3, 1.4, 3], size=(50, 3))
    mats = np.stack([_rot("XYZ".index(order[0]), np.degrees(a)) @ _rot("XYZ".index(order[1]), np.degrees(b))
                     @ _rot("XYZ".index(order[2]), np.degrees(c)) for a, b, c in angles])
    np.testing.assert_allclose(euler_angles(mats, order), angles, atol=1e-9)


def test_write_then_read(tmp_path):
    rng = np.random.default_rng(4)
    names = ["Hips", "Spine", "Head", "Head_End"]
    parents = [-1, 0, 1, 2]
    offsets = np.array([[0, 0, 0], [0, 0.2, 0], [0.0, 0.3, 0.05], [0, 0.1, 0]])
    rots = np.stack([[_rot(0, a) @ _rot(1, b) @ _rot(2, c) for a, b, c in rng.uniform(-80, 80, (4, 3))]
                     for _ in range(5)])
    root = rng.normal(size=(5, 3))
    path = str(tmp_path / "w.bvh")
    write_bvh(path, names, parents, offsets, root, rots, 1 / 30, order="ZXY", units=0.01)
    bvh = read_bvh(path, units="cm")
    assert bvh.names == names and bvh.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    pos, rot = bvh.forward_kinematics()
    # Expected global poses composed here from the rotations that were written.
    glob = rots[:, 0]
    np.testing.assert_allclose(pos[:, 0], root, atol=1e-5)
    for j in (1, 2, 3):
        expect = pos[:, parents[j]] + np.einsum("nij,j->ni", glob, offsets[j])
        np.testing.assert_allclose(pos[:, j], expect, atol=1e-5)
        glob = glob @ rots[:, j]
    np.testing.assert_allclose(rot[:, 2], rots[:, 0] @ rots[:, 1] @ rots[:, 2], atol=1e-6)


def test_units():
    assert UNITS["cmu"] == pytest.approx(0.056444, abs=1e-6)  # CMU's FAQ: (1 / 0.45) * 2.54 / 100


@needs_cmu
@pytest.mark.parametrize("take,frames", [("02_02", 299), ("08_02", 310), ("16_45", 136), ("35_17", 168),
                                         ("89_03", 273), ("74_06", 326)])
def test_cmu_takes(take, frames):
    bvh = read_bvh(os.path.join(CMU, f"{take}.bvh"), units="cmu")
    # As the shared README lists them: 31 joints and 7 end sites, 96 channels, 120 fps.
    assert bvh.njoint == 38 and sum(n.endswith("_End") for n in bvh.names) == 7
    assert bvh.values.shape == (frames, 96)
    assert bvh.frame_time == pytest.approx(1 / 120, rel=1e-4)
    assert all(c[-3:] == ("Zrotation", "Yrotation", "Xrotation") for c in bvh.channels if c)
    pos, _ = bvh.forward_kinematics()
    # Every take starts with the T-pose frame; the hips stand 0.8 to 1 m high, and a toe reaches the floor (y up).
    assert 0.8 < pos[0, 0, 1] < 1.0
    assert pos[1:, bvh.index("LeftToeBase"), 1].min() < 0.06


@needs_cmu
def test_cmu_walk_first_frame_as_written():
    bvh = read_bvh(os.path.join(CMU, "08_02.bvh"), units="cmu")
    # The file's first frame line starts "7.6794 15.39 -38.1799"; the hips' Y offset is 0.
    np.testing.assert_allclose(bvh.forward_kinematics()[0][0, 0], np.array([7.6794, 15.39, -38.1799]) * 0.0254 / 0.45)
    left_leg = np.array([2.32330, -6.38322, 0.0]) * 0.0254 / 0.45  # LeftLeg's OFFSET in the file
    np.testing.assert_allclose(bvh.offsets[bvh.index("LeftLeg")], left_leg)


@pytest.mark.parametrize(
    "edit,message",
    [
        (lambda t: t.split("MOTION")[0], r"x\.bvh: line 15: expected a MOTION section"),
        (lambda t: t.replace("0 10 0 0 0 0 90 90 0", "0 10 0 0 0 0 90 90"), r"line 20 \(frame 1\): 8 values"),
        (lambda t: t.replace("CHANNELS 3 Xrotation", "CHANNELS 3 Wrotation"), r"line 9: unknown channel 'Wrotation'"),
        (lambda t: t.replace("Frames: 2", "Frames: 3"), r"declares 3 frames, the file has 2"),
        (lambda t: t.replace("0 10 0 0 0 0 90 90 0", "0 10 0 0 0 0 90 x 0"), r"line 20 \(frame 1\): a value is"),
        (lambda t: t.replace("OFFSET 0 -2 0", "OFFSET 0 -2"), r"line 9: expected an OFFSET value of joint 'Knee'"),
        (lambda t: t.replace("Frame Time: 0.5", "Frame Time: 0"), r"'Frame Time:' is 0"),
        (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), r"line 1: expected 'HIERARCHY'"),
    ],
)
def test_malformed(tmp_path, edit, message):
    good = TWO_JOINTS.replace("{order}", "Xrotation Zrotation Yrotation").replace("{angles}", "90 90 0")
    read_bvh(_write(tmp_path, good))
    with pytest.raises(BVHError, match=message):
        read_bvh(_write(tmp_path, edit(good)))


def test_bad_units(tmp_path):
    path = _write(tmp_path, TWO_JOINTS.replace("{order}", "Xrotation Zrotation Yrotation").replace("{angles}",
                                                                                                   "0 0 0"))
    with pytest.raises(ValueError, match="units 'furlong'"):
        read_bvh(path, units="furlong")

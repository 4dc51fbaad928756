"""Reference interpolation checked by hand: frame boundaries, between frames, clip end, wraps, q/-q."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import DEVICE

import wmimic
from wmimic import quat
from wmimic.motion import Motion, _finish

# A floating body with a ball-jointed arm and a hinge: nq = 7 + 4 + 1. No collisions (kinematics only).
XML = """
<mujoco><default><geom contype="0" conaffinity="0"/></default><worldbody><body name="root"><freejoint name="root"/><geom size="0.1"/>
  <body name="arm" pos="0.2 0 0"><joint name="ball" type="ball"/><geom size="0.05"/>
    <body name="hand" pos="0.2 0 0"><joint name="hinge" axis="0 1 0"/><geom size="0.03"/></body></body>
</body></worldbody></mujoco>"""


@pytest.fixture(scope="module")
def m():
    import mujoco

    return wmimic.put_model(mujoco.MjModel.from_xml_string(XML), device=DEVICE)


def _clip(m, loop, frames, times):
    return _finish(Motion(qpos=np.array(frames, dtype=np.float64), frame_times=np.array(times), loop=loop), m, "test")


def _frame(x, yaw, ball_angle, hinge):
    return [x, 0.0, 1.0, *quat.yaw(yaw), *quat.exp([ball_angle, 0, 0]), hinge]


def _at(m, motion, times):
    d = wmimic.make_data(m, len(times))
    d.time.assign(np.array(times, dtype=np.float32))
    wmimic.reference_state(m, d, motion)
    return d.qpos.numpy().astype(np.float64), d.qvel.numpy().astype(np.float64)


def _same_rot(a, b, atol=1e-5):
    assert min(np.abs(a - b).max(), np.abs(a + b).max()) < atol, (a, b)


def test_frames_between_and_end(m):
    frames = [_frame(0.0, 0.0, 0.0, 0.0), _frame(1.0, 0.4, 0.6, 1.0), _frame(3.0, 0.8, 1.2, 0.0)]
    clip = _clip(m, "none", frames, [0.0, 1.0, 3.0])
    q, v = _at(m, clip, [0.0, 1.0, 3.0, 0.5, 2.0, 5.0, -1.0])
    for i in range(3):
        np.testing.assert_allclose(q[i, [0, 1, 2, 11]], np.array(frames[i])[[0, 1, 2, 11]], atol=1e-6)
        _same_rot(q[i, 3:7], np.array(frames[i][3:7]))
        _same_rot(q[i, 7:11], np.array(frames[i][7:11]))
    # Halfway through segment 0, and through segment 1 (t = 2 of [1, 3]).
    np.testing.assert_allclose(q[3, [0, 11]], [0.5, 0.5], atol=1e-6)
    _same_rot(q[3, 3:7], quat.yaw(0.2))
    _same_rot(q[3, 7:11], quat.exp([0.3, 0, 0]))
    np.testing.assert_allclose(q[4, [0, 11]], [2.0, 0.5], atol=1e-6)
    _same_rot(q[4, 3:7], quat.yaw(0.6))
    # Past the end and before the start: held frames, zero velocity.
    np.testing.assert_allclose(q[5, [0, 11]], [3.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(q[6, [0, 11]], [0.0, 0.0], atol=1e-6)
    assert np.all(v[5] == 0) and np.all(v[6] == 0)
    # Central-difference velocity at frame 1: (3 - 0) / 3 m/s, hinge (0 - 0) / 3, yaw rate 0.8 / 3 (body z).
    np.testing.assert_allclose(v[1, [0, 5, 6, 9]], [1.0, 0.8 / 3, 1.2 / 3, 0.0], atol=1e-5)


def test_hemisphere_short_arc(m):
    a = quat.exp([0.0, 0.0, 0.2])
    b = -quat.exp([0.0, 0.0, 0.4])  # the same rotation as exp(0.4 z), other hemisphere
    frames = [[0, 0, 1, *a, *a, 0.0], [0, 0, 1, *b, *b, 0.0]]
    clip = _clip(m, "none", frames, [0.0, 1.0])
    q, v = _at(m, clip, [0.5])
    _same_rot(q[0, 3:7], quat.exp([0, 0, 0.3]))
    _same_rot(q[0, 7:11], quat.exp([0, 0, 0.3]))
    np.testing.assert_allclose(v[0, 5], 0.2, atol=1e-5)


def test_wrap_accumulates_displacement_and_heading(m):
    # One cycle: the root walks 1 m along +x and turns 0.5 rad.
    frames = [_frame(0.0, 0.0, 0.0, 0.0), _frame(0.5, 0.25, 0.3, 0.5), _frame(1.0, 0.5, 0.0, 0.0)]
    clip = _clip(m, "wrap", frames, [0.0, 0.5, 1.0])
    q, v = _at(m, clip, [1.0, 2.0, 2.5, -1.0, 1.25])
    # End of cycle 0 = start of cycle 1.
    np.testing.assert_allclose(q[0, :3], [1.0, 0.0, 1.0], atol=1e-5)
    _same_rot(q[0, 3:7], quat.yaw(0.5))
    # Start of cycle 2: the second 1 m step is taken along the new heading 0.5.
    np.testing.assert_allclose(q[1, :2], [1.0 + np.cos(0.5), np.sin(0.5)], atol=1e-5)
    _same_rot(q[1, 3:7], quat.yaw(1.0))
    # Mid cycle 2: frame 1 moved by two cycles.
    p = np.array([0.5, 0.0])
    for _ in range(2):
        p = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]]) @ p + np.array([1.0, 0.0])
    np.testing.assert_allclose(q[2, :2], p, atol=1e-5)
    _same_rot(q[2, 3:7], quat.yaw(1.25))
    np.testing.assert_allclose(q[2, 11], 0.5, atol=1e-6)
    # Before the start: cycle -1 is the inverse transform.
    np.testing.assert_allclose(q[3, :2], [-np.cos(0.5), np.sin(0.5)], atol=1e-5)
    _same_rot(q[3, 3:7], quat.yaw(-0.5))
    # World linear velocity turns with the heading; the hinge velocity does not.
    q1, v1 = _at(m, clip, [0.25])
    np.testing.assert_allclose(v[4, :2], [np.cos(0.5) * v1[0, 0] - np.sin(0.5) * v1[0, 1],
                                          np.sin(0.5) * v1[0, 0] + np.cos(0.5) * v1[0, 1]], atol=1e-5)
    np.testing.assert_allclose(v[4, 9:], v1[0, 9:], atol=1e-5)

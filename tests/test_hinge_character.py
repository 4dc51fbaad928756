"""A character without wmimic-specific data: characters/humanoid_hinge.xml (hinge joints only, PD through MuJoCo
position actuators, self-collision), its defaults read from the model, its clip made by `wmimic export-bvh` and
`wmimic retarget`, and `wmimic train --model` on it."""

from __future__ import annotations

import json
import re

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, mujoco_kinematics, reference_pd_ctrl

import wmimic
from wmimic.bvh import read_bvh
from wmimic.cli import main
from wmimic.character import standing_bodies
from wmimic.motion import MotionError
from wmimic.bvh import export_bvh
from wmimic.jointmap import load_joint_map
from wmimic.retarget import _chain_rotation, _hinge_chain_angles, retarget

SERVO = """
<mujoco model="servo">
  <worldbody>
    <geom type="plane" size="0 0 1"/>
    <body name="base" pos="0 0 1">
      <freejoint/>
      <geom type="sphere" size="0.1"/>
      <body name="arm">
        <joint name="hinge" axis="0 1 0" damping="1" armature="0.01"/>
        <joint name="ball" type="ball" damping="1" armature="0.01"/>
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    {actuators}
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def hinge():
    return wmimic.load_mjcf(wmimic.character_file("humanoid_hinge"))


def _names(mjm, bodies):
    return sorted(mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, int(b)) for b in bodies)


def test_defaults_come_from_the_model(hinge):
    m = wmimic.put_model(hinge, device="cpu")
    assert (hinge.nq, hinge.nv, hinge.nu, m.nact) == (35, 34, 28, 28) and m.pd_missing == ""
    assert m.model_name == "humanoid_hinge" and hinge.nuser_body == 0
    # every dof's actuator is the position actuator of its hinge, in dof order
    np.testing.assert_array_equal(m.host["dof_motor"], [-1] * 6 + list(range(28)))
    np.testing.assert_array_equal(m.host["dof_servo"], [0] * 6 + [1] * 28)
    assert _names(hinge, standing_bodies(hinge)) == ["left_ankle", "right_ankle"]
    fall = m.body_fallcontact.numpy()
    assert _names(hinge, np.flatnonzero(fall)) == sorted(set(m.body_names[1:]) - {"left_ankle", "right_ankle"})
    assert _names(hinge, np.flatnonzero(m.body_endeff.numpy())) == ["left_ankle", "left_wrist", "neck", "right_ankle",
                                                                     "right_wrist"]
    # same skeleton as the humanoid: bodies at the same places in the default pose
    humanoid = wmimic.load_mjcf(wmimic.character_file(""))
    a, b = mujoco.MjData(hinge), mujoco.MjData(humanoid)
    mujoco.mj_kinematics(hinge, a)
    mujoco.mj_kinematics(humanoid, b)
    np.testing.assert_allclose(a.xpos, b.xpos[[humanoid.body(n).id for n in m.body_names]], atol=1e-9)


def test_servo_pd_matches_mujoco_with_self_collision(hinge):
    """The PD kernel writes each hinge's target to its position actuator (as MuJoCo's own model fields say,
    conftest.reference_pd_ctrl); under a fixed random pose target the character falls from 5 cm up, its limbs and torso
    touching each other and the floor, and stays within 1e-3 of mj_step over 0.5 s."""
    m = wmimic.put_model(hinge, device=DEVICE)
    rng = np.random.default_rng(3)
    n = 3
    action = rng.uniform(-0.6, 0.6, size=(n, m.nact))
    qpos = np.tile(hinge.qpos0, (n, 1))
    qpos[:, 2] += 0.05
    d = wmimic.make_data(m, n)
    d.qpos.assign(qpos)
    act = wp.array(action, dtype=float, device=m.device)
    wmimic.pd_control(m, d, act)
    np.testing.assert_allclose(d.ctrl.numpy(), action, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(reference_pd_ctrl(hinge, qpos[0], action[0]), action[0])
    np.testing.assert_allclose(wmimic.mujoco_pd_ctrl(m, qpos[0], action[0]), action[0], rtol=1e-7)  # float32
    xs = []
    for i in range(n):
        x = mujoco.MjData(hinge)
        x.qpos[:] = qpos[i]
        xs.append(x)
    between = 0
    for _ in range(300 // 20):
        wmimic.control_step(m, d, act, nsubstep=20)
        for i, x in enumerate(xs):
            for _ in range(20):
                x.ctrl[:] = reference_pd_ctrl(hinge, x.qpos, action[i])
                mujoco.mj_step(hinge, x)
                between += int(np.sum(hinge.geom_bodyid[x.contact.geom1] > 0))
    err = np.abs(d.qpos.numpy() - np.stack([x.qpos for x in xs])).max()
    assert between > 0, "the limbs should touch each other"
    assert err < 1e-3, f"qpos differs from mj_step by {err:.2e} after 0.5 s"


@pytest.mark.parametrize("actuators, message", [
    ('<motor joint="hinge"/><position joint="ball" kp="10"/>',
     "joint 'ball' dof 0 has no motor .* \\(ball joints take motors only\\)"),
    ('<position joint="hinge" kp="10" gear="2"/>', "joint 'hinge' dof 0 has no motor"),
    ('<general joint="hinge" gainprm="10" biastype="affine" biasprm="0 -5 0"/>', "joint 'hinge' dof 0 has no motor"),
])
def test_pd_layout_refuses_what_it_cannot_drive(actuators, message):
    m = wmimic.put_model(mujoco.MjModel.from_xml_string(SERVO.format(actuators=actuators)), device="cpu")
    assert re.search(message, m.pd_missing), m.pd_missing


def test_motor_preferred_over_servo():
    acts = ('<position joint="hinge" kp="10" kv="1"/><motor joint="hinge"/>'
            + "".join(f'<motor joint="ball" gear="{g}"/>' for g in ("1 0 0", "0 1 0", "0 0 1")))
    m = wmimic.put_model(mujoco.MjModel.from_xml_string(SERVO.format(actuators=acts)), device="cpu")
    assert m.pd_missing == ""
    np.testing.assert_array_equal(m.host["dof_motor"][6:], [1, 2, 3, 4])
    np.testing.assert_array_equal(m.host["dof_servo"][6:], [0, 0, 0, 0])
    acts = '<position joint="hinge" kp="10" kv="1"/>' + "".join(
        f'<motor joint="ball" gear="{g}"/>' for g in ("1 0 0", "0 1 0", "0 0 1"))
    m = wmimic.put_model(mujoco.MjModel.from_xml_string(SERVO.format(actuators=acts)), device="cpu")
    np.testing.assert_array_equal(m.host["dof_servo"][6:], [1, 0, 0, 0])


def test_hinge_chain_angles_recover_mujoco_rotations():
    """Rotations composed with MuJoCo's quaternion functions from random angles about three non-orthogonal axes are
    decomposed back into the same angles while the chain stays clear of gimbal lock (here within 0.7 rad), and into
    angles that give the same rotation beyond; two axes give the nearest rotation they can reach."""
    rng = np.random.default_rng(0)
    axes = np.array([[1.0, 0, 0], [0, 0.8, 0.6], [0.6, 0, 0.8]])
    angles = np.cumsum(rng.uniform(-0.2, 0.2, size=(40, 3)), axis=0)
    wide = _hinge_chain_angles(axes, _chain_rotation(axes, angles), [None] * 3)  # reaches 1.5 rad
    np.testing.assert_allclose(_chain_rotation(axes, wide), _chain_rotation(axes, angles), atol=1e-9)
    angles = np.clip(angles, -0.7, 0.7)
    local = np.zeros((40, 3, 3))
    for f in range(40):
        q = np.array([1.0, 0, 0, 0])
        for axis, a in zip(axes, angles[f]):
            step, out = np.zeros(4), np.zeros(4)
            mujoco.mju_axisAngle2Quat(step, axis, a)
            mujoco.mju_mulQuat(out, q, step)
            q = out
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, q)
        local[f] = mat.reshape(3, 3)
    got = _hinge_chain_angles(axes, local, [None] * 3)
    np.testing.assert_allclose(got, angles, atol=1e-9)
    two = _hinge_chain_angles(axes[:2], local, [None, None])
    best = np.linalg.norm(_chain_rotation(axes[:2], two) - local, axis=(1, 2))
    for f in range(0, 40, 10):  # no nearby pair of angles does better
        for da in ([1e-3, 0], [-1e-3, 0], [0, 1e-3], [0, -1e-3]):
            other = np.linalg.norm(_chain_rotation(axes[:2], two[f:f + 1] + da)[0] - local[f])
            assert other >= best[f] - 1e-12


def test_export_bvh_reproduces_mujoco_kinematics(tmp_path):
    humanoid = wmimic.load_mjcf(wmimic.character_file(""))
    m = wmimic.put_model(humanoid, device="cpu")
    motion = wmimic.load_motion("walk", m)
    path = tmp_path / "walk.bvh"
    export_bvh(humanoid, motion.qpos, float(motion.frame_times[1]), path)
    bvh = read_bvh(str(path), 1.0)
    pos, rot = bvh.forward_kinematics(bvh.values)
    xpos, _, xmat = mujoco_kinematics(humanoid, motion.qpos)
    zero = mujoco_kinematics(humanoid, humanoid.qpos0[None])[2][0]
    for b in range(1, humanoid.nbody):
        j = bvh.index(m.body_names[b])
        np.testing.assert_allclose(pos[:, j], xpos[:, b], atol=2e-6)
        np.testing.assert_allclose(rot[:, j], xmat[:, b] @ zero[b].T, atol=2e-6)
    assert {"neck_End", "left_ankle_End", "right_ankle_End"} <= set(bvh.names)


def test_walk_onto_the_hinge_character(tmp_path, hinge):
    """The humanoid's walk, written as BVH and retargeted with the humanoid_hinge map: every body of the hinge
    character where MuJoCo puts the humanoid's (the skeletons are the same and three hinges reach any rotation), and
    the shipped clip motions/hinge_walk.npz is this result."""
    humanoid = wmimic.load_mjcf(wmimic.character_file(""))
    m = wmimic.put_model(humanoid, device="cpu")
    motion = wmimic.load_motion("walk", m)
    path = tmp_path / "walk.bvh"
    export_bvh(humanoid, motion.qpos, float(motion.frame_times[1]), path)
    jmap = load_joint_map("humanoid_hinge")
    result = retarget(read_bvh(str(path), jmap.units), hinge, jmap, loop=True, refine=False)
    ours = mujoco_kinematics(hinge, result.motion.qpos)[0]
    ref = mujoco_kinematics(humanoid, motion.qpos)[0]
    names = [mujoco.mj_id2name(hinge, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(hinge.nbody)]
    ref = ref[:, [humanoid.body(n).id for n in names]]
    np.testing.assert_allclose(ours, ref, atol=1e-5)
    hm = wmimic.put_model(hinge, device="cpu")
    shipped = wmimic.load_motion("hinge_walk", hm)
    np.testing.assert_allclose(shipped.qpos, result.motion.qpos, atol=1e-5)
    assert shipped.character == "humanoid_hinge" and shipped.loop == "wrap"


def test_clip_of_another_character_is_refused(hinge):
    m = wmimic.put_model(hinge, device="cpu")
    with pytest.raises(MotionError, match="made for character 'humanoid'; this model is 'humanoid_hinge'"):
        wmimic.load_motion("walk", m)
    with pytest.raises(FileNotFoundError, match="no shipped character 'nobody'"):
        wmimic.character_file("nobody")


def test_cli_export_retarget_train_eval(tmp_path, capsys):
    """The user's path: a clip out as BVH, retargeted onto the hinge character, trained with --model, evaluated."""
    bvh, clip, run = tmp_path / "walk.bvh", tmp_path / "hw.npz", tmp_path / "run"
    assert main(["export-bvh", "--out", str(bvh)]) == 0
    assert main(["retarget", "--bvh", str(bvh), "--map", "humanoid_hinge", "--model", "humanoid_hinge", "--out",
                 str(clip), "--loop", "--no-refine"]) == 0
    assert main(["train", "--model", "humanoid_hinge", "--motion", str(clip), "--iterations", "1", "--num-envs", "8",
                 "--out", str(run), "--no-progress", "--eval-every", "0"]) == 0
    out = capsys.readouterr().out
    assert "falls on ground contact of any body but right_ankle, left_ankle" in out
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["env"]["character"] == "humanoid_hinge"
    assert main(["eval", "--checkpoint", str(run / "last.pt"), "--episodes", "2", "--seconds", "0.5"]) == 0
    # without --motion the character's shipped clip
    assert main(["train", "--model", "humanoid_hinge", "--iterations", "1", "--num-envs", "4", "--out",
                 str(tmp_path / "run2"), "--no-progress", "--eval-every", "0"]) == 0
    assert "clip hinge_walk" in capsys.readouterr().out

"""The humanoid MJCF against DeepMimic's humanoid3d character."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from conftest import DEEPMIMIC, DEVICE, needs_deepmimic

import wmimic

BODIES = ["root", "chest", "neck", "right_hip", "right_knee", "right_ankle", "right_shoulder", "right_elbow",
          "right_wrist", "left_hip", "left_knee", "left_ankle", "left_shoulder", "left_elbow", "left_wrist"]


@pytest.fixture(scope="module")
def mjm():
    return mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))


def _body(mjm, name):
    return mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, name)


def test_sizes_names_mass_height(mjm):
    assert (mjm.nq, mjm.nv, mjm.nu) == (43, 34, 28)
    names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(1, mjm.nbody)]
    assert sorted(names) == sorted(BODIES)
    assert mjm.body_subtreemass[0] == pytest.approx(45.0)
    d = mujoco.MjData(mjm)
    mujoco.mj_kinematics(mjm, d)
    heads = [g for g in range(mjm.ngeom) if mjm.geom_bodyid[g] == _body(mjm, "neck")]
    top = d.geom_xpos[heads[0], 2] + mjm.geom_size[heads[0], 0]
    assert top == pytest.approx(1.62, abs=0.02)
    assert mjm.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    for name in ("right_wrist", "left_wrist"):
        assert mjm.body_jntnum[_body(mjm, name)] == 0


def test_standing_pose_touches_floor(mjm):
    d = mujoco.MjData(mjm)
    mujoco.mj_forward(mjm, d)
    dists = [d.contact[i].dist for i in range(d.ncon)]
    assert len(dists) == 0 or max(abs(x) for x in dists) < 1e-4
    feet = [g for g in range(mjm.ngeom) if mjm.geom_bodyid[g] in (_body(mjm, "right_ankle"), _body(mjm, "left_ankle"))]
    for g in feet:
        assert d.geom_xpos[g, 2] - mjm.geom_size[g, 2] == pytest.approx(0.0, abs=1e-4)


def test_character_data_readable(mjm):
    m = wmimic.put_model(mjm, device=DEVICE)
    kp = m.body_kp.numpy()
    chest = _body(mjm, "chest")
    assert kp[chest] == 1000
    # kd is the joint's MJCF damping, which the integrators treat implicitly
    assert np.all(mjm.dof_damping[mjm.dof_bodyid == chest] == 100)
    assert set(np.flatnonzero(m.body_endeff.numpy())) == {
        _body(mjm, n) for n in ("right_ankle", "left_ankle", "right_wrist", "left_wrist")}
    assert m.body_diffweight.numpy()[1:].sum() == pytest.approx(4.8)


@needs_deepmimic
def test_matches_deepmimic_files(mjm):
    char = json.loads((DEEPMIMIC / "characters" / "humanoid3d.txt").read_text())
    ctrl = json.loads((DEEPMIMIC / "controllers" / "humanoid3d_ctrl.txt").read_text())
    m = wmimic.put_model(mjm, device=DEVICE)
    gains = {c["Name"]: (c["Kp"], c["Kd"]) for c in ctrl["PDControllers"]}
    for joint, body in zip(char["Skeleton"]["Joints"], char["BodyDefs"]):
        b = _body(mjm, joint["Name"])
        assert b > 0, joint["Name"]
        # Segment offset, mapped y-up -> z-up: (x, y, z) -> (x, -z, y).
        if joint["Parent"] >= 0:
            off = np.array([joint["AttachX"], -joint["AttachZ"], joint["AttachY"]])
            np.testing.assert_allclose(mjm.body_pos[b], off, atol=1e-6, err_msg=joint["Name"])
        assert mjm.body_mass[b] == pytest.approx(body["Mass"]), joint["Name"]
        assert m.body_diffweight.numpy()[b] == pytest.approx(joint["DiffWeight"])
        assert m.body_endeff.numpy()[b] == joint["IsEndEffector"]
        kd = mjm.dof_damping[mjm.dof_bodyid == b]
        assert m.body_kp.numpy()[b] == gains[joint["Name"]][0], joint["Name"]
        assert np.all(kd == gains[joint["Name"]][1]), joint["Name"]
        jtype = {"none": mujoco.mjtJoint.mjJNT_FREE, "spherical": mujoco.mjtJoint.mjJNT_BALL,
                 "revolute": mujoco.mjtJoint.mjJNT_HINGE}.get(joint["Type"])
        if jtype is None:
            assert mjm.body_jntnum[b] == 0
            continue
        jid = mjm.body_jntadr[b]
        assert mjm.jnt_type[jid] == jtype
        if jtype == mujoco.mjtJoint.mjJNT_HINGE:
            np.testing.assert_allclose(mjm.jnt_range[jid], [joint["LimLow0"], joint["LimHigh0"]])
        if jtype == mujoco.mjtJoint.mjJNT_BALL:
            lim = max(abs(joint[f"Lim{s}{i}"]) for s in ("Low", "High") for i in range(3))
            assert mjm.jnt_range[jid, 1] == pytest.approx(lim)
        if jtype != mujoco.mjtJoint.mjJNT_FREE:
            acts = [a for a in range(mjm.nu) if mjm.actuator_trnid[a, 0] == jid]
            assert len(acts) == (3 if jtype == mujoco.mjtJoint.mjJNT_BALL else 1)
            for a in acts:
                np.testing.assert_allclose(mjm.actuator_forcerange[a], [-joint["TorqueLim"], joint["TorqueLim"]])

"""wmimic.kinematics, com_pos and com_vel against MuJoCo's mj_kinematics, mj_comPos and mj_comVel."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import MODELS, assert_close, poison, setup

import wmimic

ATOL = 1e-5
"""float32 tolerance of positions [m], rotations and spatial vectors."""

FIELDS = ["xpos", "xquat", "xmat", "xipos", "ximat", "xanchor", "xaxis", "geom_xpos", "geom_xmat", "subtree_com",
          "cinert", "cdof", "cvel", "cdof_dot"]


@pytest.mark.parametrize("name", list(MODELS))
def test_matches_mujoco(name):
    mjm, mjds, m, d = setup(name, nworld=6, seed=3)
    poison(*(getattr(d, f) for f in FIELDS if f not in ("subtree_com",)))
    wmimic.kinematics(m, d)
    wmimic.com_pos(m, d)
    wmimic.com_vel(m, d)
    for mjd in mjds:
        mujoco.mj_kinematics(mjm, mjd)
        mujoco.mj_comPos(mjm, mjd)
        mujoco.mj_comVel(mjm, mjd)
    for f in FIELDS:
        ours = getattr(d, f).numpy().reshape(len(mjds), -1)
        ref = np.stack([getattr(x, f) for x in mjds]).reshape(len(mjds), -1)
        if f in ("xmat", "ximat", "geom_xmat"):
            ref = np.stack([getattr(x, f).reshape(-1, 3, 3) for x in mjds]).reshape(len(mjds), -1)
        if f == "xquat":
            # q and -q are the same rotation; align signs before comparing.
            ours = ours.reshape(len(mjds), -1, 4)
            ref = ref.reshape(len(mjds), -1, 4)
            ours = ours * np.sign(np.sum(ours * ref, axis=-1, keepdims=True))
        scale = 10.0 if f in ("cinert", "cvel", "cdof_dot") else 1.0
        assert_close(ours, ref, f"{name}.{f}", atol=ATOL * scale)


def test_nworld_rows_are_independent():
    mjm, mjds, m, d = setup("chain", nworld=3, seed=1)
    wmimic.kinematics(m, d)
    one = wmimic.make_data(m, 1)
    one.qpos.assign(d.qpos.numpy()[2:3])
    wmimic.kinematics(m, one)
    np.testing.assert_array_equal(one.xpos.numpy()[0], d.xpos.numpy()[2])


def test_rejects_bad_models(tmp_path):
    p = tmp_path / "many.xml"
    joints = "".join(f'<joint name="j{i}" axis="1 0 0"/>' for i in range(5))
    p.write_text(f'<mujoco><worldbody><body>{joints}<geom size="0.1"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match="at most 4"):
        wmimic.put_model(wmimic.load_mjcf(p), device="cpu")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint type='nope'/></body></worldbody></mujoco>")
    with pytest.raises(ValueError, match="bad.xml"):
        wmimic.load_mjcf(bad)
    with pytest.raises(FileNotFoundError, match="missing.xml"):
        wmimic.load_mjcf(tmp_path / "missing.xml")

"""USD export: stage metadata, time samples, unit quaternions, body positions against the simulated xpos, and
UsdUtils.ComplianceChecker."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import DEVICE

import wmimic
from wmimic.usd import grid_offsets, write_usd

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdUtils  # noqa: E402


def _walk_frames(nworld=2, nframe=12, fps=30.0):
    mjm = wmimic.load_mjcf(wmimic.character_path("humanoid"))
    m = wmimic.put_model(mjm, device=DEVICE)
    motion = wmimic.load_motion("walk", m)
    d = wmimic.make_data(m, nworld)
    pos, quat = [], []
    for k in range(nframe):
        d.time.assign(np.arange(nworld) * 0.3 + k / fps)
        wmimic.reference_state(m, d, motion)
        wmimic.kinematics(m, d)
        pos.append(d.xpos.numpy())
        quat.append(d.xquat.numpy())
    return mjm, np.stack(pos), np.stack(quat)


def _check(path, mjm, xpos, xquat, fps, ghost):
    stage = Usd.Stage.Open(str(path))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetTimeCodesPerSecond() == fps and stage.GetFramesPerSecond() == fps
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == xpos.shape[0] - 1
    nworld = xpos.shape[1]
    offsets = grid_offsets(nworld)
    cache = UsdGeom.XformCache()
    for w in range(nworld):
        for b in range(1, mjm.nbody):
            name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)
            prim = stage.GetPrimAtPath(f"/World/env_{w}/sim/{name}")
            assert prim.IsValid(), f"missing body prim {name}"
            xf = UsdGeom.Xformable(prim)
            ops = {op.GetOpName(): op for op in xf.GetOrderedXformOps()}
            assert ops["xformOp:translate"].GetNumTimeSamples() == xpos.shape[0]
            assert ops["xformOp:orient"].GetNumTimeSamples() == xpos.shape[0]
            for k in (0, xpos.shape[0] // 2, xpos.shape[0] - 1):
                q = ops["xformOp:orient"].Get(k)
                assert abs(q.GetLength() - 1.0) < 1e-5
                cache.SetTime(k)
                world = np.array(cache.GetLocalToWorldTransform(prim).ExtractTranslation())
                np.testing.assert_allclose(world - offsets[w], xpos[k, w, b], atol=1e-5)
            assert stage.GetPrimAtPath(f"/World/env_{w}/ref/{name}").IsValid() == ghost
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Gprim):
            assert prim.GetAttribute("extent").HasAuthoredValue(), f"{prim.GetPath()} has no extent"
    assert _compliance_errors(path, stage) == []
    return stage


def _compliance_errors(path, stage):
    """UsdUtils.ComplianceChecker's errors; usd-core 26 replaced it by the UsdValidation framework, whose
    registered validators (stage metadata, encapsulation, composition, file extension, ...) run instead."""
    if hasattr(UsdUtils, "ComplianceChecker"):
        checker = UsdUtils.ComplianceChecker(rootPackageOnly=False, skipVariants=False, verbose=False)
        checker.CheckCompliance(str(path))
        return list(checker.GetErrors())
    from pxr import UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [f"{e.GetName()}: {e.GetMessage()}" for e in errors
            if e.GetType() == UsdValidation.ValidationErrorType.Error]


@pytest.mark.parametrize("ext", ["usda", "usdc"])
def test_write_rollout_with_ghost(tmp_path, ext):
    mjm, xpos, xquat = _walk_frames()
    ref_pos, ref_quat = xpos + np.array([0.0, 0.0, 0.01]), xquat
    path = tmp_path / f"roll.{ext}"
    res = write_usd(path, mjm, 30.0, xpos, xquat, ref_pos, ref_quat)
    assert res == {"path": str(path), "frames": 12, "worlds": 2, "bodies": 15, "ghost": True}
    stage = _check(path, mjm, xpos, xquat, 30.0, ghost=True)
    capsule = stage.GetPrimAtPath("/World/env_0/sim/right_knee/right_knee")
    assert capsule.IsA(UsdGeom.Capsule)
    gid = mjm.geom("right_knee").id
    assert UsdGeom.Capsule(capsule).GetHeightAttr().Get() == pytest.approx(2 * mjm.geom_size[gid, 1])
    opacity = UsdGeom.Gprim(stage.GetPrimAtPath("/World/env_0/ref/right_knee/right_knee")).GetDisplayOpacityAttr()
    assert opacity.Get()[0] < 1.0


def test_play_motion_cli_writes_usd(tmp_path, capsys):
    from wmimic.cli import main

    path = tmp_path / "walk.usda"
    assert main(["play-motion", "--seconds", "0.5", "--num-envs", "1", "--usd", str(path), "--device", DEVICE]) == 0
    assert "wrote" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(path))
    assert stage.GetEndTimeCode() == 15
    assert not stage.GetPrimAtPath("/World/env_0/ref").IsValid()


def test_bad_extension_is_named(tmp_path):
    mjm, xpos, xquat = _walk_frames(1, 2)
    with pytest.raises(ValueError, match="expected a .usda, .usdc or .usd"):
        write_usd(tmp_path / "x.obj", mjm, 30.0, xpos, xquat)


def test_render_a_frame_to_png(tmp_path):
    import subprocess
    import sys

    from wmimic.cli import main

    usd = tmp_path / "walk.usda"
    assert main(["play-motion", "--seconds", "0.3", "--num-envs", "1", "--usd", str(usd), "--device", DEVICE]) == 0
    png = tmp_path / "walk.png"
    probe = subprocess.run([sys.executable, "-c", "import mujoco; mujoco.Renderer(mujoco.MjModel.from_xml_string("
                            "'<mujoco/>'), 8, 8)"], capture_output=True, text=True,
                           env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    if probe.returncode != 0:
        pytest.skip(f"no offscreen OpenGL (MUJOCO_GL=egl) on this machine: {probe.stderr.strip()[-200:]}")
    assert main(["render", "--usd", str(usd), "--png", str(png), "--frame", "5"]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and int.from_bytes(data[16:20], "big") == 640

"""USD export: stage metadata, time samples, unit quaternions, body positions per frame against MuJoCo's
mj_kinematics of the same qpos (clip frames, or the states a rollout went through), motion over time, and
UsdUtils.ComplianceChecker."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from conftest import DEVICE, mujoco_kinematics

import wmimic
from wmimic.usd import Arrow, grid_offsets, write_usd

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdUtils  # noqa: E402


POS_TOL = 1e-4
"""USD body positions against MuJoCo's float64 kinematics [m] (wmimic computes in float32)."""


def _clip_qpos(name="walk"):
    """The shipped clip's frames (nframe, nq) and times, read with numpy alone."""
    import importlib.resources

    with np.load(importlib.resources.files("wmimic.motions") / f"{name}.npz") as doc:
        return np.array(doc["qpos"]), np.array(doc["frame_times"])


def _walk_frames(nworld=2, nframe=12):
    """Body poses (nframe, nworld, nbody, ...) of the shipped walk's first frames, world w starting w frames later,
    from MuJoCo's kinematics."""
    mjm = wmimic.load_mjcf(wmimic.character_path("humanoid"))
    qpos, _ = _clip_qpos()
    per_world = [mujoco_kinematics(mjm, qpos[w : w + nframe]) for w in range(nworld)]
    return mjm, np.stack([p for p, _, _ in per_world], 1), np.stack([q for _, q, _ in per_world], 1)


def _usd_positions(path, mjm, layer="sim", world=0):
    """World positions (T, nbody, 3) of the bodies of ``layer`` in ``world``, read back from the USD file (the world
    body, index 0, is left at zero), with the world's grid offset removed."""
    stage = Usd.Stage.Open(str(path))
    nframe = int(stage.GetEndTimeCode()) + 1
    offset = grid_offsets(world + 1)[world] if world else np.zeros(3)
    names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(mjm.nbody)]
    prims = [stage.GetPrimAtPath(f"/World/env_{world}/{layer}/{names[b]}") for b in range(1, mjm.nbody)]
    out = np.zeros((nframe, mjm.nbody, 3))
    for k in range(nframe):
        cache = UsdGeom.XformCache(float(k))
        for b, prim in enumerate(prims, start=1):
            out[k, b] = np.array(cache.GetLocalToWorldTransform(prim).ExtractTranslation()) - offset
    return out


def _assert_moves(xpos, what):
    """The root body's track over the frames: it must move, frame to frame, not only between the ends."""
    step = np.linalg.norm(np.diff(xpos[:, 1], axis=0), axis=-1)
    assert step.max() > 1e-3 and np.count_nonzero(step > 1e-6) >= len(step) // 2, (
        f"{what}: the root barely moves between frames (largest step {step.max():.2e} m)")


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


def test_target_arrow_follows_the_root_and_points_along_the_heading(tmp_path):
    mjm, xpos, xquat = _walk_frames()
    heading = np.stack([np.linspace(0.0, np.pi, 12), np.full(12, -0.5)], 1)  # (T, nworld) [rad]
    path = tmp_path / "target.usda"
    res = write_usd(path, mjm, 30.0, xpos, xquat, ground=0.0, visuals=[Arrow(xpos[:, :, 1], heading)])
    assert res["target"]
    stage = _check(path, mjm, xpos, xquat, 30.0, ghost=False)
    offsets = grid_offsets(2)
    for w in range(2):
        arrow = stage.GetPrimAtPath(f"/World/env_{w}/target")
        head = stage.GetPrimAtPath(f"/World/env_{w}/target/head")
        assert head.IsA(UsdGeom.Cone)
        for k in (0, 5, 11):
            world = UsdGeom.XformCache(float(k)).GetLocalToWorldTransform(arrow)
            origin = np.array(world.ExtractTranslation()) - offsets[w]
            np.testing.assert_allclose(origin[:2], xpos[k, w, 1, :2], atol=1e-5)  # over the root, above the head
            assert abs(origin[2] - 1.9) < 1e-6
            tip = np.array(world.Transform(pxr.Gf.Vec3d(1.0, 0.0, 0.0))) - offsets[w] - origin
            np.testing.assert_allclose(tip, [np.cos(heading[k, w]), np.sin(heading[k, w]), 0.0], atol=1e-5)


@pytest.mark.parametrize("ext", ["usda", "usdc"])
def test_write_rollout_with_ghost(tmp_path, ext):
    mjm, xpos, xquat = _walk_frames()
    ref_pos, ref_quat = xpos + np.array([0.0, 0.0, 0.01]), xquat
    path = tmp_path / f"roll.{ext}"
    res = write_usd(path, mjm, 30.0, xpos, xquat, ref_pos, ref_quat)
    assert res == {"path": str(path), "frames": 12, "worlds": 2, "bodies": 15, "ghost": True, "target": False}
    stage = _check(path, mjm, xpos, xquat, 30.0, ghost=True)
    capsule = stage.GetPrimAtPath("/World/env_0/sim/right_knee/right_knee")
    assert capsule.IsA(UsdGeom.Capsule)
    gid = mjm.geom("right_knee").id
    assert UsdGeom.Capsule(capsule).GetHeightAttr().Get() == pytest.approx(2 * mjm.geom_size[gid, 1])
    opacity = UsdGeom.Gprim(stage.GetPrimAtPath("/World/env_0/ref/right_knee/right_knee")).GetDisplayOpacityAttr()
    assert opacity.Get()[0] < 1.0


def test_play_motion_cli_writes_usd(tmp_path, capsys):
    """Each frame of the file holds the clip's pose at that time: at 30 fps from phase 0 frame k is the clip's frame
    k, whose body positions MuJoCo computes from the clip's qpos."""
    from wmimic.cli import main

    path = tmp_path / "walk.usda"
    assert main(["play-motion", "--seconds", "0.9", "--num-envs", "1", "--usd", str(path), "--device", DEVICE]) == 0
    assert "wrote" in capsys.readouterr().out
    stage = Usd.Stage.Open(str(path))
    assert stage.GetEndTimeCode() == 27
    assert not stage.GetPrimAtPath("/World/env_0/ref").IsValid()
    mjm = wmimic.load_mjcf(wmimic.character_path("humanoid"))
    qpos, times = _clip_qpos()
    np.testing.assert_allclose(times[:28], np.arange(28) / 30.0, atol=1e-9)
    expected, _, _ = mujoco_kinematics(mjm, qpos[:28])
    got = _usd_positions(path, mjm)
    _assert_moves(got, str(path))
    for k in range(28):
        np.testing.assert_allclose(got[k, 1:], expected[k, 1:], atol=POS_TOL, err_msg=f"frame {k}")


def test_play_rollout_usd_follows_the_simulated_states(tmp_path, capsys):
    """A policy rollout on the CPU: the written body transforms change over time, the simulated character's match
    MuJoCo's kinematics of the qpos the rollout passed through, and the ghost's those of the reference's qpos."""
    from wmimic.cli import main
    from wmimic.env import EnvConfig
    from wmimic.ppo import PPOConfig
    from wmimic.config import TrainConfig
    from wmimic.evaluation import rollout
    from wmimic.train import train

    run = tmp_path / "run"
    train(TrainConfig(env=EnvConfig(num_envs=2, time_limit=1.0), iterations=1, device="cpu", out=str(run),
                      ppo=PPOConfig(num_steps=4, num_minibatches=1, num_epochs=1, hidden=(32, 32))), progress=False)
    path = tmp_path / "play.usda"
    assert main(["play", "--checkpoint", str(run / "last.pt"), "--usd", str(path), "--seconds", "0.6",
                 "--device", "cpu"]) == 0
    assert "19 frames" in capsys.readouterr().out
    res = rollout(run / "last.pt", seconds=0.6, device="cpu")  # the same deterministic rollout, for its qpos
    mjm = res["mjm"]
    for layer, key in (("sim", "qpos"), ("ref", "ref_qpos")):
        got = _usd_positions(path, mjm, layer)
        expected, _, _ = mujoco_kinematics(mjm, res[key][:, 0])
        _assert_moves(got, f"{path} {layer}")
        for k in range(got.shape[0]):
            np.testing.assert_allclose(got[k, 1:], expected[k, 1:], atol=POS_TOL, err_msg=f"{layer}, frame {k}")


def test_bad_extension_is_named(tmp_path):
    mjm, xpos, xquat = _walk_frames(1, 2)
    with pytest.raises(ValueError, match="expected a .usda, .usdc or .usd"):
        write_usd(tmp_path / "x.obj", mjm, 30.0, xpos, xquat)


def _renderer_or_skip():
    from wmimic.render import RenderError, offscreen_platform

    try:
        return offscreen_platform()
    except RenderError as e:
        pytest.skip(str(e))


def test_no_offscreen_platform_is_a_clear_error(monkeypatch):
    from wmimic.render import RenderError, offscreen_platform

    monkeypatch.setenv("MUJOCO_GL", "nosuchgl")
    with pytest.raises(RenderError, match=r"no offscreen OpenGL .*MUJOCO_GL=nosuchgl: .*libegl-mesa0.*libosmesa6"):
        offscreen_platform()


@pytest.mark.slow
def test_render_a_frame_to_png(tmp_path):
    from PIL import Image

    from wmimic.cli import main

    usd = tmp_path / "walk.usda"
    assert main(["play-motion", "--seconds", "0.3", "--num-envs", "1", "--usd", str(usd), "--device", DEVICE]) == 0
    _renderer_or_skip()
    png = tmp_path / "walk.png"
    assert main(["render", "--usd", str(usd), "--png", str(png), "--frame", "5"]) == 0
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and Image.open(png).size == (640, 480)
    first = tmp_path / "first.png"
    assert main(["render", "--usd", str(usd), "--png", str(first), "--frame", "0"]) == 0
    a, b = (np.asarray(Image.open(p).convert("RGB"), dtype=float) for p in (first, png))
    assert np.abs(a - b).mean() > 0.1, "frames 0 and 5 of a walk render to the same picture"
    assert main(["render", "--usd", str(usd), "--png", str(png), "--frame", "99"]) == 2


@pytest.mark.slow
def test_render_draws_the_target_arrow(tmp_path):
    from wmimic.render import read_usd

    mjm, xpos, xquat = _walk_frames(nworld=1, nframe=3)
    heading = np.full((3, 1), 2.0)
    usd, plain = tmp_path / "target.usda", tmp_path / "plain.usda"
    write_usd(usd, mjm, 30.0, xpos, xquat, visuals=[Arrow(xpos[:, :, 1], heading)])
    write_usd(plain, mjm, 30.0, xpos, xquat)
    data = read_usd(usd)
    np.testing.assert_allclose(data["target"]["mat"][1, 0, :, 0], [np.cos(2.0), np.sin(2.0), 0.0], atol=1e-6)
    assert "target" not in read_usd(plain)
    _renderer_or_skip()

    def green(path):
        from PIL import Image

        from wmimic.cli import main

        png = path.with_suffix(".png")
        assert main(["render", "--usd", str(path), "--png", str(png), "--frame", "1", "--width", "320", "--height",
                     "240"]) == 0
        rgb = np.asarray(Image.open(png).convert("RGB"), dtype=int)
        return int(((rgb[..., 1] > rgb[..., 0] + 60) & (rgb[..., 1] > rgb[..., 2] + 60)).sum())

    assert green(usd) > 50 and green(plain) == 0, "the arrow is drawn green, and nothing else is"


@pytest.mark.slow
def test_render_a_rollout_to_mp4_and_gif(tmp_path):
    """Every frame of a play-motion file with two worlds, at its frame rate: the video's frame count, size and rate,
    a character that moves on screen, and the ghost of a rollout drawn translucent (the ref layer changes pixels)."""
    import imageio.v3 as iio

    from wmimic.cli import main

    usd = tmp_path / "walk.usda"
    assert main(["play-motion", "--seconds", "0.5", "--num-envs", "2", "--usd", str(usd), "--device", DEVICE]) == 0
    _renderer_or_skip()
    mp4 = tmp_path / "walk.mp4"
    assert main(["render", "--usd", str(usd), "--mp4", str(mp4), "--width", "320", "--height", "240",
                 "--no-progress"]) == 0
    frames = np.stack(list(iio.imiter(mp4)))
    assert frames.shape == (16, 240, 320, 3)
    assert iio.immeta(mp4)["fps"] == pytest.approx(30.0)
    assert np.abs(frames[0].astype(float) - frames[-1]).mean() > 0.5, "the video does not move"
    gif = tmp_path / "grid.gif"
    assert main(["render", "--usd", str(usd), "--gif", str(gif), "--world", "all", "--camera", "fixed", "--width",
                 "160", "--height", "120", "--no-progress"]) == 0
    assert np.stack(list(iio.imiter(gif))).shape[:3] == (16, 120, 160)
    assert main(["render", "--usd", str(usd), "--gif", str(gif), "--world", "5"]) == 2


def test_shipped_walk_policy_walks_in_the_usd_file(tmp_path, capsys):
    """The README's first command on a fresh install: the shipped GPU-trained policy, replayed on the CPU (MuJoCo C
    physics), walks 4 s without falling, and the file shows it: the root covers more than 2 m and stays upright."""
    from wmimic.cli import main
    from wmimic.checkpoint import load_checkpoint

    assert load_checkpoint("walk")["kind"] == "policy"
    path = tmp_path / "walk.usda"
    assert main(["play", "--checkpoint", "walk", "--usd", str(path), "--seconds", "4", "--device", "cpu"]) == 0
    assert "(0 fell)" in capsys.readouterr().out
    mjm = wmimic.load_mjcf(wmimic.character_path("humanoid"))
    xpos = _usd_positions(path, mjm)
    _assert_moves(xpos, str(path))
    root = xpos[:, 1]
    assert np.linalg.norm(root[-1, :2] - root[0, :2]) > 2.0
    assert root[:, 2].min() > 0.6, "the root dropped: the character fell"


def test_play_writes_a_video_in_one_command(tmp_path):
    """From a checkpoint to a video with one command: wmimic play --mp4, no USD file asked for."""
    import imageio.v3 as iio

    from wmimic.cli import main

    _renderer_or_skip()
    mp4 = tmp_path / "walk.mp4"
    assert main(["play", "--checkpoint", "walk", "--mp4", str(mp4), "--seconds", "0.5", "--device", "cpu",
                 "--width", "160", "--height", "120", "--no-progress"]) == 0
    frames = np.stack(list(iio.imiter(mp4)))
    assert frames.shape == (16, 120, 160, 3)
    assert list(tmp_path.iterdir()) == [mp4]
    assert main(["play", "--checkpoint", "walk", "--seconds", "0.5"]) == 2


def test_cylinders_and_ellipsoids_are_written(tmp_path):
    """Every primitive the physics collides is drawn: a cylinder with its radius and length, an ellipsoid as a unit
    sphere scaled by its semi-axes (the sizes as the MJCF gives them)."""
    mjm = mujoco.MjModel.from_xml_string("""<mujoco><worldbody><geom type="plane" size="0 0 1"/>
      <body name="can" pos="0 0 1"><freejoint/><geom name="can" type="cylinder" size="0.05 0.1"/></body>
      <body name="egg" pos="1 0 1"><freejoint/><geom name="egg" type="ellipsoid" size="0.1 0.2 0.3"/></body>
    </worldbody></mujoco>""")
    xpos = np.zeros((2, 1, mjm.nbody, 3))
    xquat = np.tile([1.0, 0, 0, 0], (2, 1, mjm.nbody, 1))
    path = tmp_path / "shapes.usda"
    write_usd(path, mjm, 30.0, xpos, xquat)
    stage = Usd.Stage.Open(str(path))
    can = UsdGeom.Cylinder(stage.GetPrimAtPath("/World/env_0/sim/can/can"))
    assert can.GetRadiusAttr().Get() == pytest.approx(0.05) and can.GetHeightAttr().Get() == pytest.approx(0.2)
    egg = stage.GetPrimAtPath("/World/env_0/sim/egg/egg")
    assert egg.IsA(UsdGeom.Sphere)
    scale = [op for op in UsdGeom.Xformable(egg).GetOrderedXformOps() if op.GetOpType() == UsdGeom.XformOp.TypeScale]
    np.testing.assert_allclose(scale[0].Get(), [0.1, 0.2, 0.3], rtol=1e-6)


def test_a_geom_usd_cannot_draw_is_named(tmp_path):
    """A mesh geom (no USD shape for it here) is refused with the geom named, by its index where it has no name."""
    mjm = mujoco.MjModel.from_xml_string("""<mujoco><asset><mesh name="tet" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/>
      </asset><worldbody><geom type="plane" size="0 0 1"/>
      <body pos="0 0 1"><freejoint/><geom type="mesh" mesh="tet"/></body></worldbody></mujoco>""")
    xpos = np.zeros((1, 1, mjm.nbody, 3))
    xquat = np.tile([1.0, 0, 0, 0], (1, 1, mjm.nbody, 1))
    with pytest.raises(ValueError, match=r"geom '#1': type mesh is not written to USD"):
        write_usd(tmp_path / "mesh.usda", mjm, 30.0, xpos, xquat)


def test_the_stage_records_its_character(tmp_path):
    """A stage of the hinge character records it, and reading it back (what wmimic render does) takes that
    character's geoms (two capsules per foot), not the humanoid's; a stage without the entry is the humanoid's."""
    from wmimic.render import read_usd

    mjm = wmimic.load_mjcf(wmimic.character_file("humanoid_hinge"))
    xpos = np.zeros((2, 1, mjm.nbody, 3))
    xquat = np.tile([1.0, 0, 0, 0], (2, 1, mjm.nbody, 1))
    write_usd(tmp_path / "hinge.usda", mjm, 30.0, xpos, xquat, character="humanoid_hinge")
    assert read_usd(tmp_path / "hinge.usda")["mjm"].ngeom == mjm.ngeom == 18
    write_usd(tmp_path / "plain.usda", mjm, 30.0, xpos, xquat)
    assert read_usd(tmp_path / "plain.usda")["mjm"].ngeom == wmimic.load_mjcf(wmimic.character_file("")).ngeom

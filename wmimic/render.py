"""Pictures and videos of written USD rollouts (``wmimic render``), drawn by MuJoCo's offscreen renderer.

What is drawn is what the file holds: the body transforms are read back from the USD stage per time code, and each
body's geoms (from the character's MJCF) are added to a MuJoCo scene at those poses, the simulated character opaque
and the reference ghost (``ref/``, when the file has one) translucent. The scene itself is a floor, a sky, the headlight
and one light. MuJoCo picks its OpenGL platform when first imported, so rendering runs in a fresh process
(``python -m wmimic.render``) with ``MUJOCO_GL`` set to the first offscreen platform that works here: the variable's
own value when set, else ``egl`` (a GPU's EGL, or Mesa's software EGL on a CPU-only machine), then ``osmesa``.

Videos are encoded by imageio: MP4 (H.264) through its ffmpeg plugin (``imageio-ffmpeg``, which carries an ffmpeg
binary), GIF through Pillow.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile

import numpy as np

PLATFORMS = ("egl", "osmesa")
"""Offscreen OpenGL platforms of MuJoCo (``MUJOCO_GL``), tried in this order."""
SIM_RGBA = (0.9, 0.55, 0.3, 1.0)
REF_RGBA = (0.35, 0.55, 0.95, 0.3)
FLOOR_RGBA = (0.55, 0.6, 0.65, 1.0)
TARGET_RGBA = (0.2, 0.8, 0.3, 1.0)


class RenderError(RuntimeError):
    """No offscreen OpenGL, or a file that cannot be rendered; the message says which and what is missing."""


def offscreen_platform() -> str:
    """The first of ``MUJOCO_GL`` (when set) or :data:`PLATFORMS` under which MuJoCo renders a picture here.

    Raises:
      RenderError: naming each platform tried and why it failed, with the packages that provide them.
    """
    tried = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else list(PLATFORMS)
    probe = "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); r.render()"
    failures = []
    for platform in tried:
        with tempfile.TemporaryDirectory() as cwd:  # where a failing MuJoCo leaves its MUJOCO_LOG.TXT
            r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, cwd=cwd,
                               check=False, env={**os.environ, "MUJOCO_GL": platform, "PYOPENGL_PLATFORM": platform})
        if r.returncode == 0:
            return platform
        last = (r.stderr.strip().splitlines() or ["no message"])[-1]
        failures.append(f"MUJOCO_GL={platform}: {last}")
    raise RenderError("no offscreen OpenGL for MuJoCo's renderer here (" + "; ".join(failures) + "). Install EGL "
                      "(Debian: libegl1 with libegl-mesa0, Mesa's software EGL, on a machine without a GPU) or "
                      "OSMesa (libosmesa6), or set MUJOCO_GL to a platform that works")


def _scene_xml(width: int, height: int, ground: float) -> str:
    r, g, b, a = FLOOR_RGBA
    return f"""<mujoco>
  <visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="{r} {g} {b}" rgb2="{r * 0.85} {g * 0.85} {b * 0.85}"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.8 0.87 0.95" rgb2="0.55 0.65 0.8" width="64"
             height="64"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true" castshadow="true"/>
    <geom type="plane" size="0 0 0.05" pos="0 0 {ground}" material="grid" rgba="{r} {g} {b} {a}"/>
  </worldbody>
</mujoco>"""


def read_usd(usd_path: str | os.PathLike, character: str | None = None) -> dict:
    """The body poses a stage written by :func:`wmimic.usd.write_usd` holds: ``sim`` and (when present) ``ref``
    world positions (T, nworld, nbody, 3) and rotation matrices (T, nworld, nbody, 3, 3) with the grid offsets
    included, the heading task's ``target`` arrows (when present: position (T, nworld, 3) and rotation
    (T, nworld, 3, 3), the arrow along its x axis), the strike task's ``target_sphere`` (position, colour
    (T, nworld, 3) and radius), the offsets (nworld, 3), the frame rate and the ground height. The character's geoms
    come from ``character``, else the one the stage records (``wmimic:character``), else the shipped humanoid."""
    import mujoco
    from pxr import Usd, UsdGeom

    import wmimic
    from wmimic.usd import CHARACTER_KEY

    stage = Usd.Stage.Open(os.fspath(usd_path))
    if not stage:
        raise FileNotFoundError(f"{usd_path}: cannot open as a USD stage")
    character = character or stage.GetRootLayer().customLayerData.get(CHARACTER_KEY, "")
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_file(character))
    nworld = 0
    while stage.GetPrimAtPath(f"/World/env_{nworld}").IsValid():
        nworld += 1
    if nworld == 0:
        raise ValueError(f"{usd_path}: no /World/env_0: not a file written by wmimic play or play-motion")
    nframe = round(stage.GetEndTimeCode() - stage.GetStartTimeCode()) + 1
    names = [mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(mjm.nbody)]
    layers = ["sim"] + (["ref"] if stage.GetPrimAtPath("/World/env_0/ref").IsValid() else [])
    out = {"path": os.fspath(usd_path), "fps": float(stage.GetTimeCodesPerSecond()), "mjm": mjm, "nframe": nframe,
           "nworld": nworld}
    ground = stage.GetPrimAtPath("/World/Ground")
    out["ground"] = float(UsdGeom.Mesh(ground).GetPointsAttr().Get()[0][2]) if ground.IsValid() else 0.0
    cache = UsdGeom.XformCache(0.0)
    out["offsets"] = np.array([cache.GetLocalToWorldTransform(stage.GetPrimAtPath(f"/World/env_{w}"))
                               .ExtractTranslation() for w in range(nworld)])
    for layer in layers:
        prims = []
        for w in range(nworld):
            row = []
            for b in range(1, mjm.nbody):
                prim = stage.GetPrimAtPath(f"/World/env_{w}/{layer}/{names[b]}")
                if not prim.IsValid():
                    raise ValueError(f"{usd_path}: no body {names[b]!r} under /World/env_{w}/{layer}: the file was "
                                     f"written for another character than {character or 'the shipped humanoid'}")
                row.append(prim)
            prims.append(row)
        pos = np.zeros((nframe, nworld, mjm.nbody, 3))
        mat = np.tile(np.eye(3), (nframe, nworld, mjm.nbody, 1, 1))
        for k in range(nframe):
            cache.SetTime(stage.GetStartTimeCode() + k)
            for w in range(nworld):
                for b, prim in enumerate(prims[w], start=1):
                    m4 = np.array(cache.GetLocalToWorldTransform(prim)).T  # USD row vectors -> column convention
                    pos[k, w, b], mat[k, w, b] = m4[:3, 3], m4[:3, :3]
        out[layer] = {"pos": pos, "mat": mat}
    terrain = stage.GetPrimAtPath("/World/Terrain")
    if terrain.IsValid():  # static boxes in world coordinates, which the worlds share
        boxes = []
        for prim in terrain.GetChildren():
            m4 = np.array(cache.GetLocalToWorldTransform(prim)).T
            scale = np.linalg.norm(m4[:3, :3], axis=0)  # the Cube's half sizes (a cube of size 2, scaled)
            boxes.append((m4[:3, 3], m4[:3, :3] / scale, scale))
        out["terrain"] = boxes
    if stage.GetPrimAtPath("/World/env_0/target").IsValid():
        arrows = [stage.GetPrimAtPath(f"/World/env_{w}/target") for w in range(nworld)]
        pos, mat = np.zeros((nframe, nworld, 3)), np.zeros((nframe, nworld, 3, 3))
        for k in range(nframe):
            cache.SetTime(stage.GetStartTimeCode() + k)
            for w, prim in enumerate(arrows):
                m4 = np.array(cache.GetLocalToWorldTransform(prim)).T
                pos[k, w], mat[k, w] = m4[:3, 3], m4[:3, :3]
        out["target"] = {"pos": pos, "mat": mat}
    if stage.GetPrimAtPath("/World/env_0/target_sphere").IsValid():
        spheres = [UsdGeom.Sphere(stage.GetPrimAtPath(f"/World/env_{w}/target_sphere")) for w in range(nworld)]
        pos, rgb = np.zeros((nframe, nworld, 3)), np.zeros((nframe, nworld, 3))
        for k in range(nframe):
            cache.SetTime(stage.GetStartTimeCode() + k)
            for w, sphere in enumerate(spheres):
                pos[k, w] = np.array(cache.GetLocalToWorldTransform(sphere.GetPrim()).ExtractTranslation())
                rgb[k, w] = np.array(sphere.GetDisplayColorAttr().Get(stage.GetStartTimeCode() + k)[0])
        out["target_sphere"] = {"pos": pos, "rgb": rgb, "radius": float(spheres[0].GetRadiusAttr().Get())}
    return out


def _body_geoms(mjm) -> list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]]:
    """(type, body, size, position in the body, rotation (3, 3) in the body) of each geom drawn: all but the world
    body's and planes."""
    import mujoco

    geoms = []
    for g in range(mjm.ngeom):
        if mjm.geom_bodyid[g] == 0 or mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
            continue
        local = np.zeros(9)
        mujoco.mju_quat2Mat(local, mjm.geom_quat[g])
        geoms.append((int(mjm.geom_type[g]), int(mjm.geom_bodyid[g]), mjm.geom_size[g].astype(np.float64),
                      mjm.geom_pos[g].copy(), local.reshape(3, 3)))
    return geoms


def _add_character(scene, geoms, pos, mat, rgba):
    """Appends ``geoms`` (:func:`_body_geoms`) at the body poses pos (nbody, 3), mat (nbody, 3, 3) to an MjvScene."""
    import mujoco

    rgba = np.asarray(rgba, dtype=np.float32)
    for gtype, b, size, gpos, gmat in geoms:
        if scene.ngeom >= scene.maxgeom:
            raise RenderError(f"the scene holds at most {scene.maxgeom} geoms; render fewer worlds (--world N)")
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], gtype, size, pos[b] + mat[b] @ gpos, (mat[b] @ gmat).reshape(9),
                            rgba)
        scene.ngeom += 1


def _add_arrow(scene, pos, mat):
    """Appends the target-direction arrow (wmimic.usd.ARROW_LENGTH along the x axis of ``mat``) to an MjvScene."""
    import mujoco

    from wmimic.usd import ARROW_LENGTH

    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).reshape(9),
                        np.asarray(TARGET_RGBA, dtype=np.float32))
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, 0.05, pos, pos + ARROW_LENGTH * mat[:, 0])
    scene.ngeom += 1


def _add_box(scene, pos, mat, size):
    """A terrain box (its world centre, rotation and half sizes)."""
    import mujoco

    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_BOX, np.asarray(size, dtype=np.float64),
                        np.asarray(pos, dtype=np.float64), np.asarray(mat, dtype=np.float64).reshape(9),
                        np.array([0.55, 0.5, 0.45, 1.0], dtype=np.float32))
    scene.ngeom += 1


def _add_sphere(scene, pos, radius: float, rgb):
    """Appends the strike target, a translucent sphere, to an MjvScene."""
    import mujoco

    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), pos,
                        np.eye(3).reshape(9), np.array([*rgb, 0.6], dtype=np.float32))
    scene.ngeom += 1


def render_frames(data: dict, frames: list[int] | None = None, world: int | None = 0, camera: str = "follow",
                  width: int = 640, height: int = 480, progress: bool = False):
    """Yields (frame index, (height, width, 3) uint8 image) for ``frames`` (all when None) of a stage read by
    :func:`read_usd`.

    Args:
      world: which world of the grid; None draws every world.
      camera: ``follow`` keeps the character (the mean root of the drawn worlds) in view frame by frame; ``fixed``
        looks from one place at the whole track.
    """
    import mujoco

    usd_path, mjm, nworld = data["path"], data["mjm"], data["nworld"]
    if world is not None and not 0 <= world < nworld:
        raise ValueError(f"{usd_path}: no world {world}; the file holds worlds 0 to {nworld - 1}")
    if camera not in ("follow", "fixed"):
        raise ValueError(f"camera {camera!r}: expected follow or fixed")
    worlds = list(range(nworld)) if world is None else [world]
    frames = list(range(data["nframe"])) if frames is None else frames
    bad = [k for k in frames if not 0 <= k < data["nframe"]]
    if bad:
        raise ValueError(f"{usd_path}: no frame {bad[0]}; the file holds frames 0 to {data['nframe'] - 1}")
    shift = np.zeros(3) if world is None else data["offsets"][world]  # one world is drawn at the origin
    roots = data["sim"]["pos"][:, worlds, 1] - shift  # (T, nw, 3)
    track = roots.mean(1)
    xy = roots[..., :2].reshape(-1, 2)
    span = float(np.ptp(xy, axis=0).max()) if camera == "fixed" or world is None else 0.0
    scene_model = mujoco.MjModel.from_xml_string(_scene_xml(width, height, data["ground"]))
    scene_data = mujoco.MjData(scene_model)
    mujoco.mj_forward(scene_model, scene_data)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 3.2 + 0.8 * span, 120.0, -15.0
    center = 0.5 * (xy.min(0) + xy.max(0))
    geoms = _body_geoms(mjm)
    terrain = data.get("terrain", [])
    ngeom = (len(geoms) * (2 if "ref" in data else 1) + 2) * len(worlds) + len(terrain) + 16
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(frames), unit="frame", dynamic_ncols=True, desc="render", disable=None)
    with mujoco.Renderer(scene_model, height, width, max_geom=ngeom) as renderer:
        for k in frames:
            cam.lookat[:] = (center[0], center[1], 0.9) if camera == "fixed" else (track[k, 0], track[k, 1], 0.9)
            renderer.update_scene(scene_data, camera=cam)
            for pos, mat, size in terrain:
                _add_box(renderer.scene, pos - shift, mat, size)
            for w in worlds:
                for layer, rgba in (("ref", REF_RGBA), ("sim", SIM_RGBA)):
                    if layer in data:
                        _add_character(renderer.scene, geoms, data[layer]["pos"][k, w] - shift,
                                       data[layer]["mat"][k, w], rgba)
                if "target" in data:
                    _add_arrow(renderer.scene, data["target"]["pos"][k, w] - shift, data["target"]["mat"][k, w])
                if "target_sphere" in data:
                    ts = data["target_sphere"]
                    _add_sphere(renderer.scene, ts["pos"][k, w] - shift, ts["radius"], ts["rgb"][k, w])
            yield k, renderer.render().copy()
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()


def write_png(path: str | os.PathLike, rgb: np.ndarray):
    """Writes an (H, W, 3) uint8 image as a PNG file (Pillow, which imageio uses for GIFs too)."""
    from PIL import Image

    Image.fromarray(rgb).save(os.fspath(path))


def render(usd_path, out, kind: str, frame: int = 0, world: int | None = 0, camera: str = "follow",
           width: int = 640, height: int = 480, progress: bool = False) -> dict:
    """Renders a stage to ``out``: one ``frame`` as ``png``, or every frame as ``mp4`` or ``gif`` at the stage's
    frame rate. Returns what was written."""
    if kind not in ("png", "mp4", "gif"):
        raise ValueError(f"output kind {kind!r}: expected png, mp4 or gif")
    data = read_usd(usd_path)
    fps = data["fps"]
    if kind == "png":
        (_, img), = render_frames(data, [frame], world, camera, width, height)
        write_png(out, img)
        return {"path": os.fspath(out), "frames": 1, "size": [width, height], "fps": fps}
    import imageio.v2 as imageio

    if kind == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401 - imageio's ffmpeg plugin needs it
        except ImportError as e:
            raise RenderError("MP4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg)") from e
        writer = imageio.get_writer(os.fspath(out), format="FFMPEG", fps=fps, codec="libx264", quality=7,
                                    macro_block_size=8, ffmpeg_log_level="error")
    else:
        writer = imageio.get_writer(os.fspath(out), format="GIF", duration=1000.0 / fps, loop=0)
    n = 0
    with writer:
        for _, img in render_frames(data, None, world, camera, width, height, progress=progress):
            writer.append_data(img)
            n += 1
    return {"path": os.fspath(out), "frames": n, "size": [width, height], "fps": fps}


def render_in_subprocess(usd: str, kind: str, out: str, frame: int = 0, world: int | str = 0, camera: str = "follow",
                         width: int = 640, height: int = 480, progress: bool = True) -> int:
    """Renders a written USD file as :func:`render` does, in a fresh process (``python -m wmimic.render``) with
    ``MUJOCO_GL`` set to :func:`offscreen_platform`'s: MuJoCo picks its OpenGL platform when first imported, and
    the calling process may have imported it. ``world``: a world index or ``"all"``. Prints what was written.

    Returns:
      the render process's exit status (0 when written).
    """
    if not os.path.isfile(usd):
        raise FileNotFoundError(f"{usd}: no such USD file")
    platform = offscreen_platform()
    print(f"wmimic render: MuJoCo's offscreen renderer, OpenGL through MUJOCO_GL={platform}", file=sys.stderr)
    kwargs = {"usd_path": str(usd), "out": str(out), "kind": kind, "frame": frame,
              "world": None if world == "all" else int(world), "camera": camera, "width": width, "height": height,
              "progress": kind != "png" and progress}
    r = subprocess.run([sys.executable, "-m", "wmimic.render", json.dumps(kwargs)], stdout=subprocess.PIPE, text=True,
                       check=False, env={**os.environ, "MUJOCO_GL": platform, "PYOPENGL_PLATFORM": platform})
    if r.returncode != 0:
        return r.returncode
    res = json.loads(r.stdout.strip().splitlines()[-1])
    what = f"frame {frame}" if kind == "png" else f"{res['frames']} frames at {res['fps']:g} fps"
    print(f"wrote {res['path']}: {what}, {res['size'][0]}x{res['size'][1]}")
    return 0


def main(argv: list[str]) -> int:
    """``python -m wmimic.render JSON``: the keyword arguments of :func:`render` (run by ``wmimic render``)."""
    kwargs = json.loads(argv[0])
    try:
        res = render(**kwargs)
    except (FileNotFoundError, ValueError, RenderError) as e:
        print(f"wmimic render: error: {e}", file=sys.stderr)
        return 2
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""A still picture of a written USD rollout: one frame rendered with MuJoCo's offscreen renderer.

The body transforms are read back from the USD file (so the picture shows what the file holds), the geoms placed
from them with the MJCF's geom poses, and MuJoCo renders the scene (``MUJOCO_GL=egl`` or ``osmesa`` without a
display; the function sets egl when MUJOCO_GL is unset).
"""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np


def write_png(path: str | os.PathLike, rgb: np.ndarray):
    """Writes an (H, W, 3) uint8 image as a PNG file (zlib, no extra dependency)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def render_usd_frame(usd_path: str | os.PathLike, png_path: str | os.PathLike, frame: int = 0, world: int = 0,
                     width: int = 640, height: int = 480, character: str | None = None) -> dict:
    """Renders ``frame`` of world ``world`` of a stage written by :func:`wmimic.usd.write_usd` to ``png_path``."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco
    from pxr import Usd, UsdGeom

    import wmimic

    mjm = mujoco.MjModel.from_xml_path(character or wmimic.character_path("humanoid"))
    for g in range(mjm.ngeom):
        floor = mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
        mjm.geom_rgba[g] = (0.55, 0.6, 0.65, 1.0) if floor else (0.9, 0.55, 0.3, 1.0)
    mjm.vis.headlight.ambient[:] = 0.35
    mjm.vis.headlight.diffuse[:] = 0.6
    stage = Usd.Stage.Open(str(usd_path))
    if not stage:
        raise FileNotFoundError(f"{usd_path}: cannot open as a USD stage")
    cache = UsdGeom.XformCache(float(frame))
    env = stage.GetPrimAtPath(f"/World/env_{world}")
    if not env.IsValid():
        raise ValueError(f"{usd_path}: no world {world} (/World/env_{world})")
    offset = np.array(cache.GetLocalToWorldTransform(env).ExtractTranslation())
    d = mujoco.MjData(mjm)
    mujoco.mj_forward(mjm, d)
    for layer in ("sim", "ref"):
        if layer == "ref" and not stage.GetPrimAtPath(f"/World/env_{world}/ref").IsValid():
            continue
        for b in range(1, mjm.nbody):
            name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b)
            prim = stage.GetPrimAtPath(f"/World/env_{world}/{layer}/{name}")
            m4 = np.array(cache.GetLocalToWorldTransform(prim)).T  # USD row vectors -> column convention
            rot, pos = m4[:3, :3], m4[:3, 3] - offset
            if layer == "sim":
                d.xpos[b], d.xmat[b] = pos, rot.reshape(9)
                for g in np.flatnonzero(mjm.geom_bodyid == b):
                    gm = np.zeros(9)
                    mujoco.mju_quat2Mat(gm, mjm.geom_quat[g])
                    d.geom_xpos[g] = pos + rot @ mjm.geom_pos[g]
                    d.geom_xmat[g] = (rot @ gm.reshape(3, 3)).reshape(9)
    root = d.xpos[1].copy()
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [root[0], root[1], 0.9]
    cam.distance, cam.azimuth, cam.elevation = 3.2, 120.0, -15.0
    with mujoco.Renderer(mjm, height, width) as renderer:
        renderer.update_scene(d, camera=cam)
        img = renderer.render()
    write_png(png_path, img)
    return {"png": str(png_path), "frame": frame, "world": world, "size": (width, height)}


if __name__ == "__main__":
    import sys

    usd, png, frame, world = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    res = render_usd_frame(usd, png, frame=frame, world=world)
    print(f"rendered frame {res['frame']} of world {res['world']} of {usd} to {res['png']}")

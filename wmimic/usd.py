"""USD export of rollouts and reference motions (usd-core's ``pxr``), openable in usdview, Blender or Omniverse.

:func:`write_usd` writes a stage and describes its layout.
"""

from __future__ import annotations

import dataclasses
import math
import os

import mujoco
import numpy as np

SIM_COLOR = (0.85, 0.55, 0.35)
REF_COLOR = (0.35, 0.55, 0.95)
REF_OPACITY = 0.35
TARGET_COLOR = (0.2, 0.8, 0.3)
UNHIT_COLOR = (0.9, 0.2, 0.2)
TERRAIN_COLOR = (0.55, 0.5, 0.45)
CHARACTER_KEY = "wmimic:character"
"""The stage's customLayerData entry naming the character (an MJCF path or a shipped name)."""
ARROW_LENGTH = 0.8
"""Length of the target-direction arrow [m]."""
ARROW_HEIGHT = 1.9
"""Height of the target-direction arrow above the ground [m]: over the character's head, where the default camera
of ``wmimic render`` sees it (on the ground, the character hides it)."""


@dataclasses.dataclass(frozen=True)
class Arrow:
    """A task's goal direction, drawn as an arrow ARROW_HEIGHT over the ground above ``origin`` (T, nworld, 3) [m],
    pointing along ``heading`` (T, nworld) [rad from +x] (the USD prim ``target``; green)."""

    origin: np.ndarray
    heading: np.ndarray
    name: str = "target"


@dataclasses.dataclass(frozen=True)
class Sphere:
    """A task's goal point, drawn as a sphere of ``radius`` [m] at ``pos`` (T, nworld, 3) [m], red until ``hit``
    (T, nworld) then green (the USD prim ``target_sphere``)."""

    pos: np.ndarray
    hit: np.ndarray
    radius: float
    name: str = "target_sphere"


def grid_offsets(nworld: int, spacing: float = 2.0) -> np.ndarray:
    """Returns display offsets [m] (nworld, 3) laying worlds out on a square grid in x and y, ``spacing`` apart."""
    cols = max(1, math.ceil(math.sqrt(nworld)))
    return np.array([[(i % cols) * spacing, (i // cols) * spacing, 0.0] for i in range(nworld)])


def _prim_name(name: str, fallback: str) -> str:
    name = "".join(c if c.isalnum() or c == "_" else "_" for c in (name or fallback))
    return name if not name[0].isdigit() else f"_{name}"


def _add_geoms(stage, parent, mjm: mujoco.MjModel, body: int, color, opacity):
    """Prims of the geoms of ``body`` under ``parent``; of the world body (0), its boxes (terrain; the floor is
    the stage's Ground)."""
    from pxr import Gf, UsdGeom, Vt

    for g in range(mjm.ngeom):
        if mjm.geom_bodyid[g] != body or (body == 0 and mjm.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX):
            continue
        t = int(mjm.geom_type[g])  # a plain int: numpy ints are not `in` a tuple of mjtGeom
        size = mjm.geom_size[g]
        name = _prim_name(mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_GEOM, g), f"geom{g}")
        path = parent.GetPath().AppendChild(name)
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            prim = UsdGeom.Sphere.Define(stage, path)
            prim.CreateRadiusAttr(float(size[0]))
            r = float(size[0])
            extent = [(-r, -r, -r), (r, r, r)]
        elif t in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):  # radius, half-length along z
            capsule = t == mujoco.mjtGeom.mjGEOM_CAPSULE
            prim = (UsdGeom.Capsule if capsule else UsdGeom.Cylinder).Define(stage, path)
            r, h = float(size[0]), 2.0 * float(size[1])
            prim.CreateRadiusAttr(r)
            prim.CreateHeightAttr(h)
            prim.CreateAxisAttr(UsdGeom.Tokens.z)
            top = 0.5 * h + (r if capsule else 0.0)  # a capsule's caps reach past its cylinder
            extent = [(-r, -r, -top), (r, r, top)]
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            prim = UsdGeom.Cube.Define(stage, path)
            prim.CreateSizeAttr(2.0)
            extent = [(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)]
        elif t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:  # a unit sphere scaled by the semi-axes
            prim = UsdGeom.Sphere.Define(stage, path)
            prim.CreateRadiusAttr(1.0)
            extent = [(-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)]
        else:
            from wmimic.mjcf import element_name, geom_type_name

            name = element_name(mjm, mujoco.mjtObj.mjOBJ_GEOM, g)
            raise ValueError(f"geom {name!r}: type {geom_type_name(t)} is not written to USD "
                             "(spheres, capsules, cylinders, boxes and ellipsoids are)")
        prim.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(*extent[0]), Gf.Vec3f(*extent[1])]))
        xf = UsdGeom.Xformable(prim)
        xf.AddTranslateOp().Set(Gf.Vec3d(*map(float, mjm.geom_pos[g])))
        q = mjm.geom_quat[g]
        xf.AddOrientOp().Set(Gf.Quatf(float(q[0]), float(q[1]), float(q[2]), float(q[3])))
        if t in (mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_ELLIPSOID):
            xf.AddScaleOp().Set(Gf.Vec3f(*map(float, size)))
        prim.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*color)]))
        if opacity < 1.0:
            prim.CreateDisplayOpacityAttr(Vt.FloatArray([opacity]))


def _add_character(stage, root_path, mjm, xpos, xquat, color, opacity):
    """Body Xforms under ``root_path`` with time samples from xpos (T, nbody, 3) and xquat (T, nbody, 4)."""
    from pxr import Gf, UsdGeom

    UsdGeom.Xform.Define(stage, root_path)
    for b in range(1, mjm.nbody):
        name = _prim_name(mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_BODY, b), f"body{b}")
        body = UsdGeom.Xform.Define(stage, root_path.AppendChild(name))
        translate = body.AddTranslateOp()
        orient = body.AddOrientOp()
        for k in range(xpos.shape[0]):
            translate.Set(Gf.Vec3d(*map(float, xpos[k, b])), float(k))
            q = xquat[k, b] / np.linalg.norm(xquat[k, b])
            orient.Set(Gf.Quatf(float(q[0]), float(q[1]), float(q[2]), float(q[3])), float(k))
        _add_geoms(stage, body.GetPrim(), mjm, b, color, opacity)


def _add_arrow(stage, path, root_xpos, heading, ground: float):
    """The target-direction arrow: ARROW_HEIGHT above the ground over ``root_xpos`` (T, 3), pointing along
    ``heading`` (T,)."""
    from pxr import Gf, UsdGeom, Vt

    arrow = UsdGeom.Xform.Define(stage, path)
    translate = arrow.AddTranslateOp()
    rotate = arrow.AddRotateZOp()
    for k in range(len(heading)):
        p = root_xpos[k]
        translate.Set(Gf.Vec3d(float(p[0]), float(p[1]), ground + ARROW_HEIGHT), float(k))
        rotate.Set(float(np.degrees(heading[k])), float(k))
    shaft_len, head_len = 0.75 * ARROW_LENGTH, 0.25 * ARROW_LENGTH
    shaft = UsdGeom.Cube.Define(stage, path.AppendChild("shaft"))
    shaft.CreateSizeAttr(1.0)
    shaft.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-0.5, -0.5, -0.5), Gf.Vec3f(0.5, 0.5, 0.5)]))
    xf = UsdGeom.Xformable(shaft)
    xf.AddTranslateOp().Set(Gf.Vec3d(0.5 * shaft_len, 0.0, 0.0))
    xf.AddScaleOp().Set(Gf.Vec3f(shaft_len, 0.06, 0.03))
    head = UsdGeom.Cone.Define(stage, path.AppendChild("head"))
    head.CreateAxisAttr(UsdGeom.Tokens.x)
    head.CreateHeightAttr(head_len)
    head.CreateRadiusAttr(0.08)
    head.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-0.5 * head_len, -0.08, -0.08),
                                         Gf.Vec3f(0.5 * head_len, 0.08, 0.08)]))
    UsdGeom.Xformable(head).AddTranslateOp().Set(Gf.Vec3d(shaft_len + 0.5 * head_len, 0.0, 0.0))
    for prim in (shaft, head):
        prim.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(*TARGET_COLOR)]))


def _add_sphere(stage, path, pos, hit, radius: float):
    """The strike target: a sphere at ``pos`` (T, 3), coloured by ``hit`` (T,)."""
    from pxr import Gf, UsdGeom, Vt

    sphere = UsdGeom.Sphere.Define(stage, path)
    sphere.CreateRadiusAttr(float(radius))
    sphere.CreateExtentAttr(Vt.Vec3fArray([Gf.Vec3f(-radius, -radius, -radius), Gf.Vec3f(radius, radius, radius)]))
    translate = UsdGeom.Xformable(sphere).AddTranslateOp()
    color = sphere.CreateDisplayColorAttr()
    for k in range(len(pos)):
        translate.Set(Gf.Vec3d(*map(float, pos[k])), float(k))
        color.Set(Vt.Vec3fArray([Gf.Vec3f(*(TARGET_COLOR if hit[k] else UNHIT_COLOR))]), float(k))


def write_usd(path: str | os.PathLike, mjm: mujoco.MjModel, fps: float, xpos: np.ndarray, xquat: np.ndarray,
              ref_xpos: np.ndarray | None = None, ref_xquat: np.ndarray | None = None,
              offsets: np.ndarray | None = None, ground: float = 0.0,
              visuals: tuple = (), character: str = "") -> dict:
    """Writes a stage with the rollout ``xpos`` (T, nworld, nbody, 3) and ``xquat`` (T, nworld, nbody, 4, w x y z)
    and, when given, the reference as ghosts and a task's ``visuals`` (:class:`Arrow`, :class:`Sphere`; a task's
    ``visuals`` hook makes them from its goals). ``character`` (an MJCF file or a shipped character's name, "" for the humanoid) is recorded in the
    stage's ``customLayerData`` as ``wmimic:character``, so that ``wmimic render`` draws that character's geoms.

    Layout of the stage (``.usda`` text or ``.usdc`` binary, by the file's extension)::

        /World                      default prim, Xform
          Ground                    Mesh, a square in the z = ground plane
          Terrain/<geom>            the model's world-body boxes (its terrain, wmimic.terrain), static Cubes; the
                                    worlds then stand where they are, not on a display grid
          env_0                     Xform translated by the world's display offset (a grid; poses are not changed)
            sim/<body>              Xform per body: time-sampled translate and orient (the simulated xpos, xquat)
              <geom>                Capsule or Cylinder (axis Z, height without the caps) / Sphere / Cube (size 2)
                                    / Sphere of radius 1 (an ellipsoid), the box and ellipsoid scaled by their
                                    sizes, placed by the geom's pose in the body
            ref/<body>              the reference motion, translucent (displayOpacity), when a ghost is written
            target                  an Arrow visual (the heading task's target direction): shaft Cube, head Cone,
                                    ARROW_HEIGHT over the ground, time-sampled translate and rotateZ (degrees
                                    from +x)
            target_sphere           a Sphere visual (the strike task's target): a Sphere of its radius with a
                                    time-sampled translate and displayColor (red until hit, then green)
          env_1 ...

    Stage metadata: upAxis Z, metersPerUnit 1, timeCodesPerSecond = framesPerSecond = ``fps``, start and end time
    codes 0 and T - 1. Every gprim has its extent authored.

    Returns what was written: ``path``, ``frames`` (T), ``worlds``, ``bodies`` (without the world body), ``ghost``
    and ``target`` (whether a reference and a task target were written).
    """
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    path = os.fspath(path)
    if not path.endswith((".usda", ".usdc", ".usd")):
        raise ValueError(f"{path}: expected a .usda, .usdc or .usd file name")
    xpos, xquat = np.asarray(xpos), np.asarray(xquat)
    nframe, nworld = xpos.shape[:2]
    terrain = any(mjm.geom_bodyid[g] == 0 and mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX
                  for g in range(mjm.ngeom))
    if offsets is None:  # over terrain the worlds stand where they are, on it; else on a display grid
        offsets = np.zeros((nworld, 3)) if terrain else grid_offsets(nworld)
    offsets = np.asarray(offsets)
    if os.path.exists(path):
        os.remove(path)
    stage = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    if character:
        stage.GetRootLayer().customLayerData = {
            CHARACTER_KEY: os.path.abspath(character) if os.path.isfile(character) else character}
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(nframe - 1))
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    lo = offsets.min(0) - 2.0
    hi = offsets.max(0) + 2.0
    if terrain:  # the ground under the whole terrain
        for g in range(mjm.ngeom):
            if mjm.geom_bodyid[g] == 0 and mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                reach = float(np.linalg.norm(mjm.geom_size[g]))
                lo = np.minimum(lo, mjm.geom_pos[g] - reach)
                hi = np.maximum(hi, mjm.geom_pos[g] + reach)
        boxes = UsdGeom.Xform.Define(stage, "/World/Terrain")
        _add_geoms(stage, boxes.GetPrim(), mjm, 0, TERRAIN_COLOR, 1.0)
    ground_mesh = UsdGeom.Mesh.Define(stage, "/World/Ground")
    pts = [Gf.Vec3f(float(lo[0]), float(lo[1]), ground), Gf.Vec3f(float(hi[0]), float(lo[1]), ground),
           Gf.Vec3f(float(hi[0]), float(hi[1]), ground), Gf.Vec3f(float(lo[0]), float(hi[1]), ground)]
    ground_mesh.CreatePointsAttr(Vt.Vec3fArray(pts))
    ground_mesh.CreateFaceVertexCountsAttr(Vt.IntArray([4]))
    ground_mesh.CreateFaceVertexIndicesAttr(Vt.IntArray([0, 1, 2, 3]))
    ground_mesh.CreateExtentAttr(Vt.Vec3fArray([pts[0], pts[2]]))
    ground_mesh.CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.6, 0.6, 0.6)]))
    for w in range(nworld):
        env = UsdGeom.Xform.Define(stage, f"/World/env_{w}")
        env.AddTranslateOp().Set(Gf.Vec3d(*map(float, offsets[w])))
        _add_character(stage, Sdf.Path(f"/World/env_{w}/sim"), mjm, xpos[:, w], xquat[:, w], SIM_COLOR, 1.0)
        if ref_xpos is not None:
            _add_character(stage, Sdf.Path(f"/World/env_{w}/ref"), mjm, np.asarray(ref_xpos)[:, w],
                           np.asarray(ref_xquat)[:, w], REF_COLOR, REF_OPACITY)
        for v in visuals:
            if isinstance(v, Arrow):
                _add_arrow(stage, Sdf.Path(f"/World/env_{w}/{v.name}"), np.asarray(v.origin)[:, w],
                           np.asarray(v.heading)[:, w], ground)
            elif isinstance(v, Sphere):
                _add_sphere(stage, Sdf.Path(f"/World/env_{w}/{v.name}"), np.asarray(v.pos)[:, w],
                            np.asarray(v.hit)[:, w], v.radius)
            else:
                raise TypeError(f"visuals: {type(v).__name__} is not a wmimic.usd.Arrow or Sphere")
    stage.GetRootLayer().Save()
    return {"path": path, "frames": nframe, "worlds": nworld, "bodies": mjm.nbody - 1,
            "ghost": ref_xpos is not None, "target": bool(visuals)}

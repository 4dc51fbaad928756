"""Retargeting BVH onto the humanoid (wmimic.retarget, wmimic.retarget_report, wmimic.refine, kernels/retarget.py,
kernels/geom.py).

The round trip: a clip of the humanoid itself is written as a BVH file with a Mixamo-style skeleton (extra spine,
clavicle and toe joints, a T-pose rest, centimetres, y up, ZXY channels), then retargeted back with the shipped
``mixamo`` map; the joint angles must come back as MuJoCo poses them. The CMU walk and run check the floor contact
and the speed against the source's own numbers."""

from __future__ import annotations

import json
import os
import pathlib

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import mujoco_kinematics
from wmimic.kernels import geom as kernels_geom

import wmimic
from wmimic import quat
from wmimic.bvh import read_bvh, write_bvh
from wmimic.cli import main
from wmimic.jointmap import RetargetError, guess_joint_map, load_joint_map
from wmimic.poses import lowest_point
from wmimic.retarget import retarget
from wmimic.retarget_report import report

SHARED = os.path.join(os.path.dirname(__file__), "..", "..", "shared")
CMU = os.path.join(SHARED, "mocap", "cmu")
DEEPMIMIC = os.path.join(SHARED, "deepmimic")
needs_cmu = pytest.mark.skipif(not os.path.isdir(CMU), reason="CMU BVH takes not found in ../shared/mocap/cmu")

TOE = 0.11 * np.array([1.0, 0.0, -0.2]) / np.linalg.norm([1.0, 0.0, -0.2])
"""The toe point of the maps (along their foot ``char_aim``), in the ankle body's frame."""
# Mixamo-style joints: name, parent, the body whose rotation the joint follows, the body its position is fixed in,
# and the position in that body's frame.
MIXAMO = [
    ("Hips", None, "root", "root", (0, 0, 0)),
    ("Spine", "Hips", "root", "root", (0, 0, 0.08)),
    ("Spine1", "Spine", "root", "root", (0, 0, 0.16)),
    ("Spine2", "Spine1", "chest", "chest", (0, 0, 0)),
    ("Neck", "Spine2", "neck", "neck", (0, 0, 0)),
    ("Head", "Neck", "neck", "neck", (0, 0, 0.175)),
    ("HeadTop_End", "Head", "neck", "neck", (0, 0, 0.25)),  # a joint in Mixamo's files, with an End Site below
    ("HeadTop_End_End", "HeadTop_End", "neck", "neck", (0, 0, 0.3)),
] + [
    row
    for side in ("Left", "Right")
    for s, y in ((side.lower(), 1 if side == "Left" else -1),)
    for row in (
        (f"{side}Shoulder", "Spine2", "chest", "chest", (0, 0.05 * y, 0.2)),
        (f"{side}Arm", f"{side}Shoulder", f"{s}_shoulder", f"{s}_shoulder", (0, 0, 0)),
        (f"{side}ForeArm", f"{side}Arm", f"{s}_elbow", f"{s}_elbow", (0, 0, 0)),
        (f"{side}Hand", f"{side}ForeArm", f"{s}_elbow", f"{s}_wrist", (0, 0, 0)),
        (f"{side}Hand_End", f"{side}Hand", f"{s}_elbow", f"{s}_wrist", (0, 0, -0.08)),
        (f"{side}UpLeg", "Hips", f"{s}_hip", f"{s}_hip", (0, 0, 0)),
        (f"{side}Leg", f"{side}UpLeg", f"{s}_knee", f"{s}_knee", (0, 0, 0)),
        (f"{side}Foot", f"{side}Leg", f"{s}_ankle", f"{s}_ankle", (0, 0, 0)),
        (f"{side}ToeBase", f"{side}Foot", f"{s}_ankle", f"{s}_ankle", tuple(TOE)),
        (f"{side}Toe_End", f"{side}ToeBase", f"{s}_ankle", f"{s}_ankle", tuple(TOE + [0.05, 0, 0])),
    )
]
Y_UP = np.array([[0.0, 0, 1], [1, 0, 0], [0, 1, 0]])
"""Character axes from Mixamo's (x left, y up, z forward): v_char = Y_UP v_src."""


def _tpose(mjm):
    q = mjm.qpos0.copy()
    for name, angle in (("left_shoulder", np.pi / 2), ("right_shoulder", -np.pi / 2)):
        adr = mjm.jnt_qposadr[mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, name)]
        q[adr : adr + 4] = quat.exp(np.array([angle, 0.0, 0.0]))
    return q


def write_mixamo_bvh(path, mjm, qpos, frame_time):
    """The humanoid's frames ``qpos`` as a Mixamo-style BVH (see the module docstring)."""
    names = [r[0] for r in MIXAMO]
    parents = [-1 if r[1] is None else names.index(r[1]) for r in MIXAMO]
    body = {r[0]: mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, r[2]) for r in MIXAMO}
    at = {r[0]: (mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, r[3]), np.array(r[4], float)) for r in MIXAMO}
    tpos, _, tmat = mujoco_kinematics(mjm, _tpose(mjm)[None])
    xpos, _, xmat = mujoco_kinematics(mjm, qpos)

    def point(p, m, name):
        b, off = at[name]
        return p[:, b] + np.einsum("nij,j->ni", m[:, b], off)

    rest = {n: point(tpos, tmat, n)[0] for n in names}
    offsets = np.array([Y_UP.T @ (rest[n] - (rest[names[p]] if p >= 0 else 0 * rest[n]))
                        for n, p in zip(names, parents)])
    offsets[0] = 0
    glob = {n: Y_UP.T @ xmat[:, body[n]] @ tmat[0, body[n]].T @ Y_UP for n in names}
    local = np.stack([glob[n] if p < 0 else np.swapaxes(glob[names[p]], -1, -2) @ glob[n]
                      for n, p in zip(names, parents)], axis=1)
    root = point(xpos, xmat, "Hips") @ Y_UP
    write_bvh(path, names, parents, offsets, root, local, frame_time, order="ZXY", units=0.01)


def _mujoco_lowest_point(mjm, qpos):
    """The lowest point [m] of the character's geoms over the frames ``qpos`` (nframe, nq), from MuJoCo's own
    kinematics and each geom's support point along -z: a sphere's centre less its radius, a capsule's lower cap
    centre (half its length along its axis) less its radius, a box's lowest corner (each half size along its axis's
    vertical part)."""
    d = mujoco.MjData(mjm)
    low = np.inf
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(mjm, d)
        for g in np.flatnonzero(mjm.geom_bodyid > 0):
            z, rot, size = d.geom_xpos[g, 2], d.geom_xmat[g].reshape(3, 3), mjm.geom_size[g]
            if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                z = z - size[0]
            elif mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                z = z - abs(rot[2, 2]) * size[1] - size[0]
            elif mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                z = z - np.abs(rot[2]) @ size
            else:
                raise AssertionError(f"geom {g}: type {mjm.geom_type[g]} has no lowest-point formula here")
            low = min(low, z)
    return low


def _joint_errors(mjm, a, b):
    """Largest difference per joint between two qpos arrays: rotation angle for balls [rad], hinge angle."""
    out = {}
    for j in range(1, mjm.njnt):
        adr = mjm.jnt_qposadr[j]
        name = mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)
        if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
            dq = quat.mul(quat.conj(a[:, adr : adr + 4]), b[:, adr : adr + 4])
            out[name] = float(np.linalg.norm(quat.log(dq), axis=-1).max())
        else:
            out[name] = float(np.abs(a[:, adr] - b[:, adr]).max())
    return out


def _clips():
    clips = [("walk", None)]
    path = os.path.join(DEEPMIMIC, "motions", "humanoid3d_run.txt")
    clips.append(("deepmimic_run", path if os.path.isfile(path) else None))
    return clips


@pytest.fixture(scope="module")
def humanoid():
    return wmimic.load_mjcf(wmimic.character_path("humanoid"))


@pytest.mark.parametrize("clip,path", _clips())
def test_round_trip_recovers_joint_angles(tmp_path, humanoid, clip, path):
    if clip != "walk" and path is None:
        pytest.skip("DeepMimic's humanoid3d_run.txt not found in ../shared/deepmimic/motions")
    mjm = humanoid
    m = wmimic.put_model(mjm, device="cpu")
    motion = wmimic.load_motion(path or clip, m)
    step = np.diff(motion.frame_times)
    assert np.allclose(step, step[0])
    # Keep the ball joints inside their cones: the retarget clamps to them, the source may not.
    for j in range(mjm.njnt):
        if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_BALL:
            adr = mjm.jnt_qposadr[j]
            angle = np.linalg.norm(quat.log(motion.qpos[:, adr : adr + 4]), axis=-1)
            assert angle.max() < mjm.jnt_range[j][1], mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_JOINT, j)
    bvh_path = str(tmp_path / f"{clip}.bvh")
    write_mixamo_bvh(bvh_path, mjm, motion.qpos, float(step[0]))
    jmap = load_joint_map("mixamo")
    bvh = read_bvh(bvh_path, jmap.units)
    res = retarget(bvh, mjm, jmap, fps=1.0 / float(step[0]), refine=False, level=False)
    got = res.motion.qpos
    assert got.shape == motion.qpos.shape
    assert res.scale == pytest.approx(1.0, abs=1e-6)
    errs = _joint_errors(mjm, got, motion.qpos)
    assert max(errs.values()) < 1e-4, errs
    # The root: the same path, turned and moved to start at the origin facing +x (yaw and start measured here).
    q0 = motion.qpos[0, 3:7]
    yaw = np.arctan2(2 * (q0[0] * q0[3] + q0[1] * q0[2]), 1 - 2 * (q0[2] ** 2 + q0[3] ** 2))
    c, s = np.cos(yaw), np.sin(yaw)
    xy = (motion.qpos[:, :2] - motion.qpos[0, :2]) @ np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(got[:, :2], xy, atol=1e-5)
    dz = got[:, 2] - motion.qpos[:, 2]
    assert np.ptp(dz) < 1e-5  # up to the constant lift onto the floor
    tilt = quat.mul(quat.yaw(-yaw), motion.qpos[:, 3:7])
    root_err = np.linalg.norm(quat.log(quat.mul(quat.conj(tilt), got[:, 3:7])), axis=-1)
    assert root_err.max() < 1e-4
    rep = report(res, mjm)
    assert rep["keypoint_err_max_m"] < 0.006 and rep["joint_limit_violations"] == 0
    # The retarget's promise: the clip's lowest geom point, over all frames, is on the floor.
    low = _mujoco_lowest_point(mjm, got)
    assert low == pytest.approx(0.0, abs=1e-9)
    assert rep["lowest_point_m"] == pytest.approx(low, abs=1e-12)


GEOM_TYPES = ("sphere", "capsule", "box", "cylinder", "ellipsoid")
LOWEST_POINT_ATOL = 1e-6
"""MuJoCo's plane contacts against the lowest points [m] (its plane-ellipsoid distance is iterative)."""


def _geoms_over_floor(rng):
    """A model with a floor and one free geom of each of :data:`GEOM_TYPES`, and a qpos that turns each at random
    and holds it 0.2 to 0.4 m above the floor."""
    bodies = "".join(f'<body pos="{i} 0 1"><freejoint/><geom type="{t}" size="{s}" margin="5"/></body>'
                     for i, (t, s) in enumerate(zip(GEOM_TYPES, ("0.1", "0.05 0.2", "0.1 0.2 0.05", "0.08 0.15",
                                                                  "0.05 0.1 0.2"))))
    mjm = mujoco.MjModel.from_xml_string(f'<mujoco><worldbody><geom type="plane" size="0 0 1" margin="5"/>{bodies}'
                                         "</worldbody></mujoco>")
    qpos = mjm.qpos0.copy()
    for i in range(len(GEOM_TYPES)):
        q = rng.standard_normal(4)
        qpos[7 * i + 2] = rng.uniform(0.2, 0.4)
        qpos[7 * i + 3 : 7 * i + 7] = q / np.linalg.norm(q)
    return mjm, qpos


def test_lowest_point_matches_mujoco_plane_contacts():
    """kernels/geom.geom_lowest through wmimic.poses.lowest_point, for each geom type it covers, against the
    distance of MuJoCo's contacts of the geom with the floor (a large margin makes contacts of separated geoms)."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        mjm, qpos = _geoms_over_floor(rng)
        d = mujoco.MjData(mjm)
        d.qpos[:] = qpos
        mujoco.mj_forward(mjm, d)
        g = np.arange(1, mjm.ngeom)
        got = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], d.geom_xpos[g],
                           d.geom_xmat.reshape(-1, 3, 3)[g])
        want = np.full(len(g), np.inf)
        for c in d.contact[: d.ncon]:
            geom = max(c.geom1, c.geom2)
            want[geom - 1] = min(want[geom - 1], c.dist)
        for name, a, b in zip(GEOM_TYPES, got, want):
            assert a == pytest.approx(b, abs=LOWEST_POINT_ATOL), name


@wp.kernel
def _lowest_sum(geom_type: wp.array[int], geom_size: wp.array[wp.vec3d], geom_xpos: wp.array[wp.vec3d],
                geom_xmat: wp.array[wp.mat33d], total: wp.array[wp.float64]):
    g = wp.tid()
    wp.atomic_add(total, 0, kernels_geom.geom_lowest(geom_type[g], geom_size[g], geom_xpos[g], geom_xmat[g]))


def test_lowest_point_gradient():
    """The derivatives of geom_lowest (which the refinement's floor term differentiates) by wp.Tape, in float64,
    against central differences of wmimic.poses.lowest_point in each geom's position and rotation entries."""
    mjm, qpos = _geoms_over_floor(np.random.default_rng(1))
    d = mujoco.MjData(mjm)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(mjm, d)
    g = np.arange(1, mjm.ngeom)
    gtype, gsize = np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g]
    pos, mat = d.geom_xpos[g].copy(), d.geom_xmat.reshape(-1, 3, 3)[g].copy()
    xpos = wp.array(pos, dtype=wp.vec3d, device="cpu", requires_grad=True)
    xmat = wp.array(mat, dtype=wp.mat33d, device="cpu", requires_grad=True)
    total = wp.zeros(1, dtype=wp.float64, device="cpu", requires_grad=True)
    tape = wp.Tape()
    with tape:
        wp.launch(_lowest_sum, dim=len(g), inputs=[wp.array(gtype, dtype=int, device="cpu"),
                                                   wp.array(gsize, dtype=wp.vec3d, device="cpu"), xpos, xmat],
                  outputs=[total], device="cpu")
    tape.backward(total)
    eps = 1e-6
    for x, grad in ((pos, xpos.grad.numpy()), (mat, xmat.grad.numpy())):
        fd = np.zeros_like(x)
        for i in np.ndindex(x.shape):
            x[i] += eps
            hi = lowest_point(gtype, gsize, pos, mat).sum()
            x[i] -= 2 * eps
            lo = lowest_point(gtype, gsize, pos, mat).sum()
            x[i] += eps
            fd[i] = (hi - lo) / (2 * eps)
        np.testing.assert_allclose(grad, fd, atol=1e-7)


def test_floor_slope_taken_out(tmp_path, humanoid):
    """The shipped walk (a level floor) captured on a 2-degree slope: the clip walks uphill, and leveling takes the
    slope out again."""
    mjm = humanoid
    motion = wmimic.load_motion("walk", wmimic.put_model(mjm, device="cpu"))
    nrep = 4  # four cycles, so that the clip travels a few metres
    dyaw, trans = motion.cycle_transform()
    assert dyaw == pytest.approx(0.0, abs=1e-6)
    qpos = np.concatenate([motion.qpos[:-1] + np.r_[trans * k, np.zeros(mjm.nq - 2)] for k in range(nrep)])
    slope = np.radians(2.0)
    uphill = quat.exp(np.array([0.0, -slope, 0.0]))  # pitch about +y: walking along +x goes up
    q = qpos.copy()
    q[:, 0:3] = quat.rotate(np.broadcast_to(uphill, (len(q), 4)), qpos[:, 0:3])
    q[:, 3:7] = quat.mul(np.broadcast_to(uphill, (len(q), 4)), qpos[:, 3:7])
    ft = float(motion.frame_times[1])
    path = str(tmp_path / "uphill.bvh")
    write_mixamo_bvh(path, mjm, q, ft)
    jmap = load_joint_map("mixamo")
    bvh = read_bvh(path, jmap.units)
    tilted = report(retarget(bvh, mjm, jmap, fps=1 / ft, refine=False, level=False), mjm)
    level = retarget(bvh, mjm, jmap, fps=1 / ft, refine=False)
    assert np.degrees(level.floor_tilt) == pytest.approx(2.0, abs=0.3)
    rep = report(level, mjm)
    # Uphill, the feet are lifted off the floor as the clip goes on; level, they are down as in the shipped clip.
    for foot in ("left_ankle", "right_ankle"):
        assert tilted["foot_within_3cm_frac"][foot] < 0.35
        assert rep["foot_within_3cm_frac"][foot] > 0.5
    assert rep["lowest_point_m"] > -0.02


def test_round_trip_refined_stays_close(tmp_path, humanoid):
    mjm = humanoid
    motion = wmimic.load_motion("walk", wmimic.put_model(mjm, device="cpu"))
    path = str(tmp_path / "walk.bvh")
    ft = float(motion.frame_times[1])
    write_mixamo_bvh(path, mjm, motion.qpos, ft)
    jmap = load_joint_map("mixamo")
    res = retarget(read_bvh(path, jmap.units), mjm, jmap, fps=1 / ft, refine=True, iterations=50, device="cpu")
    assert res.refine_loss[1] <= res.refine_loss[0]
    assert max(_joint_errors(mjm, res.motion.qpos, motion.qpos).values()) < 0.05
    assert report(res, mjm)["keypoint_err_max_m"] < 0.01


@pytest.fixture(scope="module")
def cmu_walk(humanoid):
    if not os.path.isdir(CMU):
        pytest.skip("CMU BVH takes not found in ../shared/mocap/cmu")
    jmap = load_joint_map("cmu")
    bvh = read_bvh(os.path.join(CMU, "08_02.bvh"), jmap.units)
    direct = retarget(bvh, humanoid, jmap, refine=False)
    refined = retarget(bvh, humanoid, jmap, refine=True, device="cpu")
    return bvh, direct, refined


def _scaled_source_speed(bvh, fps=30.0):
    """The scaled source's root speed from the file's own numbers: the hips' X/Z position channels (y up),
    scaled by the ratio of the humanoid's leg (thigh 0.421546 m + shin 0.40987 m) to the source's (its LeftLeg and
    LeftFoot offsets), over the frames after cgspeed's T-pose, at the clip's rate."""
    leg = np.linalg.norm(bvh.offsets[bvh.index("LeftLeg")]) + np.linalg.norm(bvh.offsets[bvh.index("LeftFoot")])
    leg_r = np.linalg.norm(bvh.offsets[bvh.index("RightLeg")]) + np.linalg.norm(bvh.offsets[bvh.index("RightFoot")])
    k = (0.421546 + 0.40987) / (0.5 * (leg + leg_r))
    xz = bvh.values[1:, [0, 2]] * k
    t = np.arange(len(xz)) * bvh.frame_time
    t_out = np.arange(int(t[-1] * fps) + 1) / fps
    path = np.stack([np.interp(t_out, t, xz[:, 0]), np.interp(t_out, t, xz[:, 1])], axis=1)
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).mean() * fps)


@needs_cmu
def test_cmu_walk_feet_on_floor(cmu_walk, humanoid):
    bvh, direct, refined = cmu_walk
    for res in (direct, refined):
        rep = report(res, humanoid)
        assert rep["lowest_point_m"] > -0.02
        assert rep["joint_limit_violations"] == 0
        if res is refined:  # the default; the direct mapping's rigid feet dip at toe-off and lift the whole clip
            for foot, frac in rep["foot_within_3cm_frac"].items():
                assert frac >= 0.3, (foot, frac)
        assert rep["root_speed_m_s"] == pytest.approx(_scaled_source_speed(bvh), rel=0.2)
        assert 1.2 < rep["root_speed_m_s"] < 2.0  # a brisk walk


@needs_cmu
def test_refinement_lowers_keypoint_error(cmu_walk, humanoid):
    _, direct, refined = cmu_walk
    before, after = report(direct, humanoid), report(refined, humanoid)
    assert after["keypoint_err_mean_m"] < 0.7 * before["keypoint_err_mean_m"]
    for name in ("right_ankle<-RightFoot", "left_ankle<-LeftFoot"):
        assert after["keypoints"][name]["mean_m"] < before["keypoints"][name]["mean_m"]


@needs_cmu
def test_cmu_run_speed(humanoid):
    jmap = load_joint_map("cmu")
    bvh = read_bvh(os.path.join(CMU, "35_17.bvh"), jmap.units)
    rep = report(retarget(bvh, humanoid, jmap, refine=False), humanoid)
    assert rep["root_speed_m_s"] == pytest.approx(_scaled_source_speed(bvh), rel=0.2)
    assert rep["root_speed_m_s"] > 2.5 and rep["lowest_point_m"] > -0.02


def test_joint_map_errors(tmp_path, humanoid):
    doc = json.loads(pathlib.Path(load_joint_map("mixamo").path).read_text())
    bad = dict(doc, bodies=dict(doc["bodies"], pelvis={"joint": "Hips", "aim": ["Hips", "Spine"], "char_aim": "x"}))
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    motion = np.tile(humanoid.qpos0, (3, 1))
    bvh_path = str(tmp_path / "m.bvh")
    write_mixamo_bvh(bvh_path, humanoid, motion, 1 / 30)
    bvh = read_bvh(bvh_path, "cm")
    with pytest.raises(RetargetError, match=r"bad\.json: bodies: 'pelvis' is not a body of the character"):
        retarget(bvh, humanoid, load_joint_map(str(path)), refine=False)
    renamed = dict(doc, bodies=dict(doc["bodies"], neck=dict(doc["bodies"]["neck"], joint="Skull")))
    path.write_text(json.dumps(renamed))
    with pytest.raises(RetargetError, match=r"the source .*m\.bvh has no joint 'Skull'"):
        retarget(bvh, humanoid, load_joint_map(str(path)), refine=False)
    path.write_text(json.dumps({k: v for k, v in doc.items() if k != "legs"}))
    with pytest.raises(RetargetError, match=r"bad\.json: missing field 'legs'"):
        load_joint_map(str(path))
    path.write_text(json.dumps(dict(doc, up="y")))
    with pytest.raises(RetargetError, match=r"field 'up' is 'y', expected an axis such as '\+y'"):
        load_joint_map(str(path))
    with pytest.raises(FileNotFoundError, match="shipped maps are"):
        load_joint_map("nope")


def test_joint_map_guessed_from_the_joint_names(tmp_path, humanoid, capsys):
    """--map auto (the default) takes the shipped map whose source joints the file has: mixamo for a Mixamo
    skeleton (with or without its namespace prefix), cmu for the names of CMU's cgspeed files, the hinge map for
    wmimic's own export onto humanoid_hinge; a skeleton no map fits is refused naming the file and what each map
    lacks."""
    bvh = str(tmp_path / "mixamo.bvh")
    write_mixamo_bvh(bvh, humanoid, np.tile(humanoid.qpos0, (3, 1)), 1 / 30)
    names = read_bvh(bvh).names
    assert os.path.basename(guess_joint_map(names, "humanoid", bvh).path) == "mixamo.json"
    prefixed = [f"mixamorig:{n}" for n in names]
    assert os.path.basename(guess_joint_map(prefixed, "humanoid", bvh).path) == "mixamo.json"
    cmu = ["Hips", "LHipJoint", "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToeBase_End", "RHipJoint",
           "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "RightToeBase_End", "LowerBack", "Spine", "Spine1",
           "Neck", "Neck1", "Head", "Head_End", "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
           "RightShoulder", "RightArm", "RightForeArm", "RightHand"]  # cgspeed's CMU skeleton (fingers left out)
    assert os.path.basename(guess_joint_map(cmu, "humanoid", "take.bvh").path) == "cmu.json"
    exported = str(tmp_path / "export.bvh")
    assert main(["export-bvh", "--motion", "walk", "--out", exported]) == 0
    hinge = guess_joint_map(read_bvh(exported).names, "humanoid_hinge", exported)
    assert os.path.basename(hinge.path) == "humanoid_hinge.json"
    with pytest.raises(RetargetError, match=r"odd\.bvh: no shipped joint map for character 'humanoid' fits its "
                                            r"joints \(cmu lacks .*; mixamo lacks .*\); give one with --map"):
        guess_joint_map(["pelvis", "thigh_l"], "humanoid", "odd.bvh")
    clip = str(tmp_path / "m.npz")
    capsys.readouterr()
    assert main(["retarget", "--bvh", bvh, "--out", clip, "--no-refine", "--device", "cpu"]) == 0
    assert "joint map: mixamo.json" in capsys.readouterr().out and os.path.isfile(clip)


def test_cli_retarget_then_play_and_train(tmp_path, humanoid, capsys):
    motion = wmimic.load_motion("walk", wmimic.put_model(humanoid, device="cpu"))
    bvh = str(tmp_path / "walk.bvh")
    write_mixamo_bvh(bvh, humanoid, motion.qpos, float(motion.frame_times[1]))
    clip = str(tmp_path / "walk_rt.npz")
    assert main(["retarget", "--bvh", bvh, "--map", "mixamo", "--out", clip, "--loop", "--iterations", "20",
                 "--device", "cpu"]) == 0
    out = capsys.readouterr().out
    assert "keypoint error against the scaled source" in out and "joint-limit violations 0" in out
    with np.load(clip) as saved:
        assert str(saved["character"]) == "humanoid"
    rep = json.loads((tmp_path / "walk_rt.retarget.json").read_text())
    assert rep["loop"] == "wrap" and rep["bvh"] == os.path.abspath(bvh)
    assert rep["keypoint_err_max_m"] < 0.01
    usd = str(tmp_path / "clip.usda")
    assert main(["play-motion", "--motion", clip, "--usd", usd, "--seconds", "1", "--device", "cpu"]) == 0
    assert os.path.isfile(usd)
    run = str(tmp_path / "run")
    assert main(["train", "--motion", clip, "--iterations", "1", "--num-envs", "4", "--device", "cpu",
                 "--eval-every", "0", "--out", run, "--no-progress"]) == 0
    assert os.path.isfile(os.path.join(run, "last.pt"))
    with pytest.raises(SystemExit):
        main(["retarget", "--bvh", bvh])
    assert main(["retarget", "--bvh", str(tmp_path / "missing.bvh"), "--out", clip]) == 2
    assert "missing.bvh: no such BVH file" in capsys.readouterr().err
    chain = os.path.join(os.path.dirname(__file__), "models", "chain.xml")
    assert main(["retarget", "--bvh", bvh, "--map", "mixamo", "--out", clip, "--model", chain]) == 2
    assert "chain.xml: character 'chain'" in capsys.readouterr().err


@needs_cmu
def test_retarget_a_folder_of_takes(tmp_path, capsys):
    """wmimic retarget --bvh DIR --out DIR: a clip and report per take and report.csv; a broken take is reported
    and skipped, the others go on; each clip is the one the single-file command writes for its take."""
    import csv
    import shutil

    src = tmp_path / "takes"
    src.mkdir()
    for take in ("08_02.bvh", "16_45.bvh"):
        shutil.copy(os.path.join(CMU, take), src / take)
    (src / "broken.bvh").write_text("HIERARCHY\nJOINT nothing\n")
    (src / "notes.txt").write_text("not a take")
    out = tmp_path / "clips"
    assert main(["retarget", "--bvh", str(src), "--out", str(out), "--iterations", "20", "--device", "cpu"]) == 1
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("joint map: cmu.json, the shipped map for 'humanoid' whose joints 08_02.bvh has")
    assert printed[1].startswith("08_02.bvh: 78 frames, 2.57 s; keypoint error ")
    assert printed[3].startswith("broken.bvh: failed: ") and "line 2: expected 'ROOT'" in printed[3]
    assert printed[-1].endswith("report.csv; 1 failed: broken.bvh")
    rows = list(csv.DictReader(open(out / "report.csv")))
    assert [(r["take"], r["status"]) for r in rows] == [("08_02.bvh", "ok"), ("16_45.bvh", "ok"),
                                                        ("broken.bvh", "failed")]
    assert sorted(p.name for p in out.iterdir()) == ["08_02.npz", "08_02.retarget.json", "16_45.npz",
                                                      "16_45.retarget.json", "report.csv"]
    rep = json.loads((out / "16_45.retarget.json").read_text())
    assert float(rows[1]["foot_skating_max_m_s"]) == pytest.approx(max(rep["foot_skating_m_s"].values()))
    assert float(rows[1]["root_speed_m_s"]) > 3.0  # a run
    single = tmp_path / "one.npz"
    assert main(["retarget", "--bvh", str(src / "16_45.bvh"), "--out", str(single), "--iterations", "20",
                 "--device", "cpu"]) == 0
    np.testing.assert_array_equal(np.load(single)["qpos"], np.load(out / "16_45.npz")["qpos"])
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["retarget", "--bvh", str(empty), "--out", str(tmp_path / "none")]) == 2
    assert "empty: no .bvh files in the folder" in capsys.readouterr().err


@needs_cmu
def test_foot_lock_holds_standing_feet(humanoid):
    """--foot-lock: in the frames where a foot stands in the direct solution (Retargeted.stance), MuJoCo's
    kinematics of the refined clip put the ankle at one place per stance (horizontal speed, by differences of
    mj_kinematics positions, under 0.02 m/s), where the refinement without the lock lets it slide."""
    from wmimic.retarget import Character

    jmap = load_joint_map("cmu")
    bvh = read_bvh(os.path.join(CMU, "08_02.bvh"), jmap.units)
    ch = Character(humanoid)
    feet = [ch.body(c1, "legs") for _, (_, c1) in jmap.legs]
    speeds = {}
    for lock in (False, True):
        res = retarget(bvh, humanoid, jmap, foot_lock=lock, iterations=150, device="cpu")
        if lock:
            stance = res.stance  # the frames the lock held; without it, the same frames are measured
        else:
            assert res.stance is None
            stance = retarget(bvh, humanoid, jmap, foot_lock=True, iterations=0, device="cpu").stance
        xpos, _, _ = mujoco_kinematics(humanoid, res.motion.qpos)
        inner = stance.astype(bool)
        inner[1:] &= stance[:-1].astype(bool)  # both ends of a difference in the stance
        inner[0] = False
        v = np.linalg.norm(np.diff(xpos[:, feet, :2], axis=0), axis=-1) * 30.0
        speeds[lock] = float(v[inner[1:]].mean())
        assert inner.sum() > 20
    assert speeds[True] < 0.02 and speeds[False] > 0.05, speeds
    with pytest.raises(RetargetError, match="the foot lock is a term of the refinement, which is off"):
        retarget(bvh, humanoid, jmap, refine=False, foot_lock=True)

"""Terrain (wmimic/terrain.py): box sub-terrains that collide as MuJoCo's do, and the height scan against mj_ray."""

from __future__ import annotations

import csv

import mujoco
import numpy as np
import pytest
from conftest import DEVICE

import wmimic
from wmimic.terrain import SUBTERRAINS, TERRAIN_GROUP, add_terrain, height_scan, terrain_boxes, tile_boxes

TILE = (3.0, 1.5)
"""A small tile, for few boxes per test."""


def _mj_heights(mjm: mujoco.MjModel, points: np.ndarray) -> np.ndarray:
    """MuJoCo's mj_ray straight down from 100 m onto the terrain group's geoms; the floor (0) where none is hit."""
    d = mujoco.MjData(mjm)
    mujoco.mj_forward(mjm, d)
    group = np.zeros(6, np.uint8)
    group[TERRAIN_GROUP] = 1
    gid = np.zeros(1, np.int32)
    out = []
    for x, y in points:
        dist = mujoco.mj_ray(mjm, d, np.array([x, y, 100.0]), np.array([0.0, 0.0, -1.0]), group, 1, -1, gid)
        out.append(100.0 - dist if dist >= 0 else 0.0)
    return np.array(out)


def test_height_scan_matches_mj_ray():
    """Every sub-terrain at three difficulties, 600 random points: the scan's heights equal MuJoCo's rays' hits to
    float32 precision (boxes, the tilted slope included, and the floor between them)."""
    boxes = terrain_boxes(SUBTERRAINS, levels=3, tile=TILE, seed=1)
    mjm = add_terrain(wmimic.character_file(""), boxes)
    rng = np.random.default_rng(0)
    rows = len(SUBTERRAINS)
    pts = np.stack([rng.uniform(0, 3 * TILE[0], 600), rng.uniform(-rows / 2 * TILE[1], rows / 2 * TILE[1], 600)], 1)
    ours = height_scan(boxes, pts, device=DEVICE)
    ref = _mj_heights(mjm, pts)
    np.testing.assert_allclose(ours, ref, atol=2e-5)
    assert (ref > 0.01).mean() > 0.3  # the points do land on terrain


def test_terrain_boxes_take_the_floor_s_contact_parameters():
    mjm = add_terrain(wmimic.character_file(""), tile_boxes("stairs_up", 0.0, 0.0, 0.5, TILE))
    floor = next(g for g in range(mjm.ngeom) if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE)
    boxes = [g for g in range(mjm.ngeom) if (mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
             .startswith("terrain_")]
    assert len(boxes) == 4  # three 0.3 m steps over the tile's middle metre, and the platform
    for g in boxes:
        assert mjm.geom_bodyid[g] == 0 and mjm.geom_group[g] == TERRAIN_GROUP
        for field in ("geom_contype", "geom_conaffinity", "geom_condim", "geom_friction", "geom_solref",
                      "geom_solimp", "geom_margin", "geom_gap"):
            np.testing.assert_array_equal(getattr(mjm, field)[g], getattr(mjm, field)[floor], err_msg=field)
    with pytest.raises(ValueError, match="'hill' is not a sub-terrain"):
        tile_boxes("hill", 0.0, 0.0, 0.5)


@pytest.mark.parametrize("kind", [k for k in SUBTERRAINS if k != "flat"])
def test_a_character_falling_on_each_sub_terrain_moves_as_in_mujoco(kind):
    """The humanoid dropped 5 cm above a tile's hardest terrain (unpowered), 300 steps beside mj_step: the contacts
    of every 30th state equal MuJoCo's (number, geom pairs, positions, frames, distances), and qpos stays within 1e-3 of MuJoCo's (or within
    100 times MuJoCo's own divergence after a 1e-6 change of the initial state, where contact makes it chaotic)."""
    from test_contact import _assert_contacts_match, _divergence, ground_touch

    boxes = tile_boxes(kind, -TILE[0] / 2, -TILE[1] / 2, 1.0, TILE, np.random.default_rng(2))
    mjm = add_terrain(wmimic.character_file(""), boxes)
    around = np.stack(np.meshgrid(np.linspace(-0.4, 0.4, 9), np.linspace(-0.4, 0.4, 9)), -1).reshape(-1, 2)
    x = mujoco.MjData(mjm)
    x.qpos[:] = mjm.qpos0
    x.qpos[2] += float(height_scan(boxes, around).max()) + 0.05
    state = (x.qpos.copy(), np.zeros(mjm.nv), np.zeros(mjm.nu), np.zeros(mjm.nv))
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, 1)
    d.qpos.assign(state[0][None])
    ncon, on_boxes = [], 0
    for step in range(300):
        if step % 30 == 0:
            wmimic.forward(m, d)
            mujoco.mj_forward(mjm, x)
            _assert_contacts_match(m, d, 0, x, kind)
            np.testing.assert_array_equal(d.body_contact.numpy()[0], ground_touch(mjm, x), err_msg=kind)
            ncon.append(x.ncon)
            on_boxes += sum(mjm.geom_type[x.contact[i].geom1] == mujoco.mjtGeom.mjGEOM_BOX or
                            mjm.geom_type[x.contact[i].geom2] == mujoco.mjtGeom.mjGEOM_BOX for i in range(x.ncon))
        wmimic.step(m, d)
        mujoco.mj_step(mjm, x)
    assert max(ncon) > 0 and on_boxes > 0, (ncon, on_boxes)  # it did land on the terrain's boxes
    err = float(np.abs(d.qpos.numpy()[0] - x.qpos).max())
    if err >= 1e-3:
        bound = 100 * _divergence(mjm, [state], 300)
        assert err < bound, f"{kind}: qpos {err:.2e} from MuJoCo's after 300 steps, 100 x its divergence {bound:.2e}"


def _terrain_drops(mjm: mujoco.MjModel, boxes, nworld: int, seed: int) -> np.ndarray:
    """qpos (nworld, nq): the humanoid at random places over the terrain, turned about z at random, its feet 2 to 10 cm
    above the highest terrain under a 0.8 m square about it, and tilted a little (so that it falls)."""
    rng = np.random.default_rng(seed)
    lo = np.min([np.asarray(b.pos[:2]) - np.asarray(b.size[:2]) for b in boxes], 0)
    hi = np.max([np.asarray(b.pos[:2]) + np.asarray(b.size[:2]) for b in boxes], 0)
    around = np.stack(np.meshgrid(np.linspace(-0.4, 0.4, 9), np.linspace(-0.4, 0.4, 9)), -1).reshape(-1, 2)
    qpos = np.tile(mjm.qpos0, (nworld, 1))
    for w in range(nworld):
        xy = rng.uniform(lo, hi)
        yaw, tilt = rng.uniform(-np.pi, np.pi), rng.normal(0.0, 0.15, 2)
        q = np.zeros(4)
        mujoco.mju_euler2Quat(q, np.array([tilt[0], tilt[1], yaw]), "xyz")
        qpos[w, :2] = xy
        qpos[w, 2] += float(height_scan(boxes, xy + around).max()) + rng.uniform(0.02, 0.1)
        qpos[w, 3:7] = q
    return qpos


def test_broadphase_lists_exactly_the_boxes_near_each_geom():
    """Over a terrain of every sub-terrain (195 boxes), the broadphase's candidates of each geom in each world
    are the boxes whose world bounding box (from MuJoCo's geom_xpos and geom_xmat) meets the cube of the geom's
    bounding sphere plus margin and gap, each once, within its slots; the contact slots do not grow with the
    terrain."""
    boxes = terrain_boxes(SUBTERRAINS, levels=2, tile=TILE, seed=3)
    mjm = add_terrain(wmimic.character_file(""), boxes)
    m = wmimic.put_model(mjm, device=DEVICE)
    small = wmimic.put_model(add_terrain(wmimic.character_file(""), tile_boxes("rough", 0.0, 0.0, 1.0, TILE,
                                                                                np.random.default_rng(0))), "cpu")
    assert len(boxes) > 150 and m.ncand > 0 and m.nconmax == small.nconmax
    qpos = _terrain_drops(mjm, boxes, 24, seed=4)
    d = wmimic.make_data(m, len(qpos))
    d.qpos.assign(qpos)
    wmimic.kinematics(m, d)
    wmimic.collision(m, d)
    cand = d.cand_geom.numpy()
    geoms, adr, num = m.bp_geom.numpy(), m.bp_candadr.numpy(), m.bp_candnum.numpy()
    terrain = [g for g in range(mjm.ngeom) if (mujoco.mj_id2name(mjm, mujoco.mjtObj.mjOBJ_GEOM, g) or "")
               .startswith("terrain_")]
    margin = mjm.geom_margin + mjm.geom_gap
    listed = 0
    for w in range(len(qpos)):
        x = mujoco.MjData(mjm)
        x.qpos[:] = qpos[w]
        mujoco.mj_kinematics(mjm, x)
        half = np.stack([np.abs(x.geom_xmat[b].reshape(3, 3)) @ mjm.geom_size[b] for b in terrain])
        blo, bhi = x.geom_xpos[terrain] - half, x.geom_xpos[terrain] + half
        for i, g in enumerate(geoms):
            r = mjm.geom_rbound[g] + margin[g] + margin[terrain[0]]
            near = np.all((blo <= x.geom_xpos[g] + r) & (bhi >= x.geom_xpos[g] - r), axis=1)
            ours = cand[w, adr[i]:adr[i] + num[i]]
            got = ours[ours >= 0]
            assert len(set(got.tolist())) == len(got), f"world {w} geom {g}: a box listed twice"
            assert sorted(got.tolist()) == sorted(np.asarray(terrain)[near].tolist()), f"world {w} geom {g}"
            assert np.all(ours[len(got):] == -1)
            listed += len(got)
    assert listed > 12  # the feet do stand among boxes


def test_window_bound_is_the_most_boxes_one_window_meets():
    """The candidate slots' count: the most boxes whose cell ranges meet a window of w x w cells, against counting
    every window position by hand (windows hanging over the edges included)."""
    from wmimic.collision_driver import window_bound

    rng = np.random.default_rng(7)
    shape = (9, 6)
    for _ in range(20):
        x0, y0 = rng.integers(0, shape[0], 12), rng.integers(0, shape[1], 12)
        ranges = np.stack([x0, np.minimum(x0 + rng.integers(0, 3, 12), shape[0] - 1), y0,
                           np.minimum(y0 + rng.integers(0, 3, 12), shape[1] - 1)], 1)
        for w in (1, 2, 4):
            best = max(sum(1 for a, b, c, e in ranges if a <= i + w - 1 and b >= i and c <= j + w - 1 and e >= j)
                       for i in range(-w + 1, shape[0]) for j in range(-w + 1, shape[1]))
            assert window_bound(ranges, shape, w) == best


def test_a_character_falling_on_a_large_terrain_moves_as_in_mujoco():
    """Twelve humanoids dropped onto a terrain of every sub-terrain at two levels (the broadphase on), 150 steps
    beside mj_step: the contacts of every 25th state equal MuJoCo's in every world, and the ground flags too."""
    from test_contact import _assert_contacts_match, ground_touch

    boxes = terrain_boxes(SUBTERRAINS, levels=2, tile=TILE, seed=3)
    mjm = add_terrain(wmimic.character_file(""), boxes)
    qpos = _terrain_drops(mjm, boxes, 12, seed=5)
    m = wmimic.put_model(mjm, device=DEVICE)
    assert m.ncand > 0
    d = wmimic.make_data(m, len(qpos))
    d.qpos.assign(qpos)
    xs = []
    for w in range(len(qpos)):
        xs.append(mujoco.MjData(mjm))
        xs[-1].qpos[:] = qpos[w]
    on_boxes = 0
    for step in range(150):
        if step % 25 == 0:
            wmimic.forward(m, d)
            for w, x in enumerate(xs):
                mujoco.mj_forward(mjm, x)
                _assert_contacts_match(m, d, w, x, f"step {step}")
                np.testing.assert_array_equal(d.body_contact.numpy()[w], ground_touch(mjm, x))
                on_boxes += sum(mjm.geom_type[x.contact[i].geom1] == mujoco.mjtGeom.mjGEOM_BOX
                                or mjm.geom_type[x.contact[i].geom2] == mujoco.mjtGeom.mjGEOM_BOX
                                for i in range(x.ncon))
        wmimic.step(m, d)
        for x in xs:
            mujoco.mj_step(mjm, x)
    assert on_boxes > 20


def test_a_body_on_a_terrain_box_is_a_ground_contact():
    """The humanoid lying on its back on a platform box: its spheres and capsules touch the box (MuJoCo makes the box
    their pair's second geom), and those bodies are flagged as touching the ground, as MuJoCo's contacts say, so
    that a fall onto terrain ends an episode as one onto the floor does."""
    from test_contact import _assert_contacts_match, ground_touch

    from wmimic.terrain import Box

    mjm = add_terrain(wmimic.character_file(""), [Box((0.0, 0.0, 0.15), (1.5, 1.5, 0.15))])
    x = mujoco.MjData(mjm)
    x.qpos[:] = mjm.qpos0
    x.qpos[3:7] = [np.cos(np.pi / 4), 0.0, -np.sin(np.pi / 4), 0.0]  # pitched back onto its back
    mujoco.mj_kinematics(mjm, x)
    chest_geom = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_GEOM, "chest")
    x.qpos[2] += 0.3 - (x.geom_xpos[chest_geom, 2] - mjm.geom_size[chest_geom, 0]) - 0.005  # the chest 5 mm into the top
    mujoco.mj_forward(mjm, x)
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, 1)
    d.qpos.assign(x.qpos[None])
    wmimic.forward(m, d)
    _assert_contacts_match(m, d, 0, x, "lying on a box")
    touch = ground_touch(mjm, x)
    chest = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, "chest")
    on_box = {int(mjm.geom_bodyid[x.contact[i].geom1]) for i in range(x.ncon)
              if mjm.geom_type[x.contact[i].geom2] == mujoco.mjtGeom.mjGEOM_BOX and mjm.geom_bodyid[x.contact[i].geom2] == 0}
    assert touch[chest] == 1 and chest in on_box  # the chest's sphere is the first geom of its pair with the box
    np.testing.assert_array_equal(d.body_contact.numpy()[0], touch)


def _heading_rotation(xquat_wxyz: np.ndarray) -> np.ndarray:
    """The 2x2 rotation of a body's heading (the yaw of its +x axis), in numpy."""
    m9 = np.zeros(9)
    mujoco.mju_quat2Mat(m9, np.asarray(xquat_wxyz, dtype=np.float64))
    x = m9.reshape(3, 3)[:, 0]
    yaw = np.arctan2(x[1], x[0])
    return np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])


def test_imitation_over_terrain_reference_and_scan():
    """--terrain: the reference root stands on the terrain (the clip's root height plus the highest of MuJoCo's
    ray heights in a 0.5 m square about it) and the observation's height scan is the root's height above mj_ray's terrain at each grid point in the
    root's heading frame."""
    import torch

    from wmimic.env import EnvConfig, ImitationEnv
    from wmimic.reward import root_body
    from wmimic.terrain import scan_points

    env = ImitationEnv(EnvConfig(motion="humanoid3d_walk", num_envs=5, terrain="stairs_up", terrain_levels=3),
                       device=DEVICE, seed=2)
    t0 = torch.tensor([0.3, 4.9, 5.6, 6.3, 8.0])  # the walk's root 0.4 to 8 m along its tile
    env.reset(t0)
    flat = wmimic.make_data(env.m, 5)
    wmimic.reference_state(env.m, flat, env.motion, env._wp["clip_time"])
    ref = env.d_ref.qpos.numpy()
    patch = np.array([(0.25 * i, 0.25 * j) for i in (-1, 0, 1) for j in (-1, 0, 1)])  # the 0.5 m square of 9
    under = np.array([_mj_heights(env.mjm, ref[w, :2] + patch).max() for w in range(5)])
    assert (under > 0.05).sum() >= 2  # some of the worlds do stand on steps
    np.testing.assert_allclose(ref[:, 2], flat.qpos.numpy()[:, 2] + under, atol=2e-5)
    np.testing.assert_allclose(ref[:, 3:], flat.qpos.numpy()[:, 3:], atol=0)
    # an evaluation's worlds take the levels in turn (one row here): tiles 0, 1, 2, 0, 1, each 6 m along x
    np.testing.assert_allclose(ref[:, :2], flat.qpos.numpy()[:, :2] + np.array([[0, 0], [6, 0], [12, 0], [0, 0],
                                                                                 [6, 0]]), atol=1e-5)
    points = scan_points()
    assert points.shape == (187, 2) and env.obs_dim == env._scan_col + 187 + env.task.goal_dim
    obs = env.obs.cpu().numpy()
    root = root_body(env.m)
    xpos, xquat = env.d.xpos.numpy()[:, root], env.d.xquat.numpy()[:, root]
    for w in range(5):
        world_pts = xpos[w, :2] + points.astype(np.float64) @ _heading_rotation(xquat[w]).T
        np.testing.assert_allclose(obs[w, env._scan_col:env._scan_col + 187], xpos[w, 2] - _mj_heights(env.mjm,
                                   world_pts), atol=3e-5)


def test_heading_task_over_terrain():
    """--task heading with --terrain: the reference starts on the world's tile turned toward its goal, later follows
    the simulated root, and stands on the terrain under it (the clip's root height plus the highest of MuJoCo's ray
    heights in a 0.5 m square about it); the curriculum, which promotes by the way along the tile, is refused."""
    import torch

    from wmimic.env import EnvConfig, ImitationEnv

    env = ImitationEnv(EnvConfig(motion="humanoid3d_walk", num_envs=4, terrain="stairs_up", terrain_levels=2,
                                 task="heading"), device=DEVICE, seed=3)
    env.reset(torch.tensor([0.3, 4.9, 5.6, 6.3]))
    patch = np.array([(0.25 * i, 0.25 * j) for i in (-1, 0, 1) for j in (-1, 0, 1)])
    flat = wmimic.make_data(env.m, 4)
    lifted = 0
    for step in range(12):
        ref = env.d_ref.qpos.numpy()
        wmimic.reference_state(env.m, flat, env.motion, env._wp["clip_time"])
        under = np.array([_mj_heights(env.mjm, ref[w, :2] + patch).max() for w in range(4)])
        np.testing.assert_allclose(ref[:, 2], flat.qpos.numpy()[:, 2] + under, atol=2e-5, err_msg=f"step {step}")
        lifted += int((under > 0.05).sum())
        # RSI starts each world on its reference; after that the task anchors the reference on the simulated root
        np.testing.assert_allclose(ref[:, :2], env.d.qpos.numpy()[:, :2], atol=1e-5, err_msg=f"step {step}")
        if step == 0:  # on its tile: levels 0, 1, 0, 1 are x 0 and 6 m on
            np.testing.assert_allclose(ref[:, 0] - flat.qpos.numpy()[:, 0], [0.0, 6.0, 0.0, 6.0], atol=1e-5)
        env.step(torch.zeros(4, env.action_dim, device=env.torch_device))
    assert lifted > 0  # some references stood on steps
    with pytest.raises(ValueError, match="without --terrain-curriculum"):
        ImitationEnv(EnvConfig(motion="humanoid3d_walk", num_envs=2, terrain="stairs_up", terrain_curriculum=True,
                               task="heading"), device=DEVICE)


@pytest.mark.slow
def test_train_over_terrain_from_the_command_line(tmp_path):
    from wmimic.checkpoint import load_checkpoint
    from wmimic.cli import main

    run = tmp_path / "run"
    assert main(["train", "--motion", "humanoid3d_walk", "--terrain", "stairs_up,gaps", "--terrain-levels", "2",
                 "--terrain-curriculum", "--iterations", "1", "--num-envs", "4", "--device", DEVICE, "--eval-every",
                 "0", "--out", str(run), "--no-progress"]) == 0
    env_cfg = load_checkpoint(run / "last.pt")["config"]["env"]
    assert env_cfg["terrain"] == "stairs_up,gaps" and env_cfg["terrain_curriculum"]
    with open(run / "metrics.csv") as f:
        assert 0.0 <= float(next(csv.DictReader(f))["terrain_level"]) <= 1.0
    assert main(["eval", "--checkpoint", str(run / "last.pt"), "--episodes", "2", "--seconds", "0.3"]) == 0
    usd = tmp_path / "t.usda"
    assert main(["play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--seconds", "0.2",
                 "--num-envs", "2", "--device", DEVICE]) == 0
    from wmimic.render import read_usd

    data = read_usd(usd)
    mjm = add_terrain(wmimic.character_file(""), terrain_boxes(("stairs_up", "gaps"), levels=2))
    boxes = [g for g in range(mjm.ngeom) if mjm.geom_bodyid[g] == 0 and mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX]
    assert len(data["terrain"]) == len(boxes) > 10
    for (pos, mat, size), g in zip(data["terrain"], boxes):
        np.testing.assert_allclose(pos, mjm.geom_pos[g], atol=1e-5)
        np.testing.assert_allclose(size, mjm.geom_size[g], atol=1e-5)
        np.testing.assert_allclose(mat, _quat_mat(mjm.geom_quat[g]),
                                   atol=1e-5)
    assert main(["train", "--terrain", "lava", "--iterations", "1", "--out", str(tmp_path / "x")]) == 2


def _quat_mat(q) -> np.ndarray:
    m9 = np.zeros(9)
    mujoco.mju_quat2Mat(m9, np.asarray(q, dtype=np.float64))
    return m9.reshape(3, 3)


def test_terrain_curriculum_and_rows():
    """Worlds spread over the rows (world i on sub-terrain i mod 2, at its row's middle) and, under the
    curriculum, start at level 0 and move one harder after an episode that walked more than half its 6 m tile,
    one easier after a fall, within the levels."""
    import torch

    from wmimic.env import EnvConfig, ImitationEnv

    env = ImitationEnv(EnvConfig(motion="humanoid3d_walk", num_envs=6, terrain="stairs_up,gaps", terrain_levels=3,
                                 terrain_curriculum=True), device=DEVICE, seed=1)
    env.reset()
    ref = env.d_ref.qpos.numpy()
    np.testing.assert_allclose(ref[:, 1], np.array([-1.5, 1.5] * 3) + env.clips.clips[0].qpos[0, 1], atol=0.3)
    assert env._level.tolist() == [0] * 6
    env._level.copy_(torch.tensor([0, 1, 2, 2, 0, 1]))
    td = env.torch_device
    done = torch.tensor([True, True, True, True, False, True], device=td)
    fell = torch.tensor([False, True, False, True, False, False], device=td)
    root_x = torch.tensor([6.5, 9.0, 18.5, 14.0, 7.0, 8.0], dtype=torch.float64, device=td)
    # by hand: walked 6.5 m (more than half a tile, 3 m), fell, walked 6.5 m at the top level (stays 2), fell, not
    # done, walked 2 m
    assert env.terrain_levels(done, fell, root_x).tolist() == [1, 0, 2, 1, 0, 1]

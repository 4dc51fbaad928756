"""Tasks on top of imitation: the heading task's reward, goal features, turned reference, goal schedule, resume
and command line, each against an independent computation (numpy, MuJoCo)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch
from conftest import DEEPMIMIC, DEVICE, assert_close, needs_deepmimic, train_with_a_break

from wmimic import quat
from wmimic.env import EnvConfig, ImitationEnv
from wmimic.smooth import com_pos, com_vel, kinematics
from wmimic.tasks import TASKS, make_task


def _env(n=6, seed=3, **kw):
    return ImitationEnv(EnvConfig(num_envs=n, task="heading", **kw), device=DEVICE, seed=seed)


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def test_registry_and_option_errors():
    assert set(TASKS) == {"none", "heading", "strike"}
    with pytest.raises(ValueError, match=r"'jump' is not a task; expected one of \['heading', 'none', 'strike'\]"):
        ImitationEnv(EnvConfig(num_envs=2, task="jump"), device=DEVICE)
    with pytest.raises(ValueError, match=r"\['sped'\] are not options of the task 'heading'"):
        _env(2, task_options={"sped": 1.0})
    with pytest.raises(ValueError, match="task_options.speed"):
        _env(2, task_options={"speed": [2.0, 1.0]})
    with pytest.raises(ValueError, match="imitation_weight -0.5 and task_weight 1.5"):
        _env(2, imitation_weight=-0.5, task_weight=1.5)
    env = ImitationEnv(EnvConfig(num_envs=2), device=DEVICE)
    assert env.task.name == "none" and env.obs_dim == 515 and env.task.reward() is None
    with pytest.raises(ValueError, match="no free root"):
        make_task("heading", type("E", (), {"clips": (type("M", (), {"free_root": False, "name": "x"})(),)})(), {})


def test_heading_reward_and_metrics_against_numpy_and_mujoco():
    """Random states: v_com from MuJoCo's subtree_linvel, the reward and metrics from the paper's formula."""
    env = _env(8)
    env.reset()
    mjm, m, d = env.mjm, env.m, env.d
    rng = np.random.default_rng(0)
    qpos = d.qpos.numpy().copy()
    qvel = rng.normal(size=(8, mjm.nv)) * 0.8
    qvel[:, :2] += rng.normal(size=(8, 2)) * 1.5
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    heading = rng.uniform(-np.pi, np.pi, 8)
    speed = rng.uniform(0.0, 2.0, 8)
    env.task.heading.copy_(torch.tensor(heading, dtype=torch.float32))
    env.task.speed.copy_(torch.tensor(speed, dtype=torch.float32))
    kinematics(m, d)
    com_pos(m, d)
    com_vel(m, d)
    reward = env.task.reward().cpu().numpy()
    values, _ = env.task.metrics()
    mjd = mujoco.MjData(mjm)
    for i in range(8):
        mjd.qpos[:], mjd.qvel[:] = qpos[i], qvel[i]
        mujoco.mj_forward(mjm, mjd)
        mujoco.mj_subtreeVel(mjm, mjd)
        v = mjd.subtree_linvel[1]  # the root body's subtree: the whole character
        d_star = np.array([np.cos(heading[i]), np.sin(heading[i])])
        along = v[:2] @ d_star
        short = max(0.0, speed[i] - along)
        assert_close(reward[i], np.exp(-2.5 * short**2), f"reward of world {i}", atol=2e-5)
        assert_close(values["goal_speed"][i].item(), along, f"speed along d* of world {i}", atol=2e-5)
        assert_close(values["goal_speed_shortfall"][i].item(), short, f"shortfall of world {i}", atol=2e-5)
        err = abs(_wrap(np.arctan2(v[1], v[0]) - heading[i]))
        assert_close(values["goal_heading_err"][i].item(), err, f"heading error of world {i}", atol=1e-4)
        assert values["goal_within_1rad"][i].item() == float(err <= 1.0)


def test_goal_features_are_in_the_characters_heading_frame():
    env = _env(4)
    env.reset()
    d = env.d
    qpos0 = d.qpos.numpy().copy()
    goal = 1.1
    env.task.heading.fill_(goal)
    env._observe("obs")
    unturned = env.obs[:, -3:].cpu().numpy()
    yaws = np.array([0.0, 0.7, -2.0, 3.0])
    qpos = qpos0.copy()
    qpos[:, 3:7] = quat.mul(quat.yaw(yaws), qpos[:, 3:7])
    d.qpos.assign(qpos)
    env._observe("obs")
    feats = env.obs[:, -3:].cpu().numpy()
    rel = goal - quat.heading(qpos[:, 3:7])
    assert_close(feats[:, 0], np.cos(rel), "cos of the goal in the heading frame", atol=1e-5)
    assert_close(feats[:, 1], np.sin(rel), "sin of the goal in the heading frame", atol=1e-5)
    assert_close(feats[:, 2], env.task.speed.cpu().numpy(), "target speed", atol=0)
    # turning the character and its goal together leaves the features as they are
    env.task.heading.copy_(torch.tensor(goal + yaws, dtype=torch.float32))
    env._observe("obs")
    assert_close(env.obs[:, -3:].cpu().numpy(), unturned, "features under a common turn", atol=1e-5)


def test_reference_is_turned_to_the_target_and_anchored_on_the_character():
    """Against the untransformed clip of an imitation-only environment at the same clip times."""
    n = 6
    env, plain = _env(n, seed=4), ImitationEnv(EnvConfig(num_envs=n), device=DEVICE, seed=4)
    env.reset()
    plain.reset()
    torch.testing.assert_close(env._clip_time, plain._clip_time, rtol=0, atol=0)
    psi = env.task.ref_yaw.cpu().numpy().astype(np.float64)
    assert_close(psi, _wrap(env.task.heading.cpu().numpy() - env.task.clip_heading), "reference yaw at a restart",
                 atol=1e-6)
    raw_q, raw_v = plain.d_ref.qpos.numpy(), plain.d_ref.qvel.numpy()
    q, v = env.d_ref.qpos.numpy(), env.d_ref.qvel.numpy()
    c, s = np.cos(psi), np.sin(psi)
    rot = lambda x: np.stack([c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1]], 1)  # noqa: E731
    # a restart turns the clip about its own root: the root stays, its heading and velocity turn
    assert_close(q[:, :2], raw_q[:, :2], "root position at a restart", atol=1e-5)
    assert_close(q[:, 3:7], quat.mul(quat.yaw(psi), raw_q[:, 3:7]), "root rotation", atol=1e-5)
    assert_close(v[:, :2], rot(raw_v[:, :2]), "root linear velocity", atol=1e-5)
    assert_close(v[:, 2:], raw_v[:, 2:], "the other velocities", atol=1e-6)
    assert_close(q[:, 7:], raw_q[:, 7:], "joint positions", atol=1e-6)
    # the reference 10 steps ahead has moved toward the target, at the clip's speed
    ahead = env.d_target[1].qpos.numpy()[:, :2] - q[:, :2]
    raw_ahead = plain.d_target[1].qpos.numpy()[:, :2] - raw_q[:, :2]
    assert_close(ahead, rot(raw_ahead), "the reference's path 10 steps ahead", atol=1e-5)
    direction = np.arctan2(ahead[:, 1], ahead[:, 0])
    assert np.abs(_wrap(direction - env.task.heading.cpu().numpy())).max() < 0.3
    # after a step, the reference at the new time starts from where the character is
    env.step(torch.zeros(n, env.action_dim))
    alive = env._steps.cpu().numpy() == 1
    assert alive.any()
    assert_close(env.d_ref.qpos.numpy()[alive, :2], env.d.qpos.numpy()[alive, :2], "reference root on the character",
                 atol=1e-5)


def test_goal_schedule_and_bounded_reference_turn():
    env = _env(2)
    env.task.set_schedule([0.0, 0.5], [[0.0, math.pi / 2], [0.0, -math.pi]])
    env.reset()
    assert_close(env.task.heading.cpu().numpy(), [0.0, 0.0], "schedule at time 0")
    assert_close(env.task.ref_yaw.cpu().numpy(), [-env.task.clip_heading] * 2, "reference faces the first target",
                 atol=1e-6)
    env.disable_falls()
    yaw = [env.task.ref_yaw.cpu().numpy().copy()]
    since = []
    for _ in range(40):
        env.step(torch.zeros(2, env.action_dim))
        yaw.append(env.task.ref_yaw.cpu().numpy().copy())
        since.append(env.task.since.cpu().numpy().copy())
    assert_close(env.task.heading.cpu().numpy(), [math.pi / 2, -math.pi], "schedule after 0.5 s", atol=1e-6)
    steps = np.abs(_wrap(np.diff(np.array(yaw), axis=0)))
    assert steps.max() <= 0.15 + 1e-5, "the reference turns at most turn_per_step per step"
    final = _wrap(np.array([math.pi / 2, -math.pi]) - env.task.clip_heading)
    assert_close(np.abs(_wrap(yaw[-1] - final)), [0.0, 0.0], "the reference has turned to the target", atol=1e-5)
    change = int(round(0.5 / env.dt))  # the step whose end reaches 0.5 s changes the goal: its clock restarts
    assert since[change - 1][0] == 0.0 and since[change - 2][0] > 0.4


def test_random_goals_change_with_sharp_turns():
    env = _env(64, task_options={"change_seconds": [0.2, 0.4], "sharp_prob": 0.5, "max_change": 0.3})
    env.reset()
    env.disable_falls()
    turns = []
    for _ in range(30):
        before = env.task.heading.cpu().numpy().copy()
        env.step(torch.zeros(64, env.action_dim))
        delta = np.abs(_wrap(env.task.heading.cpu().numpy() - before))
        turns.extend(delta[delta > 0])
    turns = np.array(turns)
    assert len(turns) > 64 * 2, "every world changed goal several times in 1 s"
    assert (turns <= 0.3 + 1e-6).mean() > 0.4 and (turns > 1.0).mean() > 0.2, "small turns and sharp ones"
    speed = env.task.speed.cpu().numpy()
    lo, hi = env.task.speed_range
    assert hi == pytest.approx(env.task.clip_speed) and lo == pytest.approx(0.8 * hi)
    assert (speed >= lo - 1e-6).all() and (speed <= hi + 1e-6).all()


def test_blended_reward_and_task_state_resume_exactly():
    env = _env(4, seed=9)
    env.reset()
    env.disable_falls()
    for _ in range(5):
        _, reward, _, info = env.step(torch.zeros(4, env.action_dim))
    torch.testing.assert_close(reward, 0.7 * info["terms"]["imitation"] + 0.3 * info["terms"]["task"])
    state = env.state_dict()
    actions = torch.randn(12, 4, env.action_dim, generator=torch.Generator().manual_seed(0)) * 0.2
    runs = []
    for e in (env, None):
        if e is None:
            e = _env(4, seed=1)  # another seed: everything must come from the state
            e.disable_falls()
            e.load_state_dict(state)
        out = [e.step(a)[1] for a in actions]
        runs.append((torch.stack(out), e.obs, e.task.heading.clone(), e.task.ref_yaw.clone()))
    for a, b in zip(*runs):
        torch.testing.assert_close(a, b, rtol=0, atol=0)


def _train_cfg(out, iterations):
    from wmimic.config import TrainConfig
    from wmimic.ppo import PPOConfig

    return TrainConfig(env=EnvConfig(num_envs=4, time_limit=1.0, task="heading",
                                     task_options={"change_seconds": [0.2, 0.5]}),
                       ppo=PPOConfig(num_steps=4, num_minibatches=2, num_epochs=2, hidden=(32, 32)),
                       iterations=iterations, device=DEVICE, out=str(out), seed=2, eval_every=1, eval_envs=2,
                       eval_seconds=0.5)


def _cli(capsys, *args):
    """``wmimic ARGS`` in this process (main), as the other training tests: its exit status and what it printed."""
    from types import SimpleNamespace

    from wmimic.cli import main

    capsys.readouterr()
    try:
        rc = main(list(args))
    except SystemExit as e:  # argparse's errors
        rc = e.code
    printed = capsys.readouterr()
    return SimpleNamespace(returncode=rc, stdout=printed.out, stderr=printed.err)


def test_cli_train_eval_and_play_with_the_heading_task(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    run = tmp_path / "run"
    r = _cli(capsys, "train", "--task", "heading", "--iterations", "2", "--num-envs", "4", "--device", "cpu", "--out",
             str(run), "--eval-every", "1", "--eval-envs", "2", "--eval-seconds", "0.5", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "task heading: target speed" in r.stdout and "reward 0.7 imitation + 0.3 task" in r.stdout
    r = _cli(capsys, "eval", "--checkpoint", str(run / "last.pt"), "--episodes", "2", "--seconds", "1")
    assert r.returncode == 0, r.stderr
    assert "goal_heading_err" in r.stdout and "goal_within_1rad" in r.stdout and "task: heading" in r.stdout
    usd = tmp_path / "turns.usda"
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--seconds", "1",
             "--heading-schedule", "0:0,0.5:90")
    assert r.returncode == 0, r.stderr
    assert "target direction as a green arrow" in r.stdout
    stage = Usd.Stage.Open(str(usd))
    arrow = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/target"))
    rotate = next(op for op in arrow.GetOrderedXformOps() if op.GetOpType() == UsdGeom.XformOp.TypeRotateZ)
    assert rotate.Get(0) == pytest.approx(0.0) and rotate.Get(30) == pytest.approx(90.0, abs=1e-4)
    translate = arrow.GetOrderedXformOps()[0].Get(30)
    root = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/sim/root")).GetOrderedXformOps()[0].Get(30)
    assert translate[0] == pytest.approx(root[0]) and translate[1] == pytest.approx(root[1])
    fixed = tmp_path / "fixed.usda"
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(fixed), "--seconds", "0.5",
             "--heading", "45")
    assert r.returncode == 0, r.stderr
    stage = Usd.Stage.Open(str(fixed))
    rotate = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/target")).GetOrderedXformOps()[1]
    assert rotate.Get(0) == pytest.approx(45.0) and rotate.Get(15) == pytest.approx(45.0)
    r = _cli(capsys, "play", "--checkpoint", "walk", "--usd", str(usd), "--seconds", "0.5", "--heading", "45")
    assert r.returncode != 0 and "trained with --task heading" in r.stderr
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--heading-schedule", "1:0,2:90")
    assert r.returncode != 0 and "must start at 0" in r.stderr


def _box_distance(local, half):
    return float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)))


@pytest.mark.parametrize("effector", ["right_wrist", "right_ankle", "right_knee"])  # sphere, box, capsule
def test_strike_hit_and_reward_against_numpy_and_mujoco(effector):
    n = 6
    env = ImitationEnv(EnvConfig(num_envs=n, task="strike", task_options={"effector": effector}), device=DEVICE,
                       seed=2)
    env.reset()
    mjm, task = env.mjm, env.task
    geom = task.table["geom"]
    qpos = env.d.qpos.numpy().copy()
    mjd = mujoco.MjData(mjm)
    centre, mat = [], []
    for i in range(n):
        mjd.qpos[:] = qpos[i]
        mujoco.mj_kinematics(mjm, mjd)
        centre.append(mjd.geom_xpos[geom].copy())
        mat.append(mjd.geom_xmat[geom].reshape(3, 3).copy())
    # targets at chosen gaps from the effector's centre: well inside, just inside, just outside, far
    rng = np.random.default_rng(1)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    reach = np.array([0.05, 0.2, 0.26, 0.35, 0.6, 1.2])
    target = np.stack(centre) + direction * reach[:, None]
    task.target.copy_(torch.tensor(target, dtype=torch.float32))
    task.hit.zero_()
    kinematics(env.m, env.d)
    reward = task.reward().cpu().numpy()
    values, _ = task.metrics()
    gtype, size = mjm.geom_type[geom], mjm.geom_size[geom]
    for i in range(n):
        local = mat[i].T @ (target[i] - centre[i])
        if gtype == mujoco.mjtGeom.mjGEOM_SPHERE:
            dist = max(0.0, np.linalg.norm(local) - size[0])
        elif gtype == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = np.clip(local[2], -size[1], size[1])
            dist = max(0.0, np.linalg.norm(local - [0, 0, z]) - size[0])
        else:
            dist = _box_distance(local, size)
        gap = dist - 0.2
        touch = gap <= 0
        expected = 1.0 if touch else np.exp(-4 * np.sum((target[i] - centre[i]) ** 2))
        assert_close(reward[i], expected, f"{effector}: reward of world {i} (gap {gap:.3f} m)", atol=2e-5)
        assert_close(values["goal_distance"][i].item(), max(gap, 0.0), f"{effector}: gap of world {i}", atol=2e-5)
        assert values["goal_hit"][i].item() == float(touch) and task.hit[i].item() == int(touch)
    assert 0 < task.hit.sum() < n, "the targets chosen must both hit and miss"
    # a target once hit stays hit: moved far away, it still rewards 1
    task.target.copy_(task.target + 5.0)
    reward2 = task.reward().cpu().numpy()
    hit = task.hit.cpu().numpy().astype(bool)
    assert np.all(reward2[hit] == 1.0) and np.all(reward2[~hit] < 1e-6)


def test_strike_goal_features_and_targets_on_the_clips_path():
    """With no offsets the target is where the clip's own effector is at its strike (the reference passes
    through it); the features are the target relative to the root in the root's heading frame (numpy)."""
    n = 4
    opts = {"distance_offset": 0.0, "bearing_offset": 0.0, "height_offset": 0.0, "effector": "right_wrist"}
    env = ImitationEnv(EnvConfig(num_envs=n, task="strike", task_options=opts), device=DEVICE, seed=0)
    times = env.motion.frame_times
    start = torch.tensor(times[[0, 3, 9, 14]], dtype=torch.float32)
    obs = env.reset(start)
    q = env.d.qpos.numpy()
    rel = quat.rotate(quat.conj(quat.yaw(quat.heading(q[:, 3:7]))), env.task.target.cpu().numpy() - q[:, :3])
    assert_close(obs[:, -4:-1].cpu().numpy(), rel, "target in the heading frame", atol=1e-5)
    assert_close(obs[:, -1].cpu().numpy(), np.zeros(n), "hit flags")
    env.disable_falls()
    geom = env.task.table["geom"]
    target = env.task.target.cpu().numpy().copy()
    closest = np.full(n, np.inf)
    for _ in range(len(times)):
        env.step(torch.zeros(n, env.action_dim))
        ref = env.d_ref.geom_xpos.numpy()[:, geom]
        closest = np.minimum(closest, np.linalg.norm(ref - target, axis=1))
    assert closest.max() < 1e-3, f"the clip's effector passes {closest} m from the nominal targets"


def _root_frame(q: np.ndarray):
    """Root positions (N, 3) and headings (N,) [rad] of qpos rows (hand formula: the yaw of the root quaternion's
    x axis, w x y z)."""
    w, x, y, z = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
    return q[:, :3], np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


@pytest.mark.parametrize("effector, heights", [("right_wrist", (0.3, 1.6)), ("right_ankle", (0.1, 1.2))])
def test_strike_targets_around_the_character_lie_in_the_ranges(effector, heights):
    """placement around: each target's distance from the reference root, bearing from its heading and height lie
    in the ranges (the default heights by hand or foot), and they spread over them."""
    n = 64
    opts = {"effector": effector, "placement": "around"}
    env = ImitationEnv(EnvConfig(num_envs=n, task="strike", task_options=opts), device=DEVICE, seed=0)
    env.reset()
    root, head = _root_frame(env.d_ref.qpos.numpy())
    target = env.task.target.cpu().numpy()
    d = target[:, :2] - root[:, :2]
    dist = np.linalg.norm(d, axis=1)
    bearing = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - head)))
    assert 0.5 - 1e-5 <= dist.min() and dist.max() <= 1.2 + 1e-5 and dist.max() - dist.min() > 0.4
    assert np.abs(bearing).max() <= np.pi / 2 + 1e-5 and bearing.min() < -1.0 and bearing.max() > 1.0
    lo, hi = heights
    assert lo - 1e-6 <= target[:, 2].min() and target[:, 2].max() <= hi + 1e-6
    assert "anywhere around the character" in env.task.describe()


def test_play_target_puts_every_world_s_target_at_one_point():
    """wmimic play --target 0.8,0.3,1.2: each world's target 0.8 m ahead, 0.3 m left of its reference root's
    heading and 1.2 m high (hand computation)."""
    n = 3
    env = ImitationEnv(EnvConfig(num_envs=n, task="strike", task_options={"effector": "right_wrist"}), device=DEVICE,
                       seed=0)
    env.task.play_goals({"target": (0.8, 0.3, 1.2)}, 2.0)
    env.reset(torch.tensor([0.0, 0.3, 0.6]))
    root, head = _root_frame(env.d_ref.qpos.numpy())
    c, s_ = np.cos(head), np.sin(head)
    expected = np.stack([root[:, 0] + 0.8 * c - 0.3 * s_, root[:, 1] + 0.8 * s_ + 0.3 * c, np.full(n, 1.2)], 1)
    assert_close(env.task.target.cpu().numpy(), expected, "targets", atol=1e-5)


@pytest.mark.parametrize("task", ["heading", "strike"])
def test_training_with_a_task_resumes_exactly(tmp_path, task):
    def cfg(out, iterations):
        c = _train_cfg(out, iterations)
        c.env.task = task
        c.env.task_options = {"change_seconds": [0.2, 0.5]} if task == "heading" else {"after_hit": "new"}
        return c

    a, b = train_with_a_break(cfg, tmp_path)
    for k, v in a["env_state"]["task"].items():
        if k != "generator":
            torch.testing.assert_close(v, b["env_state"]["task"][k], rtol=0, atol=0, msg=f"task state {k}")
    assert torch.equal(a["env_state"]["task"]["generator"], b["env_state"]["task"]["generator"])
    header = (tmp_path / "a" / "metrics.csv").read_text().splitlines()[0].split(",")
    expected = {"heading": {"eval_goal_heading_err", "eval_goal_within_1rad"},
                "strike": {"eval_goal_hit_rate", "eval_goal_hit_time_s", "eval_goal_distance"}}[task]
    assert {"reward_task", "reward_imitation"} | expected <= set(header)


def test_cli_train_eval_and_play_with_the_strike_task(tmp_path, capsys):
    from pxr import Usd, UsdGeom

    run = tmp_path / "run"
    r = _cli(capsys, "train", "--task", "strike", "--effector", "right_wrist", "--iterations", "2", "--num-envs", "4",
             "--device", "cpu", "--out", str(run), "--eval-every", "1", "--eval-envs", "2", "--eval-seconds", "0.5",
             "--no-progress")
    assert r.returncode == 0, r.stderr
    assert "task strike: right_wrist hits a 0.2 m sphere" in r.stdout
    r = _cli(capsys, "eval", "--checkpoint", str(run / "last.pt"), "--episodes", "4", "--seconds", "1")
    assert r.returncode == 0, r.stderr
    assert "goal_hit_rate" in r.stdout and "goal_hit_time_s" in r.stdout and "task: strike" in r.stdout
    usd = tmp_path / "strike.usda"
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--seconds", "1")
    assert r.returncode == 0, r.stderr
    assert "target as a sphere" in r.stdout
    stage = Usd.Stage.Open(str(usd))
    sphere = UsdGeom.Sphere(stage.GetPrimAtPath("/World/env_0/target_sphere"))
    assert sphere.GetRadiusAttr().Get() == pytest.approx(0.2)
    colours = {tuple(round(c, 2) for c in sphere.GetDisplayColorAttr().Get(k)[0]) for k in range(31)}
    assert colours <= {(0.9, 0.2, 0.2), (0.2, 0.8, 0.3)} and colours
    fixed = tmp_path / "fixed.usda"
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(fixed), "--seconds", "0.2",
             "--target", "0.8,0.3,1.2")
    assert r.returncode == 0, r.stderr
    stage = Usd.Stage.Open(str(fixed))
    ops = UsdGeom.Xformable(stage.GetPrimAtPath("/World/env_0/target_sphere")).GetOrderedXformOps()
    assert ops[0].Get(0)[2] == pytest.approx(1.2)
    r = _cli(capsys, "play", "--checkpoint", str(run / "last.pt"), "--usd", str(usd), "--target", "0.8,0.3")
    assert r.returncode != 0 and "expected FWD,LEFT,UP" in r.stderr
    r = _cli(capsys, "train", "--task", "strike", "--effector", "nose", "--iterations", "1", "--device", "cpu", "--out",
             str(tmp_path / "bad"))
    assert r.returncode != 0 and "task_options.effector: no body 'nose'" in r.stderr


@needs_deepmimic
def test_strike_on_deepmimic_punch_restarts_before_the_strike():
    env = ImitationEnv(EnvConfig(num_envs=64, task="strike", motion=str(DEEPMIMIC / "motions" / "humanoid3d_punch.txt")),
                       device=DEVICE, seed=0)
    assert env.task.effector == "right_wrist" and env.motion.loop == "none"
    limit = env.task.table["time"] - 0.2
    assert 0.3 < limit < env.motion.duration
    env.reset()
    t0 = env._t0.cpu().numpy()
    assert t0.max() <= limit + 1e-6 and t0.min() >= 0.0 and np.ptp(t0) > 0.5 * limit
    spin = ImitationEnv(EnvConfig(num_envs=2, task="strike", motion=str(DEEPMIMIC / "motions" /
                                                                            "humanoid3d_spinkick.txt")),
                        device=DEVICE)
    assert spin.task.start_limit() is None and spin.task.effector in ("left_ankle", "right_ankle")


@pytest.mark.slow
def test_shipped_heading_policy_turns_around(tmp_path, capsys):
    """The README's command for the shipped heading policy: replayed on the CPU (MuJoCo C physics), it walks along
    +x, is told to turn back at 3 s, and walks along -x without falling; eval's direction metrics agree."""
    from pxr import Usd, UsdGeom

    usd = tmp_path / "turn.usda"
    r = _cli(capsys, "play", "--checkpoint", "walk_heading", "--usd", str(usd), "--seconds", "7", "--heading-schedule",
             "0:0,3:180", "--device", "cpu")
    assert r.returncode == 0, r.stderr
    assert "(0 fell)" in r.stdout
    stage = Usd.Stage.Open(str(usd))
    root = stage.GetPrimAtPath("/World/env_0/sim/root")
    x = [UsdGeom.XformCache(float(k)).GetLocalToWorldTransform(root).ExtractTranslation()[0] for k in (0, 90, 150,
                                                                                                       210)]
    assert x[1] - x[0] > 1.0, f"walked {x[1] - x[0]:.2f} m along +x in the first 3 s"
    assert x[3] - x[2] < -1.0, f"walked {x[3] - x[2]:.2f} m along +x in the last 2 s, after the reversal"
    res_path = tmp_path / "eval.json"
    r = _cli(capsys, "eval", "--checkpoint", "walk_heading", "--episodes", "4", "--seconds", "9", "--device", "cpu",
             "--json", str(res_path))
    assert r.returncode == 0, r.stderr
    import json

    res = json.loads(res_path.read_text())
    assert res["fall_rate"] == 0.0 and res["goal_within_1rad"] > 0.9 and res["goal_heading_err"] < 0.4

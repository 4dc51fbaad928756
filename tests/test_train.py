"""Training: exact resumption, atomic checkpoints, the NaN guard, checkpoint errors, eval, and the CLI."""

from __future__ import annotations

import dataclasses
import json
import pathlib
import shutil

import numpy as np
import pytest
import torch
from conftest import DEVICE, train_with_a_break

from wmimic.env import EnvConfig
from wmimic.ppo import Normalizer, PPOConfig
from wmimic.checkpoint import TrainingError, load_checkpoint
from wmimic.config import TrainConfig
from wmimic.evaluation import evaluate
from wmimic.train import train


def _cfg(out, iterations=2, **env):
    return TrainConfig(env=EnvConfig(**{"num_envs": 4, "time_limit": 1.0, **env}),
                       ppo=PPOConfig(num_steps=4, num_minibatches=2, num_epochs=2, hidden=(32, 32)),
                       iterations=iterations, device=DEVICE, out=str(out), seed=5)


def _params(path):
    return load_checkpoint(path)["model"]


@pytest.mark.slow
def test_resume_continues_exactly(tmp_path):
    train_with_a_break(_cfg, tmp_path)
    rows_a = (tmp_path / "a" / "metrics.csv").read_text().splitlines()
    rows_b = (tmp_path / "b" / "metrics.csv").read_text().splitlines()
    assert len(rows_a) == len(rows_b) == 4
    header = rows_a[0].split(",")
    # timing differs, and run b also evaluated at the end of its first call (iteration 2)
    skip = {header.index("steps_per_s"), header.index("wall_s")} | {
        i for i, k in enumerate(header) if k.startswith("eval_")}
    strip = lambda r: [x for i, x in enumerate(r.split(",")) if i not in skip]  # noqa: E731
    assert [strip(r) for r in rows_a] == [strip(r) for r in rows_b]
    evals = [k for k in header if k.startswith("eval_")]
    last_a, last_b = (dict(zip(header, rows[-1].split(","))) for rows in (rows_a, rows_b))
    assert [last_a[k] for k in evals] == [last_b[k] for k in evals] and last_a["eval_fall_rate"] != ""
    assert load_checkpoint(tmp_path / "b" / "last.pt")["iteration"] == 3
    assert json.loads((tmp_path / "b" / "config.json").read_text())["iterations"] == 3
    assert list((tmp_path / "b").glob(".*tmp*")) == [], "no temporary checkpoint files left behind"
    assert (tmp_path / "b" / "best.pt").is_file() and list((tmp_path / "b" / "tb").iterdir())


@pytest.mark.slow
def test_save_every_and_a_resume_after_a_hard_stop(tmp_path):
    """--save-every 2: last.pt at iterations 2 and 4 and at the run's end (5); a run stopped hard after iteration 3
    (its metrics.csv has row 3, its last.pt is iteration 2) resumes from 2, drops row 3 and ends as an unbroken
    run does, bit for bit."""
    import dataclasses
    import shutil

    full = dataclasses.replace(_cfg(tmp_path / "a", 5), save_every=2)
    train(full, progress=False)
    assert load_checkpoint(tmp_path / "a" / "last.pt")["iteration"] == 5
    run = tmp_path / "b"
    train(dataclasses.replace(full, out=str(run), iterations=2), progress=False)
    shutil.copy(run / "last.pt", tmp_path / "at2.pt")
    train(dataclasses.replace(full, out=str(run), iterations=3), resume=True, progress=False)
    shutil.copy(tmp_path / "at2.pt", run / "last.pt")  # as if it had stopped before writing iteration 3
    assert len((run / "metrics.csv").read_text().splitlines()) == 4
    train(dataclasses.replace(full, out=str(run)), resume=True, progress=False)
    iterations = [int(r.split(",")[0]) for r in (run / "metrics.csv").read_text().splitlines()[1:]]
    assert iterations == [1, 2, 3, 4, 5]
    a, b = _params(tmp_path / "a" / "last.pt"), _params(run / "last.pt")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=f"parameter {k} differs after resume")
    with pytest.raises(ValueError, match="save_every 0"):
        dataclasses.replace(full, save_every=0).validate()


def test_nan_stops_training_and_keeps_last_good_checkpoint(tmp_path, monkeypatch):
    from wmimic import env as env_mod

    step = env_mod.ImitationEnv.step
    calls = {"n": 0}

    def poisoned(self, actions):
        obs, reward, done, info = step(self, actions)
        calls["n"] += 1
        if calls["n"] == 6:  # second iteration (4 steps each)
            reward = reward.clone()
            reward[2] = float("nan")
        return obs, reward, done, info

    monkeypatch.setattr(env_mod.ImitationEnv, "step", poisoned)
    with pytest.raises(TrainingError, match=r"iteration 1: non-finite rewards, world 2"):
        train(_cfg(tmp_path, 3), progress=False)
    assert load_checkpoint(tmp_path / "last.pt")["iteration"] == 1


def test_checkpoint_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(TrainingError, match="cannot be read"):
        load_checkpoint(tmp_path / "junk.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(TrainingError, match="not a wmimic checkpoint"):
        load_checkpoint(tmp_path / "other.pt")
    train(_cfg(tmp_path / "run", 1), progress=False)
    ckpt = load_checkpoint(tmp_path / "run" / "last.pt")
    ckpt["obs_dim"] = 10
    torch.save(ckpt, tmp_path / "run" / "bad.pt")
    with pytest.raises(TrainingError, match="obs_dim 10 does not match"):
        evaluate(tmp_path / "run" / "bad.pt", episodes=2)


class _Payload:
    """Unpickling this object makes a folder: what a crafted checkpoint could do with any command."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        import os

        return os.mkdir, (self.path,)


def test_a_crafted_checkpoint_cannot_run_code(tmp_path, capsys):
    """A file that would run code if unpickled (a wmimic checkpoint's fields plus an object whose unpickling calls
    os.mkdir) is refused as data by load_checkpoint and by wmimic eval, and the code never runs."""
    from wmimic.cli import main

    marker = tmp_path / "ran"
    shipped = load_checkpoint("walk")
    torch.save({**shipped, "source": _Payload(marker)}, tmp_path / "crafted.pt")
    with pytest.raises(TrainingError, match=r"crafted.pt: cannot be read as a wmimic checkpoint: it holds Python "
                                            r"objects other than tensors, arrays and plain values \(posix.mkdir\)"):
        load_checkpoint(tmp_path / "crafted.pt")
    assert main(["eval", "--checkpoint", str(tmp_path / "crafted.pt"), "--episodes", "1", "--seconds", "0.1"]) != 0
    assert "never runs code" in capsys.readouterr().err
    assert not marker.exists(), "unpickling the crafted file ran its code"


def test_eval_metrics(tmp_path):
    train(_cfg(tmp_path, 1), progress=False)
    res = evaluate(tmp_path / "best.pt", episodes=2, seconds=0.3)
    for k in ("body_pos_err", "joint_rot_err", "end_eff_err", "fall_rate", "episode_length_steps",
              "normalized_return"):
        assert np.isfinite(res[k]), k
    assert 0 <= res["normalized_return"] <= 1 and 0 <= res["fall_rate"] <= 1
    assert res["normalized_imitation_return"] == pytest.approx(res["normalized_return"], abs=1e-6)  # no task
    assert res["episode_length_steps"] <= 9


def test_normalizer_merge_equals_all_data():
    rng = np.random.default_rng(0)
    x = torch.tensor(rng.normal(size=(100, 3)) * [1, 2, 3] + [4, 5, 6])
    a, b = Normalizer(3), Normalizer(3)
    a.update(x)
    for part in (x[:30], x[30:70], x[70:]):
        b.update(part)
    torch.testing.assert_close(a.mean, x.mean(0).double())
    torch.testing.assert_close(a.var, x.var(0, unbiased=False).double())
    torch.testing.assert_close(b.mean, a.mean)
    torch.testing.assert_close(b.var, a.var)


@pytest.mark.slow
def test_cli_train_and_eval(tmp_path, capsys):
    from wmimic.cli import main

    out = tmp_path / "cli"
    assert main(["train", "--iterations", "1", "--num-envs", "2", "--device", DEVICE, "--out", str(out),
                 "--no-progress"]) == 0
    assert (out / "last.pt").is_file() and (out / "best.pt").is_file()
    assert main(["train", "--iterations", "2", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert load_checkpoint(out / "last.pt")["iteration"] == 2
    moved = tmp_path / "moved"  # a run folder copied elsewhere resumes there, leaving the original alone
    shutil.copytree(out, moved)
    assert main(["train", "--iterations", "3", "--out", str(moved), "--resume", "--no-progress"]) == 0
    assert load_checkpoint(moved / "last.pt")["iteration"] == 3 and load_checkpoint(out / "last.pt")["iteration"] == 2
    assert len((moved / "metrics.csv").read_text().splitlines()) == 4
    assert main(["train", "--minutes", "0.001", "--out", str(moved), "--resume", "--no-progress"]) == 0
    assert load_checkpoint(moved / "last.pt")["iteration"] == 4, "--minutes on resume trains past the old limit"
    assert main(["eval", "--checkpoint", str(out / "best.pt"), "--episodes", "2", "--seconds", "0.2"]) == 0
    printed = capsys.readouterr().out
    assert "normalized_return" in printed and (out / "best.eval.json").is_file()
    assert main(["eval", "--checkpoint", str(tmp_path / "nope.pt")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["train", "--motion", "nosuch", "--out", str(tmp_path / "x")]) == 2
    assert "unknown motion 'nosuch'" in capsys.readouterr().err
    assert main(["train", "--device", "tpu", "--out", str(tmp_path / "y")]) == 2
    assert main(["play", "--checkpoint", str(out / "best.pt"), "--usd", str(tmp_path / "p.usda"), "--seconds",
                 "0.2"]) == 0
    assert "with the reference as a translucent ghost" in capsys.readouterr().out


def test_dataclass_roundtrip():
    cfg = _cfg("x")
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert dataclasses.replace(cfg, iterations=7).iterations == 7


@pytest.mark.slow
def test_ppo_learns_a_known_optimum():
    """The learner alone on a contextual bandit (reward -|a - W o|^2, one-step episodes): PPO must approach the
    optimal linear policy. Checks the signs and plumbing of the surrogate, GAE and the normalizer."""
    from wmimic.ppo import PPO, ActorCritic
    from wmimic.storage import gae

    torch.manual_seed(0)
    cfg = PPOConfig(hidden=(64, 64), init_std=0.5, lr=3e-3, desired_kl=0.0, num_epochs=5, num_minibatches=4)
    model = ActorCritic(4, 2, cfg)
    ppo = PPO(model, cfg, seed=0)
    w = torch.tensor([[1.0, -0.5, 0.0, 0.3], [0.0, 0.4, -1.0, 0.2]])

    def rollout():
        obs = torch.randn(512, 4)
        action, logp, value, mean = model.act(obs)
        reward = -((action - obs @ w.T) ** 2).sum(-1)
        return obs, action, logp, value, mean, reward

    first = float(rollout()[-1].mean())
    for _ in range(60):
        obs, action, logp, value, mean, reward = rollout()
        ones = torch.ones(1, 512)
        adv, ret = gae(reward[None], value[None], ones, 0 * ones, 0 * ones, torch.zeros(512), 0.95, 0.95)
        ppo.update({"obs": obs, "actions": action, "log_probs": logp, "advantages": adv[0], "returns": ret[0],
                    "means": mean, "std": model.log_std.detach().exp()})
        model.normalizer.update(obs)
    with torch.no_grad():
        obs = torch.randn(2048, 4)
        mean = model.distribution(obs).mean
        err = float(((mean - obs @ w.T) ** 2).sum(-1).mean())
    assert first < -1.0 and err < 0.1 * (-first), f"mean-action error {err:.3f}, untrained reward {first:.3f}"


def test_nan_check_names_the_world_of_rollout_buffers():
    from wmimic.train import _nan_check

    obs = torch.zeros(4, 5, 7)  # (step, world, feature)
    obs[2, 3, 6] = float("nan")
    with pytest.raises(TrainingError, match=r"iteration 9: non-finite obs, world 3 "):
        _nan_check(9, "obs", obs, world_axis=1)
    with pytest.raises(TrainingError, match=r"iteration 9: non-finite loss \(index"):
        _nan_check(9, "loss", torch.tensor(float("inf")))


def test_gaussian_kl_and_explained_variance_against_independent_formulas():
    from wmimic.ppo import explained_variance, gaussian_kl

    g = torch.Generator().manual_seed(3)
    m0, m1 = torch.randn(50, 6, generator=g), torch.randn(50, 6, generator=g)
    s0, s1 = torch.rand(6, generator=g) + 0.1, torch.rand(6, generator=g) + 0.1
    expected = torch.distributions.kl_divergence(torch.distributions.Normal(m0, s0.expand_as(m0)),
                                                 torch.distributions.Normal(m1, s1.expand_as(m1))).sum(-1)
    torch.testing.assert_close(gaussian_kl(m0, s0, m1, s1), expected)
    assert float(gaussian_kl(m0, s0, m0, s0).abs().max()) < 1e-6
    # hand values: returns (1, 2, 3, 4), values off by (0, 0, 0, 1): 1 - Var(0,0,0,1) / Var(1,2,3,4), population
    # variances 0.1875 and 1.25, so 0.85
    ret, val = torch.tensor([1.0, 2.0, 3.0, 4.0]), torch.tensor([1.0, 2.0, 3.0, 3.0])
    assert explained_variance(val, ret) == pytest.approx(0.85, abs=1e-6)
    assert explained_variance(ret, ret) == pytest.approx(1.0)


@pytest.mark.slow
def test_fall_rate_is_the_fraction_of_worlds_that_fell(tmp_path, monkeypatch):
    """Falls injected by hand: worlds 0 (twice) and 2 fall during the 4 steps of the iteration's rollout, so 2 of
    the 4 worlds fell (fall_rate 0.5), and every episode that finished was a fall (episode_fall_fraction 1)."""
    from wmimic import env as env_mod

    step = env_mod.ImitationEnv.step
    calls = {"n": 0}
    inject = {1: [0], 2: [2], 3: [0]}

    def falling(self, actions):
        obs, reward, done, info = step(self, actions)
        calls["n"] += 1
        fall = torch.zeros_like(done)
        fall[inject.get(calls["n"], [])] = True
        return obs, reward, fall, {**info, "fall": fall, "timeout": torch.zeros_like(done)}

    monkeypatch.setattr(env_mod.ImitationEnv, "step", falling)
    metrics = train(_cfg(tmp_path, 1), progress=False)
    assert metrics["fall_rate"] == 0.5
    assert metrics["episode_fall_fraction"] == 1.0
    for k in ("kl", "clip_fraction", "entropy", "action_std", "explained_variance", "lr"):
        assert np.isfinite(metrics[k]), k
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"fall_rate", "episode_fall_fraction", "kl", "clip_fraction", "entropy", "action_std"} <= set(header)


def test_policy_export_plays_like_its_checkpoint_and_cannot_resume(tmp_path):
    from wmimic.checkpoint import export_policy
    from wmimic.evaluation import load_policy

    train(_cfg(tmp_path / "run", 2), progress=False)
    res = export_policy(tmp_path / "run" / "last.pt", tmp_path / "policy.pt")
    assert res["iteration"] == 2 and res["bytes"] < (tmp_path / "run" / "last.pt").stat().st_size
    doc = load_checkpoint(tmp_path / "policy.pt")
    assert doc["kind"] == "policy" and not any(k.startswith("critic.") for k in doc["model"])
    with pytest.raises(TrainingError, match="a policy export .* cannot resume"):
        load_checkpoint(tmp_path / "policy.pt", resumable=True)
    _, env, full = load_policy(tmp_path / "run" / "last.pt", DEVICE)
    _, _, exported = load_policy(tmp_path / "policy.pt", DEVICE)
    obs = env.reset()
    torch.testing.assert_close(exported.act(obs, deterministic=True)[0], full.act(obs, deterministic=True)[0])
    a = evaluate(tmp_path / "run" / "last.pt", episodes=2, seconds=0.3)
    b = evaluate(tmp_path / "policy.pt", episodes=2, seconds=0.3)
    assert a["normalized_return"] == pytest.approx(b["normalized_return"], abs=1e-6)


@pytest.mark.skipif(__import__("warp").is_cuda_available(), reason="checks the fallback of a machine without CUDA")
def test_gpu_trained_policy_plays_on_a_machine_without_cuda(tmp_path, capsys):
    """A checkpoint whose run was on CUDA plays and evaluates here on the CPU, saying so, with MuJoCo C physics."""
    from wmimic.evaluation import load_policy

    train(_cfg(tmp_path / "run", 1), progress=False)
    ckpt = load_checkpoint(tmp_path / "run" / "last.pt")
    ckpt["config"]["device"] = "cuda"
    torch.save(ckpt, tmp_path / "gpu.pt")
    _, env, _ = load_policy(tmp_path / "gpu.pt", None)
    assert str(env.device) == "cpu" and env.physics == "mujoco"
    assert "trained on cuda; no CUDA device here, so it runs on the CPU" in capsys.readouterr().err
    assert evaluate(tmp_path / "gpu.pt", episodes=2, seconds=0.2)["episodes"] == 2


def test_adaptive_rate_follows_the_analytic_kl():
    """One minibatch step whose rollout means sit 0.1 from the policy's in each of 3 dimensions (std 0.5): the
    analytic KL is 3 * 0.1^2 / (2 * 0.5^2) = 0.06 by hand, while the stored log-probabilities equal the policy's,
    so the sampled estimate is 0. With a target of 0.01 the analytic KL (above twice the target) must divide the
    rate by 1.5; the sampled one would have multiplied it."""
    from wmimic.ppo import PPO, ActorCritic

    torch.manual_seed(0)
    cfg = PPOConfig(hidden=(8,), init_std=0.5, lr=1e-3, desired_kl=0.01, num_epochs=1, num_minibatches=1)
    model = ActorCritic(4, 3, cfg)
    obs = torch.randn(64, 4)
    with torch.no_grad():
        dist = model.distribution(obs)
        action = dist.sample()
        logp = dist.log_prob(action).sum(-1)
    batch = {"obs": obs, "actions": action, "log_probs": logp, "advantages": torch.randn(64),
             "returns": torch.zeros(64), "means": dist.mean + 0.1, "std": torch.full((3,), 0.5)}
    stats = PPO(model, cfg, seed=0).update(batch)
    assert stats["kl"] == pytest.approx(0.06, rel=1e-4) and abs(stats["approx_kl"]) < 1e-6
    assert stats["lr"] == pytest.approx(1e-3 / 1.5)


def test_evaluations_pick_best_without_changing_training(tmp_path):
    """A run that evaluates every iteration trains exactly as one that never does (the evaluation worlds draw
    nothing from training's generators); its best.pt is the iteration with the best eval_normalized_return in
    metrics.csv, and the evaluation's metrics are in the checkpoint."""
    import csv

    cfg = _cfg(tmp_path / "a", 3)
    train(dataclasses.replace(cfg, eval_every=1, eval_envs=3, eval_seconds=0.3), progress=False)
    train(dataclasses.replace(cfg, out=str(tmp_path / "b"), eval_every=0), progress=False)
    a, b = _params(tmp_path / "a" / "last.pt"), _params(tmp_path / "b" / "last.pt")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=f"parameter {k} differs with evaluations")
    assert not (tmp_path / "b" / "best.pt").exists(), "no evaluations, no best.pt"
    with open(tmp_path / "a" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    scores = [float(r["eval_normalized_return"]) for r in rows]
    best = load_checkpoint(tmp_path / "a" / "best.pt")
    assert best["iteration"] == 1 + int(np.argmax(scores))
    assert best["eval"]["normalized_return"] == pytest.approx(max(scores))
    assert all(0.0 <= float(r["eval_fall_rate"]) <= 1.0 for r in rows)


def test_normalized_return_is_the_return_over_the_most_an_episode_can_get(tmp_path):
    """The normalized return of an evaluation, recomputed by stepping a second environment with the same start
    times and the policy's mean actions: each world's summed reward until its episode ends, over the number of
    control steps the episode could last (a looping clip: seconds over the control step), averaged."""
    from wmimic.evaluation import load_policy, run_episodes, start_times

    train(_cfg(tmp_path / "run", 1), progress=False)
    _, env, model = load_policy(tmp_path / "run" / "last.pt", DEVICE, num_envs=3, time_limit=0.5)
    res = run_episodes(env, model)
    _, env2, _ = load_policy(tmp_path / "run" / "last.pt", DEVICE, num_envs=3, time_limit=0.5)
    t0 = start_times(env2)
    np.testing.assert_allclose(t0.cpu().numpy(), np.arange(3) * env2.motion.duration / 3, rtol=1e-6)
    obs = env2.reset(t0)
    total, over = np.zeros(3), np.zeros(3, dtype=bool)
    for _ in range(15):  # 0.5 s at 30 Hz
        obs, reward, done, _ = env2.step(model.act(obs, deterministic=True)[0])
        total += np.where(over, 0.0, reward.cpu().numpy())
        over |= done.cpu().numpy()
    assert res["normalized_return"] == pytest.approx(float(np.mean(total / 15)), abs=1e-6)
    assert 0.0 < res["normalized_return"] < 1.0


def test_episode_steps_of_a_clip_that_does_not_loop(tmp_path):
    """A 0.5 s clip that does not loop, at 30 Hz: 15 steps from its start, 3 from 0.4 s (hand values); the time
    limit caps them; evaluations start it at 0."""
    from test_env import _clip

    from wmimic.env import ImitationEnv
    from wmimic.evaluation import episode_steps, start_times

    env = ImitationEnv(EnvConfig(motion=_clip(tmp_path, loop="none", seconds=0.5), num_envs=3, time_limit=20.0),
                       device=DEVICE)
    assert episode_steps(env, torch.tensor([0.0, 0.4, 0.0])).tolist() == [15, 3, 15]
    assert start_times(env).tolist() == [0.0, 0.0, 0.0]
    env.cfg.time_limit = 0.2
    assert episode_steps(env, torch.tensor([0.0, 0.4, 0.0])).tolist() == [6, 3, 6]


def test_configuration_of_an_earlier_version_still_loads():
    """A version-1 configuration (DeepMimic's observation implied, allowed_contacts the feet) loads as today's
    with obs deepmimic and the character's fall set; one with another allowed set is refused, naming the field."""
    doc = TrainConfig().to_dict()
    env = {k: v for k, v in doc["env"].items() if k not in ("obs", "fall_contacts", "root_rot_fail")}
    old = {**doc, "env": {**env, "allowed_contacts": ["right_ankle", "left_ankle"]}}
    cfg = TrainConfig.from_dict(old)
    assert cfg.env.obs == "deepmimic" and cfg.env.fall_contacts is None
    with pytest.raises(ValueError, match="env.allowed_contacts"):
        TrainConfig.from_dict({**old, "env": {**old["env"], "allowed_contacts": ["right_wrist"]}})
    # the walk policy shipped until 2026-12-22, a version-1 file
    old_policy = pathlib.Path(__file__).parent / "data" / "walk_v1.pt"
    assert evaluate(old_policy, episodes=2, seconds=0.2)["obs"] == "deepmimic"


def test_eval_on_several_clips_writes_a_table(tmp_path, capsys):
    """wmimic eval --motion: the policy evaluated on each clip in turn (a folder, or names), a row per clip equal to
    evaluate() on that clip, their mean, as JSON and CSV; a folder without clips is refused."""
    import csv

    from wmimic.cli import main
    from wmimic.motion import motion_path

    folder = tmp_path / "clips"
    folder.mkdir()
    for name in ("humanoid3d_walk", "walk"):
        shutil.copy(motion_path(name), folder / f"{name}.npz")
    (folder / "notes.md").write_text("not a clip")
    out = tmp_path / "table.json"
    assert main(["eval", "--checkpoint", "walk", "--motion", str(folder), "--episodes", "2", "--seconds", "0.3",
                 "--device", DEVICE, "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "humanoid3d_walk.npz" in printed and "mean" in printed
    table = json.loads(out.read_text())
    assert [r["clip"] for r in table["rows"]] == ["humanoid3d_walk.npz", "walk.npz"]
    single = evaluate("walk", episodes=2, seconds=0.3, device=DEVICE, motion=str(folder / "walk.npz"))
    assert table["rows"][1]["normalized_return"] == pytest.approx(single["normalized_return"], abs=1e-12)
    assert table["mean"]["normalized_return"] == pytest.approx(
        (table["rows"][0]["normalized_return"] + single["normalized_return"]) / 2)
    rows = list(csv.DictReader(open(out.with_suffix(".csv"))))
    assert [r["clip"] for r in rows] == ["humanoid3d_walk.npz", "walk.npz", "mean"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["eval", "--checkpoint", "walk", "--motion", str(empty)]) == 2
    assert "no clips (.npz, .txt, .json) in the folder" in capsys.readouterr().err

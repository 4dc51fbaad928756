"""The imitation reward and pose metrics against independent numpy computations on MuJoCo's kinematics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import setup

import wmimic

RTOL = 2e-4
"""float32 error terms against float64 numpy."""


def _qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _angle(q0, q1):
    d = _qmul(q0 * [1, -1, -1, -1], q1)
    return 2 * np.arctan2(np.linalg.norm(d[1:]), abs(d[0]))


def _yaw_inv(mat):
    h = np.arctan2(mat[1, 0], mat[0, 0])
    c, s = np.cos(-h), np.sin(-h)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def numpy_errors(mjm, sim, ref, preset):
    """Errors of the two MuJoCo states, written from the formulas of the issue, after mj_forward."""
    user = mjm.body_user[:, :5]
    wsum = user[1:, 2].sum()
    pose = vel = root = 0.0
    for j in range(mjm.njnt):
        b = mjm.jnt_bodyid[j]
        w = user[b, 2] / wsum if preset == "deepmimic" else 1.0
        qa, da = mjm.jnt_qposadr[j], mjm.jnt_dofadr[j]
        t = mjm.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_FREE:
            q0, q1 = sim.qpos[qa + 3 : qa + 7], ref.qpos[qa + 3 : qa + 7]
            ang = _angle(q0, q1)
            w0 = sim.xmat[b].reshape(3, 3) @ sim.qvel[da + 3 : da + 6]
            w1 = ref.xmat[b].reshape(3, 3) @ ref.qvel[da + 3 : da + 6]
            pose += w * ang**2
            vel += w * np.sum((w0 - w1) ** 2)
            root = (np.sum((sim.qpos[qa : qa + 3] - ref.qpos[qa : qa + 3]) ** 2) + 0.1 * ang**2
                    + 0.01 * np.sum((sim.qvel[da : da + 3] - ref.qvel[da : da + 3]) ** 2)
                    + 0.001 * np.sum((w0 - w1) ** 2))
        elif t == mujoco.mjtJoint.mjJNT_BALL:
            pose += w * _angle(sim.qpos[qa : qa + 4], ref.qpos[qa : qa + 4]) ** 2
            vel += w * np.sum((sim.qvel[da : da + 3] - ref.qvel[da : da + 3]) ** 2)
        else:
            pose += w * (sim.qpos[qa] - ref.qpos[qa]) ** 2
            vel += w * (sim.qvel[da] - ref.qvel[da]) ** 2
    end = 0.0
    for b in np.flatnonzero(user[:, 3] > 0.5):
        if preset == "deepmimic":
            rel = []
            for x in (sim, ref):
                r = _yaw_inv(x.xmat[1].reshape(3, 3)) @ (x.xpos[b] - x.xpos[1])
                rel.append(np.array([r[0], r[1], x.xpos[b, 2]]))
            end += np.sum((rel[0] - rel[1]) ** 2)
        else:
            end += np.sum((sim.xpos[b] - ref.xpos[b]) ** 2)
    if preset == "deepmimic":
        com = 0.1 * np.sum((sim.subtree_linvel[1] - ref.subtree_linvel[1]) ** 2)
        terms = {"pose": np.exp(-2 * pose), "vel": np.exp(-0.1 * vel), "end_eff": np.exp(-10 * end),
                 "root": np.exp(-5 * root), "com": np.exp(-10 * com)}
        total = (0.5 * terms["pose"] + 0.05 * terms["vel"] + 0.15 * terms["end_eff"] + 0.2 * terms["root"]
                 + 0.1 * terms["com"])
    else:
        com = np.sum((sim.subtree_com[1] - ref.subtree_com[1]) ** 2)
        terms = {"pose": np.exp(-2 * pose), "vel": np.exp(-0.1 * vel), "end_eff": np.exp(-40 * end),
                 "com": np.exp(-10 * com)}
        total = 0.65 * terms["pose"] + 0.1 * terms["vel"] + 0.15 * terms["end_eff"] + 0.1 * terms["com"]
    errs = {"pose_err": pose, "vel_err": vel, "end_eff_err": end, "com_err": com}
    if preset == "deepmimic":
        errs["root_err"] = root
    return errs, terms, total


def _pair(nworld=4, seed=0, noise=0.15):
    mjm, sims, m, d = setup("humanoid", nworld, seed=seed, vel_scale=0.5)
    rng = np.random.default_rng(seed + 100)
    refs = []
    for s in sims:
        r = mujoco.MjData(mjm)
        r.qpos[:] = s.qpos + noise * rng.normal(size=mjm.nq)
        r.qvel[:] = s.qvel + noise * rng.normal(size=mjm.nv)
        mujoco.mj_normalizeQuat(mjm, r.qpos)
        refs.append(r)
    d_ref = wmimic.make_data(m, nworld)
    d_ref.qpos.assign(np.stack([r.qpos for r in refs]))
    d_ref.qvel.assign(np.stack([r.qvel for r in refs]))
    for x in sims + refs:
        mujoco.mj_forward(mjm, x)
        mujoco.mj_subtreeVel(mjm, x)
    return mjm, sims, refs, m, d, d_ref


def test_identical_states_give_one():
    _, _, m, d = setup("humanoid", 5, seed=2)
    wmimic.kinematics(m, d)
    for preset in ("deepmimic", "paper"):
        r = wmimic.imitation_reward(m, d, d, preset=preset)
        np.testing.assert_allclose(r["total"].numpy(), 1.0, atol=1e-6)
        for k in ("pose_err", "vel_err", "end_eff_err", "com_err"):
            np.testing.assert_allclose(r[k].numpy(), 0.0, atol=1e-6)


@pytest.mark.parametrize("preset", ["deepmimic", "paper"])
def test_terms_match_numpy(preset):
    mjm, sims, refs, m, d, d_ref = _pair()
    wmimic.kinematics(m, d)
    wmimic.kinematics(m, d_ref)
    r = {k: v.numpy() for k, v in wmimic.imitation_reward(m, d, d_ref, preset=preset).items()}
    for w, (s, ref) in enumerate(zip(sims, refs)):
        errs, terms, total = numpy_errors(mjm, s, ref, preset)
        for k, v in errs.items():
            assert r[k][w] == pytest.approx(v, rel=RTOL, abs=1e-6), (k, w)
        for k, v in terms.items():
            assert r[k][w] == pytest.approx(v, rel=RTOL, abs=1e-6), (k, w)
        assert r["total"][w] == pytest.approx(total, rel=RTOL), w
        assert 0.0 < r["total"][w] < 1.0


def test_unknown_preset():
    _, _, m, d = setup("humanoid", 1)
    with pytest.raises(ValueError, match="unknown reward preset 'nope'"):
        wmimic.imitation_reward(m, d, d, preset="nope")


@pytest.mark.parametrize("preset", ["deepmimic", "paper"])
def test_gradient_matches_finite_differences(preset):
    mjm, sims, refs, m, d, d_ref = _pair(nworld=2, seed=5, noise=0.1)
    d = wmimic.make_data(m, 2, requires_grad=True)
    d.qpos.assign(np.stack([s.qpos for s in sims]))
    d.qvel.assign(np.stack([s.qvel for s in sims]))
    wmimic.kinematics(m, d_ref)
    out = wmimic.reward_buffers(m, 2, requires_grad=True)
    tape = wp.Tape()
    with tape:
        wmimic.kinematics(m, d)
        wmimic.imitation_reward(m, d, d_ref, preset=preset, out=out)
    tape.backward(grads={out["total"]: wp.ones(2, dtype=float, device=m.device)})
    gq, gv = d.qpos.grad.numpy(), d.qvel.grad.numpy()
    q0, v0 = d.qpos.numpy().copy(), d.qvel.numpy().copy()

    def total(q, v):
        d.qpos.assign(q)
        d.qvel.assign(v)
        wmimic.kinematics(m, d)
        return wmimic.imitation_reward(m, d, d_ref, preset=preset)["total"].numpy().astype(np.float64)

    eps = 2e-3
    for arr, grad, n in ((q0, gq, m.nq), (v0, gv, m.nv)):
        fd = np.zeros_like(grad)
        for i in range(n):
            hi, lo = arr.copy(), arr.copy()
            hi[:, i] += eps
            lo[:, i] -= eps
            args_hi = (hi, v0) if arr is q0 else (q0, hi)
            args_lo = (lo, v0) if arr is q0 else (q0, lo)
            fd[:, i] = (total(*args_hi) - total(*args_lo)) / (2 * eps)
        scale = np.abs(fd).max()
        assert scale > 1e-3
        np.testing.assert_allclose(grad, fd, atol=0.02 * scale)


def test_pose_metrics_match_numpy():
    mjm, sims, refs, m, d, d_ref = _pair(nworld=3, seed=7)
    wmimic.kinematics(m, d)
    wmimic.kinematics(m, d_ref)
    res = wmimic.pose_metrics(m, d, d_ref)
    ee = np.flatnonzero(mjm.body_user[:, 3] > 0.5)
    for w, (s, r) in enumerate(zip(sims, refs)):
        dist = np.linalg.norm(s.xpos[1:] - r.xpos[1:], axis=1)
        local = np.linalg.norm((s.xpos[1:] - s.xpos[1]) - (r.xpos[1:] - r.xpos[1]), axis=1)
        assert res["body_pos_err"][w] == pytest.approx(dist.mean(), rel=1e-4)
        assert res["body_pos_err_local"][w] == pytest.approx(local.mean(), rel=1e-4)
        assert res["end_eff_err"][w] == pytest.approx(np.linalg.norm(s.xpos[ee] - r.xpos[ee], axis=1).mean(), rel=1e-4)
        assert res["end_eff_err_local"][w] == pytest.approx(local[ee - 1].mean(), rel=1e-4)
        yaw = [np.arctan2(x.xmat[1].reshape(3, 3)[1, 0], x.xmat[1].reshape(3, 3)[0, 0]) for x in (s, r)]
        unyaw = [np.array([[np.cos(a), np.sin(a), 0], [-np.sin(a), np.cos(a), 0], [0, 0, 1]]) for a in yaw]
        rel = [(x.xpos[1:] - x.xpos[1]) @ u.T for x, u in zip((s, r), unyaw)]
        assert res["body_pos_err_heading"][w] == pytest.approx(np.linalg.norm(rel[0] - rel[1], axis=1).mean(), rel=1e-4)
        assert res["com_err"][w] == pytest.approx(np.linalg.norm(s.subtree_com[1] - r.subtree_com[1]), rel=1e-4)
        assert res["root_pos_err"][w] == pytest.approx(np.linalg.norm(s.xpos[1] - r.xpos[1]), rel=1e-4, abs=1e-6)
        assert res["root_height_err"][w] == pytest.approx(abs(s.xpos[1, 2] - r.xpos[1, 2]), rel=1e-4, abs=1e-6)
        h = [np.arctan2(x.xmat[1].reshape(3, 3)[1, 0], x.xmat[1].reshape(3, 3)[0, 0]) for x in (s, r)]
        assert res["heading_err"][w] == pytest.approx(abs(np.angle(np.exp(1j * (h[0] - h[1])))), abs=1e-5)
        for j in range(mjm.njnt):
            qa = mjm.jnt_qposadr[j]
            t = mjm.jnt_type[j]
            if t == mujoco.mjtJoint.mjJNT_HINGE:
                want = abs(s.qpos[qa] - r.qpos[qa])
            else:
                a = qa + 3 if t == mujoco.mjtJoint.mjJNT_FREE else qa
                want = _angle(s.qpos[a : a + 4], r.qpos[a : a + 4])
            assert res["joint_rot_err"][w, j] == pytest.approx(want, abs=2e-4), (w, j)

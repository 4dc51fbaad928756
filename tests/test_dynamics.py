"""forward and step without contacts or joint limits against MuJoCo's mj_forward and mj_step with both disabled."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, MODELS, poison, setup

import wmimic

QM_RTOL = 1e-5
"""qM, relative to its largest entry."""
FRC_RTOL = 1e-4
"""qfrc_bias, qfrc_passive, qfrc_actuator and qacc, relative to MuJoCo's vector norm + 1."""
TRAJ_ATOL = 1e-3
"""qpos after 50 steps."""

NOCONSTRAINT = mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT


def _pair(name, nworld=4, seed=0, vel_scale=0.3, ctrl_scale=0.2):
    mjm, mjds, _, _ = setup(name, nworld, seed=seed, vel_scale=vel_scale)
    mjm.opt.disableflags |= NOCONSTRAINT
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, nworld)
    rng = np.random.default_rng(seed + 1)
    ctrl = rng.uniform(-1, 1, size=(nworld, mjm.nu)) * ctrl_scale * np.abs(mjm.actuator_ctrlrange[:, 1])
    xfrc = rng.normal(size=(nworld, mjm.nbody, 6)) * 0.2 * mjm.body_mass[None, :, None]
    xfrc[:, 0] = 0
    qfrc = rng.normal(size=(nworld, mjm.nv)) * 0.1
    for i, x in enumerate(mjds):
        x.ctrl[:] = ctrl[i]
        x.xfrc_applied[:] = xfrc[i]
        x.qfrc_applied[:] = qfrc[i]
    d.qpos.assign(np.stack([x.qpos for x in mjds]))
    d.qvel.assign(np.stack([x.qvel for x in mjds]))
    d.ctrl.assign(ctrl)
    d.xfrc_applied.assign(xfrc)
    d.qfrc_applied.assign(qfrc)
    return mjm, mjds, m, d


def _rel(ours, ref):
    return float(np.max(np.linalg.norm(ours - ref, axis=-1) / (np.linalg.norm(ref, axis=-1) + 1.0)))


@pytest.mark.parametrize("name", list(MODELS))
def test_forward_matches_mujoco(name):
    mjm, mjds, m, d = _pair(name)
    poison(d.qM, d.qfrc_bias, d.qfrc_passive, d.qfrc_actuator, d.qacc)
    wmimic.forward(m, d)
    for x in mjds:
        mujoco.mj_forward(mjm, x)
    full = np.zeros((len(mjds), mjm.nv, mjm.nv))
    for i, x in enumerate(mjds):
        mujoco.mj_fullM(mjm, x, full[i])
    assert np.abs(d.qM.numpy() - full).max() <= QM_RTOL * np.abs(full).max(), "qM"
    for f in ("qfrc_bias", "qfrc_passive", "qfrc_actuator", "qacc"):
        err = _rel(getattr(d, f).numpy(), np.stack([getattr(x, f) for x in mjds]))
        assert err < FRC_RTOL, f"{name}.{f}: relative error {err:.2e}"
    if mjm.nu:
        np.testing.assert_allclose(d.actuator_force.numpy(), np.stack([x.actuator_force for x in mjds]), atol=1e-4)


@pytest.mark.parametrize("name", list(MODELS))
def test_50_step_trajectory(name):
    mjm, mjds, m, d = _pair(name, nworld=3, seed=4, ctrl_scale=0.02)
    for _ in range(50):
        wmimic.step(m, d)
        for x in mjds:
            mujoco.mj_step(mjm, x)
    ref = np.stack([x.qpos for x in mjds])
    assert all(x.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0 for x in mjds), "MuJoCo itself diverged"
    err = np.abs(d.qpos.numpy() - ref).max()
    assert err < TRAJ_ATOL, f"{name}: qpos error {err:.2e} after 50 steps"
    np.testing.assert_allclose(d.time.numpy(), 50 * mjm.opt.timestep, rtol=1e-5)
    for j in range(mjm.njnt):
        if mjm.jnt_type[j] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            a = mjm.jnt_qposadr[j] + (3 if mjm.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 0)
            np.testing.assert_allclose(np.linalg.norm(d.qpos.numpy()[:, a : a + 4], axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("actuator,message", [
    ('<general name="a" joint="j" dyntype="filter"/>', "actuator 'a': activation dynamics"),
    ('<motor name="a" tendon="t"/>', "actuator 'a': transmission type 3 is not supported"),
    ('<motor name="a" site="s"/>', "actuator 'a': transmission type 4 is not supported"),
    ('<general name="a" joint="j" gaintype="affine" gainprm="1 2 3"/>', "actuator 'a': only a fixed gain"),
    ('<general name="a" joint="j" biastype="muscle" lengthrange="-1 1" '
     'biasprm="0.75 1.05 -1 200 0.5 1.6 1.5 1.3 1.2"/>',
     "actuator 'a': only no bias or an affine bias"),
    ('<motor name="a" joint="root"/>', "actuator 'a': actuators on free joints are not supported"),
])
def test_unsupported_actuator_is_named(actuator, message):
    xml = f"""<mujoco><worldbody><body><freejoint name="root"/><geom size="0.1"/><site name="s"/>
      <body><joint name="j" axis="1 0 0"/><geom size="0.1"/></body></body></worldbody>
      <tendon><fixed name="t"><joint joint="j" coef="1"/></fixed></tendon>
      <actuator>{actuator}</actuator></mujoco>"""
    with pytest.raises(ValueError, match=message):
        wmimic.put_model(mujoco.MjModel.from_xml_string(xml), device="cpu")


GRAD_RTOL = 2e-3
"""Tape gradients of one step against finite differences, relative to the gradient's norm. A missing or wrong term
gives errors of order 1; float32 leaves up to about 6e-4 on the humanoid's qpos gradient, where the mass matrix's
condition number (about 5e4) meets cancellation between large terms (checked on its pieces: d qM / d qpos and
d qfrc_bias / d qpos each agree to 4e-7 under random weights)."""


def _mujoco_step_vjp(mjm, qpos, qvel, ctrl, wq, wv, eps=1e-6):
    """Central finite differences of ``wq . qpos' + wv . qvel'`` after one float64 mj_step, in qpos, qvel, ctrl."""
    x = mujoco.MjData(mjm)

    def f(q, v, u):
        x.qpos[:], x.qvel[:], x.ctrl[:], x.time = q, v, u, 0.0
        mujoco.mj_step(mjm, x)
        return wq @ x.qpos + wv @ x.qvel

    grads = []
    for k, base in enumerate((qpos, qvel, ctrl)):
        g = np.zeros(base.size)
        for i in range(base.size):
            args = [qpos, qvel, ctrl]
            plus, minus = base.copy(), base.copy()
            plus[i] += eps
            minus[i] -= eps
            args[k] = plus
            fp = f(*args)
            args[k] = minus
            g[i] = (fp - f(*args)) / (2 * eps)
        grads.append(g)
    return grads


@pytest.mark.parametrize("name", list(MODELS))
def test_step_gradient_matches_finite_differences(name):
    """d(next qpos, qvel)/d(qpos, qvel, ctrl) from a wp.Tape through wmimic.step, against central differences of
    MuJoCo's float64 mj_step (which wmimic.step equals to 1e-4; float32 differences of wmimic's own step are
    dominated by rounding)."""
    mjm, mjds, _, _ = setup(name, 1, seed=3, vel_scale=0.3)
    mjm.opt.disableflags |= NOCONSTRAINT
    rng = np.random.default_rng(5)
    qpos, qvel = mjds[0].qpos.copy(), mjds[0].qvel.copy()
    ctrl = rng.uniform(-1, 1, size=mjm.nu) * 0.05 * np.abs(mjm.actuator_ctrlrange[:, 1])
    wq, wv = rng.normal(size=mjm.nq), rng.normal(size=mjm.nv)
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, 1, requires_grad=True)
    out = wmimic.make_data(m, 1, requires_grad=True)
    d.qpos.assign(qpos[None])
    d.qvel.assign(qvel[None])
    d.ctrl.assign(ctrl[None])
    tape = wp.Tape()
    with tape:
        wmimic.step(m, d, out)
    tape.backward(grads={out.qpos: wp.array(wq[None], dtype=float, device=m.device),
                         out.qvel: wp.array(wv[None], dtype=float, device=m.device)})
    ref = _mujoco_step_vjp(mjm, qpos, qvel, ctrl, wq, wv)
    for field, g, r in zip(("qpos", "qvel", "ctrl"), (d.qpos.grad, d.qvel.grad, d.ctrl.grad), ref):
        if r.size == 0:
            continue
        g = g.numpy()[0]
        err = np.linalg.norm(g - r) / np.linalg.norm(r)
        assert err < GRAD_RTOL, f"{name}: d/d{field} relative error {err:.2e} (worst index {np.argmax(np.abs(g - r))})"


def test_a_tape_through_stages_without_an_adjoint_is_refused():
    """A wp.Tape through the constraint solve (the humanoid with its contacts and limits) or the implicitfast
    integrator raises, naming the stage, instead of recording wrong gradients; outside a tape the step runs."""
    mjm = wmimic.load_mjcf(wmimic.character_file(""))
    m = wmimic.put_model(mjm, device=DEVICE)
    d, out = wmimic.make_data(m, 1, requires_grad=True), wmimic.make_data(m, 1, requires_grad=True)
    with pytest.raises(NotImplementedError, match=r"wmimic.fwd_constraint .* has no adjoint yet"):
        with wp.Tape():
            wmimic.step(m, d, out)
    wmimic.step(m, d, out)
    mjm.opt.disableflags |= NOCONSTRAINT
    mjm.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    m = wmimic.put_model(mjm, device=DEVICE)
    d, out = wmimic.make_data(m, 1, requires_grad=True), wmimic.make_data(m, 1, requires_grad=True)
    with pytest.raises(NotImplementedError, match="implicitfast integrator has no adjoint yet"):
        with wp.Tape():
            wmimic.step(m, d, out)

"""The control step as a CUDA graph: capturing it needs no allocation or host synchronization, and replaying the
graph gives what the same launches give uncaptured. Runs where Warp sees a CUDA device."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import warp as wp
from conftest import MODELS, random_qpos

import wmimic

pytestmark = pytest.mark.skipif(not wp.is_cuda_available(), reason="needs a CUDA device (Warp sees none)")


@pytest.mark.parametrize("contacts", [False, True])
def test_captured_control_step_equals_uncaptured(contacts):
    """Without constraints, and with contacts and limits (the solver loop a conditional graph node)."""
    mjm = mujoco.MjModel.from_xml_path(MODELS["humanoid"])
    rng = np.random.default_rng(0)
    if contacts:
        qpos = np.tile(mjm.qpos0, (64, 1))
        qpos[:, 2] += rng.uniform(-0.01, 0.05, size=64)
    else:
        mjm.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
        qpos = np.stack([random_qpos(mjm, rng, 0.5) for _ in range(64)])
    m = wmimic.put_model(mjm, device="cuda")
    action = wp.array(rng.normal(size=(64, m.nact)) * 0.3, dtype=float, device="cuda")
    ds = []
    for _ in range(2):
        d = wmimic.make_data(m, 64)
        d.qpos.assign(qpos)
        ds.append(d)
    wmimic.control_step(m, ds[0], action, 20)  # loads the modules before capture
    ds[0].qpos.assign(qpos)
    ds[0].qvel.zero_()
    ds[0].time.zero_()
    ds[0].qacc_warmstart.zero_()
    with wp.ScopedCapture(device="cuda") as capture:
        wmimic.control_step(m, ds[0], action, 20)
    for _ in range(3):
        wp.capture_launch(capture.graph)
        wmimic.control_step(m, ds[1], action, 20)
    np.testing.assert_allclose(ds[0].qpos.numpy(), ds[1].qpos.numpy(), atol=1e-4 if contacts else 1e-5)
    if contacts:
        assert ds[0].ncon.numpy().sum() > 0
    np.testing.assert_allclose(ds[0].time.numpy(), 60 * mjm.opt.timestep, rtol=1e-5)

"""Shared fixtures and helpers: models, random states and named comparisons against MuJoCo."""

from __future__ import annotations

import os
import pathlib

import mujoco
import numpy as np
import pytest
import warp as wp

import wmimic

TESTS = pathlib.Path(__file__).parent
SHARED = TESTS.parent.parent / "shared"
DEEPMIMIC = SHARED / "deepmimic"

MODELS = {
    "humanoid": wmimic.character_path("humanoid"),
    "hinge_humanoid": str(TESTS / "models" / "hinge_humanoid.xml"),
    "chain": str(TESTS / "models" / "chain.xml"),
    "floating": str(TESTS / "models" / "floating.xml"),
}

DEVICE = os.environ.get("WMIMIC_TEST_DEVICE", "cpu")
"""Warp device the tests run on; set WMIMIC_TEST_DEVICE=cuda on a GPU machine."""

PRECOMPILE_CACHE = os.environ.get("WMIMIC_PRECOMPILE_CACHE")
"""A kernel cache folder (as WARP_CACHE_PATH names one): the run records every launch of the tests and, at its end,
compiles each module variant to CUDA cubins there (compute capability WMIMIC_PRECOMPILE_ARCH, default 90), so that
the suite on a GPU machine given that cache compiles nothing (wmimic.precompile)."""

if PRECOMPILE_CACHE:
    from wmimic.precompile import compile_variants, recorded_launches

    _recording = recorded_launches()
    _variants = _recording.__enter__()

    def pytest_sessionfinish(session, exitstatus):
        _recording.__exit__(None, None, None)
        arch = int(os.environ.get("WMIMIC_PRECOMPILE_ARCH", "90"))
        done = compile_variants(_variants, arch, pathlib.Path(PRECOMPILE_CACHE) / wp.config.version)
        compiled = sum(1 for _, _, sec in done if sec > 0)
        print(f"\nprecompile: {len(done)} module variants for sm_{arch} in {PRECOMPILE_CACHE} ({compiled} compiled)")

needs_deepmimic = pytest.mark.skipif(
    not (DEEPMIMIC / "motions").is_dir(),
    reason=f"DeepMimic reference data not found at {DEEPMIMIC} (the ../shared folder beside the checkout)",
)


def random_qpos(mjm: mujoco.MjModel, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    """A random configuration: joint angles and offsets of order ``scale``, random unit quaternions."""
    qpos = mjm.qpos0.copy()
    for j in range(mjm.njnt):
        adr = mjm.jnt_qposadr[j]
        t = mjm.jnt_type[j]
        if t == mujoco.mjtJoint.mjJNT_FREE:
            qpos[adr : adr + 3] = rng.normal(size=3) * 0.5 + np.array([0, 0, 1.0])
            q = rng.normal(size=4)
            qpos[adr + 3 : adr + 7] = q / np.linalg.norm(q)
        elif t == mujoco.mjtJoint.mjJNT_BALL:
            v = rng.normal(size=3) * 0.5 * scale
            q = np.zeros(4)
            mujoco.mju_axisAngle2Quat(q, v / np.linalg.norm(v), np.linalg.norm(v))
            qpos[adr : adr + 4] = q
        else:
            qpos[adr] += rng.normal() * 0.5 * scale
    return qpos


def setup(name: str, nworld: int = 4, seed: int = 0, requires_grad: bool = False, vel_scale: float = 1.0):
    """``(mjm, mjds, m, d)`` for a named model: ``nworld`` MuJoCo datas with random states and the wmimic Data
    holding the same states."""
    mjm = mujoco.MjModel.from_xml_path(MODELS[name])
    rng = np.random.default_rng(seed)
    mjds = []
    for _ in range(nworld):
        mjd = mujoco.MjData(mjm)
        mjd.qpos[:] = random_qpos(mjm, rng)
        mjd.qvel[:] = rng.normal(size=mjm.nv) * vel_scale
        mjds.append(mjd)
    m = wmimic.put_model(mjm, device=DEVICE)
    d = wmimic.make_data(m, nworld, requires_grad=requires_grad)
    d.qpos.assign(np.stack([x.qpos for x in mjds]))
    d.qvel.assign(np.stack([x.qvel for x in mjds]))
    return mjm, mjds, m, d


def mujoco_kinematics(mjm: mujoco.MjModel, qpos: np.ndarray):
    """MuJoCo's mj_kinematics of each configuration in ``qpos`` (T, nq): body positions (T, nbody, 3), quaternions
    (w, x, y, z) (T, nbody, 4) and rotation matrices (T, nbody, 3, 3)."""
    mjd = mujoco.MjData(mjm)
    pos, quat, mat = [], [], []
    for q in qpos:
        mjd.qpos[:] = q
        mujoco.mj_kinematics(mjm, mjd)
        pos.append(mjd.xpos.copy())
        quat.append(mjd.xquat.copy())
        mat.append(mjd.xmat.reshape(-1, 3, 3).copy())
    return np.stack(pos), np.stack(quat), np.stack(mat)


def poison(*arrays: wp.array):
    """Fills outputs with NaN before a stage runs, so that an element it fails to write shows up."""
    for a in arrays:
        a.fill_(float("nan"))


def assert_close(actual, expected, name: str, atol: float = 0.0, rtol: float = 0.0):
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape, f"{name}: shape {actual.shape} != {expected.shape}"
    err = np.abs(actual - expected)
    bound = atol + rtol * np.abs(expected)
    worst = np.unravel_index(np.argmax(err - bound), err.shape) if err.size else ()
    assert np.all(err <= bound), (
        f"{name}: max error {err.max():.3e} at {worst}: got {actual[worst]:.6g}, expected {expected[worst]:.6g}"
    )


def train_with_a_break(cfg, tmp_path, iterations: int = 3) -> tuple[dict, dict]:
    """Trains ``cfg(out, n)`` (a TrainConfig for run folder ``out`` and ``n`` iterations) for ``iterations`` in
    ``tmp_path / "a"``, and to ``iterations - 1`` then resumed to ``iterations`` in ``tmp_path / "b"``; asserts the
    two policies' parameters equal bit for bit and returns both runs' last checkpoints (a, b)."""
    import torch

    from wmimic.checkpoint import load_checkpoint
    from wmimic.train import train

    train(cfg(tmp_path / "a", iterations), progress=False)
    train(cfg(tmp_path / "b", iterations - 1), progress=False)
    train(cfg(tmp_path / "b", iterations), resume=True, progress=False)
    a, b = (load_checkpoint(tmp_path / r / "last.pt") for r in "ab")
    for k in a["model"]:
        torch.testing.assert_close(a["model"][k], b["model"][k], rtol=0, atol=0, msg=f"parameter {k} after resume")
    return a, b


def reference_pd_ctrl(mjm: mujoco.MjModel, qpos: np.ndarray, action: np.ndarray) -> np.ndarray:
    """DeepMimic's PD control computed from MuJoCo's own model fields, independently of wmimic's layout: the
    action holds a rotation vector per ball joint and a target per hinge or slide, joints in order, free joints
    skipped. A motor (gain 1, no bias, unit gear along one dof) gets ``kp (target - q)`` with the body's kp
    (``body_user[:, 0]``), the ball joint's error as MuJoCo's mju_subQuat, clamped to its ctrlrange; a position
    actuator gets the target itself. Returns ctrl (nu,)."""
    ctrl = np.zeros(mjm.nu)
    adr = 0
    for j in range(mjm.njnt):
        jtype = mjm.jnt_type[j]
        if jtype == mujoco.mjtJoint.mjJNT_FREE:
            continue
        qadr = mjm.jnt_qposadr[j]
        n = 3 if jtype == mujoco.mjtJoint.mjJNT_BALL else 1
        if n == 3:
            q = qpos[qadr:qadr + 4] / np.linalg.norm(qpos[qadr:qadr + 4])
            rotvec = np.asarray(action[adr:adr + 3], dtype=np.float64)
            angle = np.linalg.norm(rotvec)
            target, err = np.zeros(4), np.zeros(3)
            mujoco.mju_axisAngle2Quat(target, rotvec / angle if angle > 0 else np.array([1.0, 0, 0]), angle)
            mujoco.mju_subQuat(err, target, q)
        else:
            err = np.array([action[adr] - qpos[qadr]])
        kp = mjm.body_user[mjm.jnt_bodyid[j], 0] if mjm.nuser_body >= 5 else 0.0
        for a in np.flatnonzero(mjm.actuator_trnid[:, 0] == j):
            gear = mjm.actuator_gear[a, :n]
            k = int(np.argmax(np.abs(gear)))
            if mjm.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE:
                ctrl[a] = action[adr + k]
            else:
                lo, hi = mjm.actuator_ctrlrange[a]
                ctrl[a] = np.clip(kp * err[k], lo, hi)
        adr += n
    return ctrl

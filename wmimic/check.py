"""``wmimic check``: what wmimic makes of a character's MJCF, and whether it steps as MuJoCo does.

The report lists what ``put_model`` built (collision pairs by geom types and their contact slots, constraint rows
by kind, the PD layout and the imitation parts read from the character) and then steps a batch of worlds beside
``mujoco.mj_step`` from the same states: the character at ``qpos0`` with small random velocities and random fixed
controls, falling and landing. MuJoCo's own sensitivity is measured alongside (the same batch in MuJoCo from
velocities changed by one part in a million), because a falling body's contacts amplify any difference: a wmimic
difference of the size of MuJoCo's own is as close as two simulators can be.
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np

from wmimic.character import character_file
from wmimic.constraint import EFC_TYPE_NAMES
from wmimic.io import put_model
from wmimic.mjcf import element_name, geom_type_name, load_mjcf, model_name


def _names(mjm: mujoco.MjModel, ids) -> list[str]:
    return [element_name(mjm, mujoco.mjtObj.mjOBJ_BODY, b) for b in ids]


def describe(mjm: mujoco.MjModel, m) -> dict:
    """Returns what ``put_model`` built from ``mjm``: sizes, contact slots by geom-type pair, constraint rows by
    kind, and the imitation parts (PD targets and what drives them, why PD control cannot drive the model if it
    cannot, the fall set)."""
    host = m.host
    pairs = collections.Counter()
    for g1, g2 in zip(host["con_geom1"], host["con_geom2"]):
        kind = " - ".join(geom_type_name(mjm.geom_type[g]) for g in (g1, g2))
        pairs[kind] += 1
    rows = collections.Counter(EFC_TYPE_NAMES[int(k)] for k in host["efc_type"])
    drives = collections.Counter()
    for a, servo in zip(host["dof_motor"], host["dof_servo"]):
        if a >= 0:
            drives["position actuator" if servo else "motor"] += 1
    fall = np.flatnonzero(np.asarray(m.body_fallcontact.numpy()))
    return {
        "model": model_name(mjm),
        "nq": mjm.nq, "nv": mjm.nv, "nbody": mjm.nbody, "nu": mjm.nu,
        "timestep": float(mjm.opt.timestep),
        "integrator": mujoco.mjtIntegrator(mjm.opt.integrator).name[6:].lower(),
        "contact_slots": dict(pairs),
        "nconmax": m.nconmax,
        "constraint_rows": dict(rows),
        "pd_targets": m.nact,
        "pd_drives": dict(drives),
        "pd_missing": m.pd_missing,
        "fall_bodies": _names(mjm, fall),
    }


def random_controls(mjm: mujoco.MjModel, worlds: int, rng: np.random.Generator) -> np.ndarray:
    """Returns a fixed control (worlds, nu) per world and actuator, uniform over the middle 20% of its ctrlrange (0
    where the actuator has no control limits): motors push, position actuators hold targets off zero, so that the
    actuators, their gears and force limits take part in the comparison."""
    lo, hi = np.asarray(mjm.actuator_ctrlrange).reshape(mjm.nu, 2).T
    mid, half = 0.5 * (lo + hi), 0.1 * (hi - lo)
    limited = np.asarray(mjm.actuator_ctrllimited, dtype=bool).reshape(mjm.nu)
    u = mid + half * rng.uniform(-1.0, 1.0, size=(worlds, mjm.nu))
    return np.where(limited, u, 0.0).astype(np.float32).astype(np.float64)  # the same numbers in both simulators


def compare(mjm: mujoco.MjModel, m, worlds: int = 8, steps: int = 500, seed: int = 0) -> dict:
    """``steps`` steps of ``worlds`` worlds in wmimic beside mj_step, from qpos0 with random velocities (normal,
    0.1) and random fixed controls (:func:`random_controls`). Returns the largest qpos difference to MuJoCo at 10,
    100 and ``steps`` steps, the same for MuJoCo against itself started from velocities changed by 1e-6 relative,
    and the contacts MuJoCo made."""
    import wmimic

    rng = np.random.default_rng(seed)
    qvel = rng.normal(size=(worlds, mjm.nv)) * 0.1
    ctrl = random_controls(mjm, worlds, rng)
    d = wmimic.make_data(m, worlds)
    d.qpos.assign(np.tile(mjm.qpos0, (worlds, 1)))
    d.qvel.assign(qvel)
    if mjm.nu:
        d.ctrl.assign(ctrl)
    ref, alt = [], []
    for w in range(worlds):
        for runs, scale in ((ref, 1.0), (alt, 1.0 + 1e-6)):
            x = mujoco.MjData(mjm)
            x.qvel[:] = qvel[w] * scale
            x.ctrl[:] = ctrl[w]
            runs.append(x)
    marks = sorted({min(10, steps), min(100, steps), steps})
    out = {"worlds": worlds, "steps": steps, "seconds": steps * float(mjm.opt.timestep), "qpos_diff": {},
           "mujoco_self_diff": {}, "mujoco_contacts": 0}
    for t in range(1, steps + 1):
        wmimic.step(m, d)
        for x, y in zip(ref, alt):
            mujoco.mj_step(mjm, x)
            mujoco.mj_step(mjm, y)
            out["mujoco_contacts"] += x.ncon
        if t in marks:
            qpos = d.qpos.numpy()
            out["qpos_diff"][t] = max(float(np.abs(qpos[w] - x.qpos).max()) for w, x in enumerate(ref))
            out["mujoco_self_diff"][t] = max(float(np.abs(y.qpos - x.qpos).max()) for x, y in zip(ref, alt))
    return out


def check(model: str, worlds: int = 8, steps: int = 500, seed: int = 0, device: str | None = None) -> dict:
    """Loads ``model`` (a file or a shipped character's name), builds it with ``put_model`` and compares its steps
    with MuJoCo's (:func:`describe`, :func:`compare`). Raises ValueError, naming the element and option, for a
    model wmimic refuses. Returns the ``file``, :func:`describe`'s fields and ``mujoco``, :func:`compare`'s."""
    mjm = load_mjcf(character_file(model))
    m = put_model(mjm, device=device)
    return {"file": character_file(model), **describe(mjm, m), "mujoco": compare(mjm, m, worlds, steps, seed)}


def print_report(res: dict):
    """Prints a :func:`check` result as the few lines ``wmimic check`` shows."""
    print(f"{res['file']}: model {res['model']!r}, nq {res['nq']}, nv {res['nv']}, {res['nbody']} bodies, "
          f"{res['nu']} actuators, timestep {res['timestep']:g} s, {res['integrator']} integrator")
    slots = ", ".join(f"{k} {v}" for k, v in sorted(res["contact_slots"].items())) or "none"
    print(f"  contact slots ({res['nconmax']}): {slots}")
    rows = ", ".join(f"{k} {v}" for k, v in sorted(res["constraint_rows"].items())) or "none"
    print(f"  constraint rows: {rows}")
    drives = ", ".join(f"{v} by {k}" for k, v in sorted(res["pd_drives"].items())) or "none"
    print(f"  PD targets: {res['pd_targets']} ({drives})")
    if res["pd_missing"]:
        print(f"  not trainable with wmimic train: {res['pd_missing']}")
    print(f"  fall set: {', '.join(res['fall_bodies']) or 'none'}")
    c = res["mujoco"]
    print(f"  beside mujoco.mj_step, {c['worlds']} worlds from qpos0 with random velocities and controls, "
          f"{c['steps']} steps ({c['seconds']:g} s), {c['mujoco_contacts']} contacts in MuJoCo:")
    for t in c["qpos_diff"]:
        print(f"    after {t:>5} steps: qpos within {c['qpos_diff'][t]:.1e} of MuJoCo's "
              f"(MuJoCo itself from velocities 1e-6 apart: {c['mujoco_self_diff'][t]:.1e})")

"""Steps per second of wmimic.step against MuJoCo C, on the same model, timestep, initial states and controls.

    python bench/step.py [--scenario freefall] [--worlds 1,16,256,4096,16384] [--steps 100] [--no-record]

Columns: MuJoCo C on one thread (``mujoco.rollout`` with one MjData) and on every core (``mujoco.rollout`` with one
MjData per core and a persistent pool), wmimic on Warp's CPU device and on CUDA (the step loop captured once as a
CUDA graph and replayed). Every world starts from the humanoid's reference pose as the scenario says, with small
random velocities, and holds a fixed random control (1% of the torque limits); open-loop controls, because MuJoCo's
rollout is open-loop (wmimic's PD control adds one small kernel per step). The run is appended to bench/RESULTS.md
with the machine, card and versions.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import os
import pathlib
import platform
import sys
import time

import mujoco
import mujoco.rollout
import numpy as np
import warp as wp

import wmimic

RESULTS = pathlib.Path(__file__).parent / "RESULTS.md"
SCENARIOS = {
    "freefall": mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT,
    "stand": 0,
    "fall": 0,
}
"""freefall: 1 m up, no contacts or joint limits. stand: on its feet in the reference pose, contacts and limits on
(the torques are open-loop, so it slowly folds up on the floor). fall: tipped over 0.3 rad from 10 cm up with
random velocities, landing during the timed steps."""
SERIAL_WORLDS = 64
"""MuJoCo on one thread steps worlds one after another, so its rate does not depend on the batch; it is timed on at
most this many worlds."""


def _problem(scenario: str, nworld: int, seed: int = 0):
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_path("humanoid"))
    mjm.opt.disableflags |= SCENARIOS[scenario]
    rng = np.random.default_rng(seed)
    qpos = np.tile(mjm.qpos0, (nworld, 1))
    qvel = rng.normal(size=(nworld, mjm.nv)) * 0.1
    if scenario == "freefall":
        qpos[:, 2] += 1.0
    elif scenario == "stand":
        qvel *= 0.2
    else:
        qpos[:, 2] += 0.1
        qpos[:, 3:7] = [np.cos(0.15), np.sin(0.15), 0.0, 0.0]
        qvel *= 5
    ctrl = rng.uniform(-0.01, 0.01, size=(nworld, mjm.nu)) * mjm.actuator_ctrlrange[:, 1]
    return mjm, qpos, qvel, ctrl


def _mujoco_rate(mjm, qpos, qvel, ctrl, nstep: int, nthread: int) -> float:
    """Steps per second of mujoco.rollout over all worlds for nstep steps."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(mjm)
    state0 = np.zeros((len(qpos), mujoco.mj_stateSize(mjm, spec)))
    for i in range(len(qpos)):
        data.qpos[:], data.qvel[:], data.time = qpos[i], qvel[i], 0.0
        mujoco.mj_getState(mjm, data, state0[i], spec)
    datas = [mujoco.MjData(mjm) for _ in range(nthread)]
    control = np.repeat(ctrl[:, None, :], nstep, axis=1)
    kw = dict(nstep=nstep, persistent_pool=nthread > 1)
    mujoco.rollout.rollout(mjm, datas, state0, control[:, :2], **{**kw, "nstep": 2})  # warm up the pool
    t = time.perf_counter()
    mujoco.rollout.rollout(mjm, datas, state0, control, **kw)
    return len(qpos) * nstep / (time.perf_counter() - t)


def _wmimic_rate(mjm, qpos, qvel, ctrl, nstep: int, device: str) -> float:
    """Steps per second of wmimic.step over all worlds; on CUDA the nstep-step loop is one captured graph."""
    m = wmimic.put_model(mjm, device=device)
    d = wmimic.make_data(m, len(qpos))
    d.qpos.assign(qpos)
    d.qvel.assign(qvel)
    d.ctrl.assign(ctrl)
    wmimic.step(m, d)  # compiles and loads the kernels
    wp.synchronize_device(device)
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            for _ in range(nstep):
                wmimic.step(m, d)
        wp.capture_launch(capture.graph)
        wp.synchronize_device(device)
        t = time.perf_counter()
        wp.capture_launch(capture.graph)
        wp.synchronize_device(device)
    else:
        t = time.perf_counter()
        for _ in range(nstep):
            wmimic.step(m, d)
        wp.synchronize_device(device)
    elapsed = time.perf_counter() - t
    if not np.all(np.isfinite(d.qpos.numpy())):
        raise RuntimeError(f"wmimic on {device} produced non-finite qpos with {len(qpos)} worlds")
    return len(qpos) * nstep / elapsed


def _version() -> str:
    try:
        return importlib.metadata.version("wmimic")
    except importlib.metadata.PackageNotFoundError:
        return "source tree"


def _cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def record(title: str, card: str, script: str, argv: list[str] | None, details: str, table: str,
           versions: tuple[str, ...] = ()):
    """Appends a run to bench/RESULTS.md: a section ``title`` with the time, the machine and ``card``, the versions
    (wmimic, warp, mujoco, then ``versions``, then python), the command (``script`` with ``argv``, or the process's
    arguments) and its ``details``, then ``table``."""
    command = " ".join([script, *(argv if argv is not None else sys.argv[1:])])
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    names = [f"wmimic {_version()}", f"warp {wp.config.version}", f"mujoco {mujoco.__version__}", *versions,
             f"python {platform.python_version()}"]
    entry = (
        f"\n## {title}, {when}\n\n"
        f"- machine: {_cpu_name()}, {os.cpu_count()} cores; card: {card}\n"
        f"- versions: {', '.join(names)}\n"
        f"- command: `python {command}`; {details}\n\n" + table
    )
    with open(RESULTS, "a") as f:
        f.write(entry)
    print(f"appended to {RESULTS}")


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:,.0f}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default="stand")
    p.add_argument("--worlds", default="1,16,256,4096,16384", help="comma-separated world counts")
    p.add_argument("--steps", type=int, default=100, help="steps timed per configuration")
    p.add_argument("--cpu-max-worlds", type=int, default=1024, help="largest batch timed on Warp's CPU device")
    p.add_argument("--threads", type=int, default=os.cpu_count(), help="threads for MuJoCo's all-core rollout")
    p.add_argument("--no-record", action="store_true", help="do not append to bench/RESULTS.md")
    args = p.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    cuda = wp.is_cuda_available()
    card = wp.get_device("cuda").name if cuda else None
    rows = []
    for n in (int(x) for x in args.worlds.split(",")):
        mjm, qpos, qvel, ctrl = _problem(args.scenario, n)
        k = min(n, SERIAL_WORLDS)
        one = _mujoco_rate(mjm, qpos[:k], qvel[:k], ctrl[:k], args.steps, 1)
        many = _mujoco_rate(mjm, qpos, qvel, ctrl, args.steps, args.threads)
        cpu = _wmimic_rate(mjm, qpos, qvel, ctrl, max(2, args.steps // 10), "cpu") if n <= args.cpu_max_worlds else None
        gpu = _wmimic_rate(mjm, qpos, qvel, ctrl, args.steps, "cuda") if cuda else None
        rows.append((n, one, many, cpu, gpu))
        print(f"{n:>6} worlds: MuJoCo 1 thread {_fmt(one)}, {args.threads} threads {_fmt(many)}, "
              f"wmimic cpu {_fmt(cpu)}, cuda {_fmt(gpu)} steps/s", flush=True)
    head = (f"| worlds | MuJoCo C 1 thread | MuJoCo C {args.threads} threads | wmimic CPU | wmimic CUDA "
            f"| CUDA / MuJoCo {args.threads} threads |\n|---:|---:|---:|---:|---:|---:|\n")
    body = "".join(f"| {n} | {_fmt(a)} | {_fmt(b)} | {_fmt(c)} | {_fmt(g)} | "
                   f"{'-' if g is None else f'{g / b:.2f}'} |\n" for n, a, b, c, g in rows)
    table = head + body
    print(table)
    if not args.no_record:
        record(f"step, scenario `{args.scenario}`", card or "none", "bench/step.py", argv,
               f"model `characters/humanoid.xml`, timestep {mjm.opt.timestep:.6g} s, {args.steps} steps timed per "
               f"row (wmimic CPU: {max(2, args.steps // 10)}), steps/s summed over worlds; MuJoCo 1 thread timed on "
               f"at most {SERIAL_WORLDS} worlds", table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Steps per second of wmimic.step against MuJoCo C and MuJoCo Warp, on the same model, timestep, initial states
and controls.

    python bench/step.py [--scenario freefall] [--worlds 1,16,256,4096,16384] [--steps 100] [--no-record]

Columns: MuJoCo C on one thread (``mujoco.rollout`` with one MjData) and on every core (``mujoco.rollout`` with one
MjData per core and a persistent pool), wmimic on Warp's CPU device and on CUDA, and MuJoCo Warp on CUDA (the
``mujoco-warp`` package, ``pip install -e ".[bench]"``; the column is left out where it is not installed). On CUDA
the step loop of each is captured once as a CUDA graph and replayed. Every world starts from the humanoid's reference
pose as the scenario says, with small random velocities, and holds a fixed random control (up to 1% of the upper
control limits: torques for the humanoid's motors, target angles for humanoid_hinge's position actuators);
open-loop controls, because MuJoCo's rollout is open-loop (wmimic's PD control adds one small kernel per step).
:func:`main` says how the work is kept equal. The run is appended to bench/RESULTS.md with the machine, card and
versions.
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


def _problem(scenario: str, nworld: int, seed: int = 0, model: str = "humanoid"):
    mjm = mujoco.MjModel.from_xml_path(wmimic.character_file(model))
    mjm.opt.disableflags |= SCENARIOS[scenario]
    return (mjm, *initial_states(mjm, scenario, nworld, seed))


def initial_states(mjm: mujoco.MjModel, scenario: str, nworld: int, seed: int = 0):
    """The scenario's initial qpos, qvel and ctrl (nworld, ...) of ``mjm`` (any wmimic version's character: this
    uses MuJoCo alone, for bench/version_rate.py)."""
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
    return qpos, qvel, ctrl


def _state0(mjm, qpos, qvel) -> np.ndarray:
    """mujoco.rollout's initial states (mjSTATE_FULLPHYSICS) of the worlds."""
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(mjm)
    state0 = np.zeros((len(qpos), mujoco.mj_stateSize(mjm, spec)))
    for i in range(len(qpos)):
        data.qpos[:], data.qvel[:], data.time = qpos[i], qvel[i], 0.0
        mujoco.mj_getState(mjm, data, state0[i], spec)
    return state0


def _mujoco_final(mjm, qpos, qvel, ctrl, nstep: int) -> np.ndarray:
    """qpos after ``nstep`` mj_step calls from each world's initial state (the equal-work check's reference)."""
    control = np.repeat(ctrl[:, None, :], nstep, axis=1)
    state, _ = mujoco.rollout.rollout(mjm, mujoco.MjData(mjm), _state0(mjm, qpos, qvel), control, nstep=nstep)
    return state[:, -1, 1:1 + mjm.nq]


def _mujoco_rate(mjm, qpos, qvel, ctrl, nstep: int, nthread: int) -> float:
    """Steps per second of mujoco.rollout over all worlds for nstep steps."""
    state0 = _state0(mjm, qpos, qvel)
    datas = [mujoco.MjData(mjm) for _ in range(nthread)]
    control = np.repeat(ctrl[:, None, :], nstep, axis=1)
    kw = dict(nstep=nstep, persistent_pool=nthread > 1)
    mujoco.rollout.rollout(mjm, datas, state0, control[:, :2], **{**kw, "nstep": 2})  # warm up the pool
    t = time.perf_counter()
    mujoco.rollout.rollout(mjm, datas, state0, control, **kw)
    return len(qpos) * nstep / (time.perf_counter() - t)


def _set_state(d, qpos, qvel, ctrl):
    """The initial state into a wmimic or MuJoCo Warp Data (same field names, as mjData's)."""
    d.qpos.assign(qpos.astype(np.float32))
    d.qvel.assign(qvel.astype(np.float32))
    d.ctrl.assign(ctrl.astype(np.float32))
    d.qacc_warmstart.zero_()
    d.time.zero_()


def timed(step, d, qpos, qvel, ctrl, nstep: int, device: str) -> tuple[float, np.ndarray]:
    """Steps per second of ``step()`` over all worlds, and the worlds' qpos at the end. The first call compiles;
    on CUDA the nstep-step loop is then captured and replayed once untimed; the timed steps start from the initial
    state."""
    _set_state(d, qpos, qvel, ctrl)
    step()  # compiles and loads the kernels
    wp.synchronize_device(device)
    graph = None
    if wp.get_device(device).is_cuda:
        with wp.ScopedCapture(device=device) as capture:
            for _ in range(nstep):
                step()
        graph = capture.graph
        wp.capture_launch(graph)
    _set_state(d, qpos, qvel, ctrl)
    wp.synchronize_device(device)
    t = time.perf_counter()
    if graph is not None:
        wp.capture_launch(graph)
    else:
        for _ in range(nstep):
            step()
    wp.synchronize_device(device)
    elapsed = time.perf_counter() - t
    final = d.qpos.numpy().astype(np.float64)
    if not np.all(np.isfinite(final)):
        raise RuntimeError(f"non-finite qpos on {device} with {len(qpos)} worlds")
    return len(qpos) * nstep / elapsed, final


def _wmimic_rate(mjm, qpos, qvel, ctrl, nstep: int, device: str) -> tuple[float, np.ndarray]:
    """Steps per second of wmimic.step over all worlds, and the final qpos."""
    m = wmimic.put_model(mjm, device=device)
    d = wmimic.make_data(m, len(qpos))
    return timed(lambda: wmimic.step(m, d), d, qpos, qvel, ctrl, nstep, device)


def _mjwarp_rate(mjw, mjm, qpos, qvel, ctrl, nstep: int, nconmax: int, njmax: int,
                 device: str = "cuda") -> tuple[float, np.ndarray, str]:
    """Steps per second of mujoco_warp.step over all worlds, the final qpos, and its buffer use (contacts of all
    worlds, and the most constraint rows of any world, against the buffers' sizes). Raises on an overflow."""
    n = len(qpos)
    with wp.ScopedDevice(device):
        m = mjw.put_model(mjm)
        d = mjw.make_data(mjm, nworld=n, nconmax=nconmax, njmax=njmax)
        rate, final = timed(lambda: mjw.step(m, d), d, qpos, qvel, ctrl, nstep, device)
        overflow = d.overflow.numpy()
        if np.any(overflow != 0):
            bad = np.flatnonzero(overflow)
            raise RuntimeError(f"MuJoCo Warp overflowed in {len(bad)} of {n} worlds (first world {bad[0]}, flags "
                               f"{int(overflow[bad[0]]):#x}) with nconmax {nconmax}, njmax {njmax}")
        use = (f"nacon {int(d.nacon.numpy()[0])} of {d.naconmax}, largest nefc {int(d.nefc.numpy().max())} of "
               f"{njmax}")
    return rate, final, use


def _mjwarp():
    """The mujoco_warp module, or None where it is not installed."""
    try:
        import mujoco_warp
    except ImportError:
        return None
    return mujoco_warp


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


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None else f"{a / b:.2f}"


def _err(final: np.ndarray | None, ref: np.ndarray) -> str:
    return "-" if final is None else f"{np.abs(final[:len(ref)] - ref).max():.1e}"


def main(argv: list[str] | None = None) -> int:
    """Times every configuration and prints (and records) the table; returns the exit status, 0.

    Equal work: the timed CUDA steps start from the initial states (warm starts zeroed, as a fresh MjData's), and at
    their end the first ``--check-worlds`` worlds of each are compared with ``mujoco.mj_step`` run as many steps from
    the same states (largest qpos difference). MuJoCo Warp's contact and constraint buffers are twice wmimic's
    per-world slots; its overflow flags and largest contact and row counts are read after the timed steps, and an
    overflow stops the run.
    """
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", choices=sorted(SCENARIOS), default="stand")
    p.add_argument("--model", default="humanoid", help="character: a shipped name (humanoid, humanoid_hinge, which "
                   "collides with itself) or an MJCF file")
    p.add_argument("--worlds", default="1,16,256,4096,16384", help="comma-separated world counts")
    p.add_argument("--steps", type=int, default=100, help="steps timed per configuration")
    p.add_argument("--cpu-max-worlds", type=int, default=1024, help="largest batch timed on Warp's CPU device")
    p.add_argument("--threads", type=int, default=os.cpu_count(), help="threads for MuJoCo's all-core rollout")
    p.add_argument("--check-worlds", type=int, default=16, help="worlds compared with mujoco.mj_step after the "
                   "timed CUDA steps")
    p.add_argument("--no-mjwarp", action="store_true", help="leave out the MuJoCo Warp column")
    p.add_argument("--no-record", action="store_true", help="do not append to bench/RESULTS.md")
    args = p.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    cuda = wp.is_cuda_available()
    card = wp.get_device("cuda").name if cuda else None
    mjw = None if args.no_mjwarp or not cuda else _mjwarp()
    rows, notes = [], []
    for n in (int(x) for x in args.worlds.split(",")):
        mjm, qpos, qvel, ctrl = _problem(args.scenario, n, model=args.model)
        k = min(n, SERIAL_WORLDS)
        one = _mujoco_rate(mjm, qpos[:k], qvel[:k], ctrl[:k], args.steps, 1)
        many = _mujoco_rate(mjm, qpos, qvel, ctrl, args.steps, args.threads)
        cpu = None
        if n <= args.cpu_max_worlds:
            cpu = _wmimic_rate(mjm, qpos, qvel, ctrl, max(2, args.steps // 10), "cpu")[0]
        gpu = mj_gpu = q_gpu = q_mjw = None
        if cuda:
            gpu, q_gpu = _wmimic_rate(mjm, qpos, qvel, ctrl, args.steps, "cuda")
        if mjw is not None:
            m = wmimic.put_model(mjm, device="cpu")
            mj_gpu, q_mjw, use = _mjwarp_rate(mjw, mjm, qpos, qvel, ctrl, args.steps, 2 * m.nconmax, 2 * m.njmax)
            notes.append(f"{n} worlds: MuJoCo Warp {use}")
        kc = min(n, args.check_worlds)
        ref = _mujoco_final(mjm, qpos[:kc], qvel[:kc], ctrl[:kc], args.steps) if cuda else None
        rows.append((n, one, many, cpu, gpu, mj_gpu, None if ref is None else _err(q_gpu, ref),
                     None if ref is None else _err(q_mjw, ref)))
        print(f"{n:>6} worlds: MuJoCo 1 thread {_fmt(one)}, {args.threads} threads {_fmt(many)}, "
              f"wmimic cpu {_fmt(cpu)}, cuda {_fmt(gpu)}, MuJoCo Warp {_fmt(mj_gpu)} steps/s"
              + (f"; qpos vs mj_step: wmimic {rows[-1][6]}, MuJoCo Warp {rows[-1][7]}" if cuda else ""), flush=True)
    head = (f"| worlds | MuJoCo C 1 thread | MuJoCo C {args.threads} threads | wmimic CPU | wmimic CUDA "
            f"| MuJoCo Warp | wmimic / MuJoCo Warp | CUDA / MuJoCo {args.threads} threads "
            f"| qpos vs mj_step: wmimic | qpos vs mj_step: MuJoCo Warp |\n"
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n")
    body = "".join(f"| {n} | {_fmt(a)} | {_fmt(b)} | {_fmt(c)} | {_fmt(g)} | {_fmt(w)} | {_ratio(g, w)} | "
                   f"{_ratio(g, b)} | {e1 or '-'} | {e2 or '-'} |\n" for n, a, b, c, g, w, e1, e2 in rows)
    table = head + body
    print(table)
    if notes:
        print("\n".join(notes))
    if not args.no_record:
        versions = () if mjw is None else (f"mujoco-warp {importlib.metadata.version('mujoco-warp')}",)
        record(f"step, scenario `{args.scenario}`, `{args.model}`", card or "none", "bench/step.py", argv,
               f"model `{args.model}`, timestep {mjm.opt.timestep:.6g} s, {args.steps} steps timed per "
               f"row (wmimic CPU: {max(2, args.steps // 10)}), steps/s summed over worlds; MuJoCo 1 thread timed on "
               f"at most {SERIAL_WORLDS} worlds; qpos vs mj_step: the largest difference over the first "
               f"{args.check_worlds} worlds after the timed steps" + (f"; {'; '.join(notes)}" if notes else ""),
               table, versions=versions)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

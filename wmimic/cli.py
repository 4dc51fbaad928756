"""The ``wmimic`` command line."""

from __future__ import annotations

import argparse
import os
import pathlib
import sys


def _lowest_point(geom_type, geom_size, geom_xpos, geom_xmat):
    """Height of the lowest point of each geom [m] (spheres, capsules, boxes; others give their centre)."""
    import numpy as np

    z = geom_xpos[..., 2].copy()
    r = geom_size[:, 0]
    sphere = geom_type == 2
    capsule = geom_type == 3
    box = geom_type == 6
    z[..., sphere] -= r[sphere]
    # Capsule: the lower cap's centre is half a length along the axis (the geom's z) from the centre.
    axis_z = np.abs(geom_xmat[..., 2, 2])
    z[..., capsule] -= (axis_z * geom_size[:, 1])[..., capsule] + r[capsule]
    # Box: the support point extends |R e_i| * half size along each local axis.
    ext = np.abs(geom_xmat[..., 2, :]) * geom_size
    z[..., box] -= ext.sum(-1)[..., box]
    return z


def play_motion(args: argparse.Namespace) -> int:
    import mujoco
    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import wmimic

    mjm = wmimic.load_mjcf(args.model or wmimic.character_path("humanoid"))
    m = wmimic.put_model(mjm, device=args.device)
    motion = wmimic.load_motion(args.motion, m)
    d = wmimic.make_data(m, args.num_envs)
    offsets = np.arange(args.num_envs) * motion.duration / args.num_envs
    nframe = int(round(args.seconds * args.fps)) + 1
    floor = [g for g in range(m.ngeom) if mjm.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    bodies = [g for g in range(m.ngeom) if g not in floor]
    gtype = np.asarray(mjm.geom_type)[bodies]
    gsize = np.asarray(mjm.geom_size)[bodies]
    low = np.inf
    root0 = None
    frames_pos, frames_quat = [], []
    for i in range(nframe):
        d.time.assign(offsets + i / args.fps)
        wmimic.reference_state(m, d, motion)
        wmimic.kinematics(m, d)
        z = _lowest_point(gtype, gsize, d.geom_xpos.numpy()[:, bodies], d.geom_xmat.numpy()[:, bodies])
        low = min(low, float(z.min()))
        if root0 is None:
            root0 = d.xpos.numpy()[:, 1].copy()
        if args.usd:
            frames_pos.append(d.xpos.numpy())
            frames_quat.append(d.xquat.numpy())
    travelled = np.linalg.norm((d.xpos.numpy()[:, 1] - root0)[:, :2], axis=1)
    print(f"motion {motion.name}: {motion.nframe} frames, {motion.duration:.3f} s per cycle, loop {motion.loop}")
    print(f"  source: {motion.source}")
    print(f"played {nframe} frames at {args.fps:g} fps ({args.seconds:g} s) in {args.num_envs} worlds on "
          f"{m.device} through wmimic.kinematics ({m.nbody - 1} bodies, nq {m.nq}, nv {m.nv})")
    print(f"  root travelled {travelled.mean():.3f} m (horizontal, mean over worlds)")
    print(f"  lowest geom point {low:+.4f} m above the floor")
    if args.usd:
        from wmimic.usd import write_usd

        res = write_usd(args.usd, mjm, args.fps, np.stack(frames_pos), np.stack(frames_quat), ground=m.ground_height)
        print(f"wrote {res['path']}: {res['frames']} frames, {res['worlds']} worlds of {res['bodies']} bodies")
    return 0


def play_cmd(args: argparse.Namespace) -> int:
    import numpy as np
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from wmimic.train import rollout
    from wmimic.usd import write_usd

    res = rollout(args.checkpoint, num_envs=args.num_envs, seconds=args.seconds, device=args.device)
    out = write_usd(args.usd, res["mjm"], res["fps"], res["xpos"], res["xquat"], res["ref_xpos"], res["ref_xquat"],
                    ground=res["ground"])
    print(f"played {args.checkpoint} for {args.seconds:g} s in {args.num_envs} worlds ({res['falls']} fell)")
    print(f"wrote {out['path']}: {out['frames']} frames at {res['fps']:g} fps, {out['worlds']} worlds of "
          f"{out['bodies']} bodies, with the reference as a translucent ghost")
    return 0


def _default_device() -> str:
    import warp as wp

    return "cuda" if wp.is_cuda_available() else "cpu"


def train_cmd(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from wmimic.env import EnvConfig
    from wmimic.ppo import PPOConfig
    from wmimic.train import TrainConfig, _device_check, load_checkpoint, train

    from wmimic import distributed as dist_mod

    if args.nproc and args.nproc > 1 and not dist_mod.launched():
        return _torchrun(args.nproc, args.argv)
    device = args.device or _default_device()
    _device_check(device)
    cuda = device.startswith("cuda")
    out = args.out or f"runs/{pathlib.Path(str(args.motion)).stem}"
    if args.resume:
        ckpt = load_checkpoint(pathlib.Path(out) / "last.pt")
        cfg = TrainConfig.from_dict(ckpt["config"])
        cfg = dataclasses.replace(cfg, iterations=args.iterations if args.iterations is not None else cfg.iterations,
                                  minutes=args.minutes if args.minutes is not None else 0.0)
    else:
        num_envs = args.num_envs or (4096 if cuda else 64)
        env = EnvConfig(motion=args.motion, num_envs=num_envs, time_limit=args.time_limit, physics=args.physics,
                        residual=not args.absolute_targets)
        ppo = PPOConfig() if cuda else PPOConfig(num_steps=16, hidden=(256, 128))
        iterations = args.iterations if args.iterations is not None else (0 if args.minutes else 40)
        cfg = TrainConfig(env=env, ppo=ppo, iterations=iterations, minutes=args.minutes or 0.0, seed=args.seed,
                          device=device, out=out)
    print(f"wmimic train: motion {cfg.env.motion}, {cfg.env.num_envs} worlds on {cfg.device}, "
          f"{'until iteration ' + str(cfg.iterations) if cfg.iterations else f'{cfg.minutes:g} min'}, run {cfg.out}")
    group = dist_mod.Distributed(cfg.device) if dist_mod.launched() else None
    try:
        metrics = train(cfg, resume=args.resume, progress=not args.no_progress, distributed=group)
    finally:
        if group is not None:
            group.close()
    if group is not None and group.rank != 0:
        return 0
    print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v) for k, v in metrics.items()}))
    print(f"checkpoints: {cfg.out}/last.pt, {cfg.out}/best.pt")
    return 0


def _torchrun(nproc: int, argv: list[str]) -> int:
    """Re-runs this ``wmimic train`` command under torchrun with ``nproc`` processes (NVLink multicast off)."""
    import subprocess

    from wmimic.distributed import NCCL_ENV

    rest = []
    skip = False
    for i, a in enumerate(argv):
        if skip:
            skip = False
            continue
        if a == "--nproc":
            skip = True
            continue
        if a.startswith("--nproc="):
            continue
        rest.append(a)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}", "-m", "wmimic",
           *rest]
    print("wmimic train: " + " ".join(cmd))
    return subprocess.call(cmd, env={**os.environ, **NCCL_ENV})


def render_cmd(args: argparse.Namespace) -> int:
    import subprocess

    # MuJoCo picks its OpenGL platform when first imported, and this process has imported it already: render in a
    # fresh one with an offscreen platform (MUJOCO_GL=egl unless set, e.g. to osmesa).
    cmd = [sys.executable, "-m", "wmimic.render", str(args.usd), str(args.png), str(args.frame), str(args.world)]
    return subprocess.call(cmd, env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})


def eval_cmd(args: argparse.Namespace) -> int:
    import json

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from wmimic.train import _device_check, evaluate

    if args.device:
        _device_check(args.device)
    res = evaluate(args.checkpoint, episodes=args.episodes, device=args.device, seconds=args.seconds,
                   physics=args.physics)
    out = args.json or str(pathlib.Path(args.checkpoint).with_suffix(".eval.json"))
    with open(out, "w") as f:
        json.dump(res, f, indent=2)
    for k, v in res.items():
        print(f"{k:>22}: {v:.4f}" if isinstance(v, float) else f"{k:>22}: {v}")
    print(f"written to {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmimic", description="DeepMimic on NVIDIA Warp.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("play-motion", help="play a motion clip through the batched kinematics and report on it")
    p.add_argument("--motion", default="walk", help="shipped clip name (walk, stand) or a .npz / DeepMimic file")
    p.add_argument("--model", default=None, help="MJCF file (default: the shipped humanoid)")
    p.add_argument("--seconds", type=float, default=3.0, help="how long to play [s]")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second")
    p.add_argument("--num-envs", type=int, default=4, help="worlds, each starting at a different clip phase")
    p.add_argument("--device", default=None, help="Warp device (cpu, cuda, cuda:0); Warp's default if omitted")
    p.add_argument("--usd", default=None, help="also write the playback to this .usda / .usdc file")
    p.set_defaults(func=play_motion)

    p = sub.add_parser("play", help="roll out a trained policy and write it to USD, with the reference as a ghost")
    p.add_argument("--checkpoint", required=True, help="RUN_DIR/best.pt or last.pt")
    p.add_argument("--usd", required=True, help="output .usda or .usdc file")
    p.add_argument("--num-envs", type=int, default=1, help="worlds, laid out on a grid")
    p.add_argument("--seconds", type=float, default=5.0, help="how long to play [s]")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: the run's)")
    p.set_defaults(func=play_cmd)

    p = sub.add_parser("train", help="train a policy to imitate a clip with PPO")
    p.add_argument("--motion", default="walk", help="shipped clip name or a clip file (default: the shipped walk)")
    p.add_argument("--num-envs", type=int, default=None, help="worlds (default: 64 on CPU, 4096 on CUDA)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda when present)")
    p.add_argument("--physics", choices=("auto", "warp", "mujoco"), default="auto",
                   help="who steps the physics: wmimic's Warp kernels or MuJoCo C (CPU only); auto: mujoco on CPU")
    p.add_argument("--absolute-targets", action="store_true",
                   help="DeepMimic's absolute PD targets instead of targets relative to the reference pose")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--iterations", type=int, default=None, help="PPO iterations to reach (default 40)")
    g.add_argument("--minutes", type=float, default=None, help="wall-clock budget instead of iterations")
    p.add_argument("--time-limit", type=float, default=20.0, help="longest episode [s]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="run directory (default runs/MOTION)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--nproc", type=int, default=None,
                   help="processes (GPUs) for data-parallel training, launched through torchrun")
    p.set_defaults(func=train_cmd)

    p = sub.add_parser("render", help="render one frame of a written USD file to PNG (MuJoCo's offscreen renderer)")
    p.add_argument("--usd", required=True, help="a file written by play or play-motion")
    p.add_argument("--png", required=True, help="output PNG")
    p.add_argument("--frame", type=int, default=0, help="time code")
    p.add_argument("--world", type=int, default=0, help="which world of the grid")
    p.set_defaults(func=render_cmd)

    p = sub.add_parser("eval", help="evaluate a checkpoint deterministically and write the metrics as JSON")
    p.add_argument("--checkpoint", required=True, help="RUN_DIR/best.pt or last.pt")
    p.add_argument("--episodes", type=int, default=16, help="episodes (one per world)")
    p.add_argument("--seconds", type=float, default=None, help="episode length [s] (default: the run's limit)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: the run's)")
    p.add_argument("--json", default=None, help="output file (default: CHECKPOINT.eval.json)")
    p.add_argument("--physics", choices=("auto", "warp", "mujoco"), default=None,
                   help="who steps the physics (default: the run's; auto is MuJoCo C on the CPU)")
    p.set_defaults(func=eval_cmd)

    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    from wmimic.train import TrainingError

    try:
        return args.func(args)
    except (FileNotFoundError, ValueError, TrainingError) as e:
        print(f"wmimic {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

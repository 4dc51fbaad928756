"""The ``wmimic`` command line."""

from __future__ import annotations

import argparse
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

    wp.config.quiet = True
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
    for i in range(nframe):
        d.time.assign(offsets + i / args.fps)
        wmimic.reference_state(m, d, motion)
        wmimic.kinematics(m, d)
        z = _lowest_point(gtype, gsize, d.geom_xpos.numpy()[:, bodies], d.geom_xmat.numpy()[:, bodies])
        low = min(low, float(z.min()))
        if root0 is None:
            root0 = d.xpos.numpy()[:, 1].copy()
    travelled = np.linalg.norm((d.xpos.numpy()[:, 1] - root0)[:, :2], axis=1)
    print(f"motion {motion.name}: {motion.nframe} frames, {motion.duration:.3f} s per cycle, loop {motion.loop}")
    print(f"  source: {motion.source}")
    print(f"played {nframe} frames at {args.fps:g} fps ({args.seconds:g} s) in {args.num_envs} worlds on "
          f"{m.device} through wmimic.kinematics ({m.nbody - 1} bodies, nq {m.nq}, nv {m.nv})")
    print(f"  root travelled {travelled.mean():.3f} m (horizontal, mean over worlds)")
    print(f"  lowest geom point {low:+.4f} m above the floor")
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
    p.set_defaults(func=play_motion)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (FileNotFoundError, ValueError) as e:
        print(f"wmimic {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

"""The ``wmimic`` command line."""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import sys
import tempfile


def _number(kind, low: float, inclusive: bool = True):
    """An argparse type: a finite ``kind`` (int or float) at least ``low`` (above it when not ``inclusive``)."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {'an integer' if kind is int else 'a number'}, got {text!r}")
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        if value < low or (value == low and not inclusive):
            bound = f"at least {low:g}" if inclusive else f"greater than {low:g}"
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


COUNT = _number(int, 1)
"""At least 1 (worlds, iterations, episodes)."""
INDEX = _number(int, 0)
"""At least 0 (seeds, frame and world indices)."""
POSITIVE = _number(float, 0.0, inclusive=False)
"""A finite number above 0 (seconds, minutes, rates)."""


class _HelpFormatter(argparse.HelpFormatter):
    """Appends an option's default to its help, unless the help already speaks of it or there is none to show."""

    def _get_help_string(self, action):
        text = action.help or ""
        hidden = action.default is None or action.default is False or action.default is argparse.SUPPRESS
        if "default" in text or hidden or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def play_motion(args: argparse.Namespace) -> int:
    import wmimic
    from wmimic.motion import default_motion
    from wmimic.playback import play_motion as play

    mjm = wmimic.load_mjcf(wmimic.character_file(args.model or ""))
    m = wmimic.put_model(mjm, device=args.device)
    motion = wmimic.load_motion(args.motion or default_motion(m.model_name), m)
    res = play(mjm, m, motion, args.num_envs, args.seconds, args.fps, record=bool(args.usd))
    print(f"motion {motion.name}: {motion.nframe} frames, {motion.duration:.3f} s per cycle, loop {motion.loop}")
    print(f"  source: {motion.source}")
    print(f"played {res.nframe} frames at {args.fps:g} fps ({args.seconds:g} s) in {args.num_envs} worlds on "
          f"{m.device} through wmimic.kinematics ({m.nbody - 1} bodies, nq {m.nq}, nv {m.nv})")
    print(f"  root travelled {res.travelled.mean():.3f} m (horizontal, mean over worlds)")
    print(f"  lowest geom point {res.lowest:+.4f} m above the floor")
    if args.usd:
        from wmimic.usd import write_usd

        out = write_usd(args.usd, mjm, args.fps, res.xpos, res.xquat, ground=m.ground_height,
                        character=args.model or "")
        print(f"wrote {out['path']}: {out['frames']} frames, {out['worlds']} worlds of {out['bodies']} bodies")
    return 0


def retarget_cmd(args: argparse.Namespace) -> int:
    import wmimic
    from wmimic.bvh import read_bvh
    from wmimic.jointmap import guess_joint_map, load_joint_map
    from wmimic.mjcf import model_name
    from wmimic.retarget_batch import RetargetOptions, bvh_takes, retarget_file, retarget_folder
    from wmimic.retarget_report import format_report

    model = wmimic.character_file(args.model or "")
    mjm = wmimic.load_mjcf(model)
    if args.map == "auto":  # guessed once: from the file, or the first take of the folder that reads
        takes = [args.bvh] if not os.path.isdir(args.bvh) else [str(t) for t in bvh_takes(args.bvh)]
        bvh = None
        for take in takes:
            try:
                bvh = read_bvh(take)
                break
            except ValueError:  # a broken take: retarget_folder reports it; the map comes from another
                if len(takes) == 1:
                    raise
        if bvh is None:
            raise ValueError(f"{args.bvh}: none of its {len(takes)} takes reads as BVH, so no joint map can be "
                             f"guessed")
        jmap = guess_joint_map(bvh.names, model_name(mjm), take)
        print(f"joint map: {os.path.basename(jmap.path)}, the shipped map for {model_name(mjm)!r} whose joints "
              f"{os.path.basename(take)} has (--map names another)")
    else:
        jmap = load_joint_map(args.map)
    opts = RetargetOptions(units=args.units, start=args.start, end=args.end, fps=args.fps, loop=args.loop,
                           cycle=args.cycle, refine=not args.no_refine, iterations=args.iterations,
                           foot_lock=args.foot_lock, device=args.device)
    if os.path.isdir(args.bvh):
        rows = retarget_folder(args.bvh, args.out, jmap, mjm, model, opts)
        failed = [r["take"] for r in rows if r["status"] != "ok"]
        print(f"wrote {len(rows) - len(failed)} clips and {os.path.join(args.out, 'report.csv')}"
              + (f"; {len(failed)} failed: {', '.join(failed)}" if failed else ""))
        return 0 if not failed else 1
    if os.path.isdir(args.out):
        raise ValueError(f"--out {args.out}: a folder; give a clip file (.npz) for one BVH file, or a folder as --bvh")
    rep = retarget_file(args.bvh, args.out, jmap, mjm, model, opts)
    if rep["cycle"] is not None:
        c = rep["cycle"]
        print(f"cycle: {c['start_s']:.4f} s to {c['end_s']:.4f} s closes best (largest joint jump "
              f"{c['mismatch_rad']:.3f} rad)")
    print(f"wrote {args.out}: {rep['frames']} frames at {args.fps:g} fps, {rep['seconds']:.3f} s, loop {rep['loop']}")
    print(format_report(rep))
    print(f"wrote {rep['report_path']}")
    return 0


def _list_policies() -> int:
    from wmimic.checkpoint import load_checkpoint, shipped_policies

    print(f"{'policy':<14} {'clip':<20} {'task':<8} {'obs':<9} {'trained on':<10} {'samples':>8}  last evaluation "
          "in training")
    for name in shipped_policies():
        c = load_checkpoint(name)
        env, ev = c["config"]["env"], c.get("eval") or {}
        figures = (f"normalized return {ev['normalized_return']:.3f}, falls {ev['fall_rate']:.0%} of "
                   f"{c['config']['eval_envs']} episodes of up to {c['config']['eval_seconds']:g} s" if ev else "none")
        print(f"{name:<14} {env['motion']:<20} {env['task']:<8} {env['obs']:<9} {c['config']['device']:<10} "
              f"{c['env_steps'] / 1e6:>7.1f}M  {figures}")
    print("the 64-episode evaluations of each, in wmimic's and MuJoCo C's physics: README, bench/RESULTS.md")
    return 0


def play_cmd(args: argparse.Namespace) -> int:
    from wmimic.evaluation import rollout
    from wmimic.kernels.env import EndKind
    from wmimic.render import render_in_subprocess
    from wmimic.usd import write_usd

    if args.list:
        return _list_policies()
    if not (args.usd or args.mp4 or args.gif):
        raise ValueError("give --usd, --mp4 or --gif: where the rollout goes")
    res = rollout(args.checkpoint, num_envs=args.num_envs, seconds=args.seconds, device=args.device,
                  play_goals=_play_goals(args))
    print(f"played {args.checkpoint} for {args.seconds:g} s in {args.num_envs} worlds ({res['falls']} fell)")
    for end, later in zip(res["ends"], res["later_falls"]):
        if end.kind != EndKind.TIME_LIMIT:
            print(f"  {end.describe()}" + (f"; then, playing on: {later.describe().split(': ', 1)[1]}" if later else ""))
    with tempfile.TemporaryDirectory() as tmp:
        usd = args.usd or str(pathlib.Path(tmp) / "rollout.usdc")
        out = write_usd(usd, res["mjm"], res["fps"], res["xpos"], res["xquat"], res["ref_xpos"], res["ref_xquat"],
                        ground=res["ground"], visuals=res["visuals"], character=res["character"])
        if args.usd:
            target = f", and {res['visuals_text']}" if res["visuals_text"] else ""
            print(f"wrote {out['path']}: {out['frames']} frames at {res['fps']:g} fps, {out['worlds']} worlds of "
                  f"{out['bodies']} bodies, with the reference as a translucent ghost{target}")
        for kind in ("mp4", "gif"):
            if getattr(args, kind):
                rc = render_in_subprocess(usd, kind, getattr(args, kind), world="all" if args.num_envs > 1 else 0,
                                          camera="fixed" if args.num_envs > 1 else "follow", width=args.width,
                                          height=args.height, progress=not args.no_progress)
                if rc:
                    return rc
    return 0


def _body_list(text: str) -> tuple[str, ...]:
    """``root,chest,neck`` (or ``none``) as a tuple of body names."""
    if text.strip().lower() == "none":
        return ()
    names = tuple(b.strip() for b in text.split(",") if b.strip())
    if not names:
        raise argparse.ArgumentTypeError(f"expected body names separated by commas, or none; got {text!r}")
    return names


def _on_off(text: str) -> bool:
    if text not in ("on", "off"):
        raise argparse.ArgumentTypeError(f"expected on or off, got {text!r}")
    return text == "on"


def _task_flags(tasks) -> list[tuple[str, str, str, dict]]:
    """``wmimic train``'s flags of every task's options: (task, option, flag, argparse keyword arguments)."""
    if not tasks:
        return []
    from wmimic.tasks.base import convert_option, option_fields

    out, seen = [], {}
    for task, cls in tasks.items():
        for f, kind, optional in option_fields(cls.Options):
            md = f.metadata
            flag = md.get("flag") or f"--{task}-{f.name}".replace("_", "-")
            if flag in seen:
                raise RuntimeError(f"tasks {seen[flag]!r} and {task!r} both declare the option flag {flag}")
            seen[flag] = task

            def parse(text, task=task, f=f, kind=kind, optional=optional):
                try:
                    return convert_option(task, f, kind, optional, text)
                except ValueError as e:
                    raise argparse.ArgumentTypeError(str(e)) from None

            parse.__name__ = f.name
            default = (",".join(f"{v:g}" for v in f.default) if isinstance(f.default, tuple) else
                       f"{f.default:g}" if isinstance(f.default, float) else f.default)
            out.append((task, f.name, flag, dict(
                type=parse, default=argparse.SUPPRESS, dest=f"task_option:{task}:{f.name}",
                metavar=md.get("metavar") or ("|".join(md["choices"]) if md.get("choices") else
                                              {float: "X", int: "N", str: "NAME", tuple: "LOW,HIGH"}[kind]),
                help=f"{task} task: {md['help']}" + ("" if default is None else f" (default: {default})"))))
    return out


def _task_options(args: argparse.Namespace) -> dict:
    """The options of ``--task`` given on the command line; raises ValueError for flags of another task."""
    from wmimic.tasks import TASKS

    given = {(task, name, flag) for task, name, flag, kw in _task_flags(TASKS) if hasattr(args, kw["dest"])}
    other = sorted(flag for task, _, flag in given if task != args.task)
    if other:
        owners = sorted({task for task, _, flag in given if task != args.task})
        raise ValueError(f"{', '.join(other)}: {'an option' if len(other) == 1 else 'options'} of the task "
                         f"{' and '.join(owners)}, not of --task {args.task}")
    return {name: getattr(args, f"task_option:{task}:{name}") for task, name, _ in given}


def _play_goals(args: argparse.Namespace) -> dict[str, dict]:
    """``wmimic play``'s task goal flags given: task -> {dest: value}."""
    from wmimic.tasks import TASKS

    return {task: {kw["dest"]: getattr(args, kw["dest"]) for kw in cls.play_arguments().values()
                   if hasattr(args, kw["dest"])} for task, cls in TASKS.items()}


def _default_device() -> str:
    import warp as wp

    return "cuda" if wp.is_cuda_available() else "cpu"


def precompile_cmd(args: argparse.Namespace) -> int:
    import time

    import warp as wp

    from wmimic.precompile import precompile

    cache = pathlib.Path(args.cache) / wp.config.version if args.cache else pathlib.Path(wp.config.kernel_cache_dir)
    t0 = time.perf_counter()
    done = precompile(args.arch, tuple(args.model), cache)
    compiled = sum(1 for _, _, s in done if s > 0)
    for v, path, seconds in done:
        print(f"{v.module.name:<40} block_dim {v.block_dim:>3}  {path.parent.name}/{path.name}"
              f"  {f'compiled in {seconds:.1f} s' if seconds else 'there already'}")
    print(f"{len(done)} module variants for sm_{args.arch} in {cache} ({compiled} compiled, "
          f"{len(done) - compiled} there already), {time.perf_counter() - t0:.0f} s in all")
    print(f"on the GPU machine: WARP_CACHE_PATH={cache.parent} (warp-lang {wp.config.version}, the same as here)")
    return 0


def train_cmd(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from wmimic import distributed as dist_mod
    from wmimic.checkpoint import load_checkpoint
    from wmimic.config import TrainConfig
    from wmimic.env import EnvConfig
    from wmimic.evaluation import device_check
    from wmimic.ppo import PPOConfig
    from wmimic.train import Runner

    if args.nproc and args.nproc > 1 and not dist_mod.launched():
        return dist_mod.launch_torchrun(args.nproc, args.argv)
    device = args.device or _default_device()
    device_check(device)
    cuda = device.startswith("cuda")
    motion = args.motion
    if motion is None:
        import wmimic
        from wmimic.mjcf import model_name
        from wmimic.motion import default_motion

        motion = default_motion(model_name(wmimic.load_mjcf(wmimic.character_file(args.model or ""))))
    stem = pathlib.Path(str(motion)).stem
    out = args.out or (f"runs/{stem}" if args.task == "none" else f"runs/{stem}_{args.task}")
    if args.resume:
        ckpt = load_checkpoint(pathlib.Path(out) / "last.pt", resumable=True)
        cfg = TrainConfig.from_dict(ckpt["config"])
        cfg = dataclasses.replace(cfg, out=out,  # where last.pt is now, also for a run folder moved since
                                  iterations=args.iterations if args.iterations is not None else
                                  0 if args.minutes is not None else cfg.iterations,
                                  minutes=args.minutes if args.minutes is not None else 0.0)
        if args.minutes is None and cfg.iterations <= ckpt["iteration"]:
            raise ValueError(f"{out}/last.pt is at iteration {ckpt['iteration']} already; give --iterations above "
                             f"it (or --minutes) to train on")
    else:
        num_envs = args.num_envs or (4096 if cuda else 64)
        env = EnvConfig(motion=motion, character=args.model or "", num_envs=num_envs, time_limit=args.time_limit,
                        physics=args.physics, residual=not args.absolute_targets, obs=args.obs,
                        fall_contacts=args.fall_contacts, root_rot_fail=args.root_rot_fail, task=args.task,
                        task_options=_task_options(args), terrain=args.terrain, terrain_levels=args.terrain_levels,
                        terrain_curriculum=args.terrain_curriculum,
                        imitation_weight=1.0 - args.task_weight, task_weight=args.task_weight)
        ppo = PPOConfig() if cuda else PPOConfig.cpu()
        iterations = args.iterations if args.iterations is not None else (0 if args.minutes else 40)
        cfg = TrainConfig(env=env, ppo=ppo, iterations=iterations, minutes=args.minutes or 0.0, seed=args.seed,
                          device=device, out=out, eval_every=args.eval_every, save_every=args.save_every, eval_envs=args.eval_envs,
                          eval_seconds=args.eval_seconds, matmul_precision=args.matmul_precision)
    print(f"wmimic train: motion {cfg.env.motion}, {cfg.env.num_envs} worlds on {cfg.device}, "
          f"{'until iteration ' + str(cfg.iterations) if cfg.iterations else f'{cfg.minutes:g} min'}, run {cfg.out}")
    group = dist_mod.Distributed(cfg.device) if dist_mod.launched() else None
    try:
        runner = Runner(cfg, resume=args.resume, distributed=group)
        if group is None or group.rank == 0:
            print(runner.describe())
        metrics = runner.learn(progress=not args.no_progress)
    finally:
        if group is not None:
            group.close()
    if group is not None and group.rank != 0:
        return 0
    print(json.dumps({k: (float(f"{v:.4g}") if isinstance(v, float) else v) for k, v in metrics.items()}))
    best = f", {cfg.out}/best.pt (the best evaluation)" if cfg.eval_every else ""
    print(f"checkpoints: {cfg.out}/last.pt{best}")
    if metrics.get("stopped") == "interrupted":
        saved = load_checkpoint(pathlib.Path(cfg.out) / "last.pt")["iteration"]
        print(f"wmimic train: interrupted; {cfg.out}/last.pt holds iteration {saved}. Continue with:\n"
              f"  wmimic train --out {cfg.out} --resume --iterations N   (or --minutes M)", file=sys.stderr)
        return 130
    return 0


def render_cmd(args: argparse.Namespace) -> int:
    from wmimic.render import render_in_subprocess

    kind, out = next((k, getattr(args, k)) for k in ("png", "mp4", "gif") if getattr(args, k))
    return render_in_subprocess(args.usd, kind, out, frame=args.frame, world=args.world, camera=args.camera,
                                width=args.width, height=args.height, progress=not args.no_progress)


def _world(text: str):
    if text == "all":
        return text
    return INDEX(text)


def export_bvh_cmd(args: argparse.Namespace) -> int:
    import wmimic
    from wmimic.bvh import export_bvh
    from wmimic.motion import default_motion
    from wmimic.playback import clip_qpos

    mjm = wmimic.load_mjcf(wmimic.character_file(args.model or ""))
    m = wmimic.put_model(mjm, device="cpu")
    motion = wmimic.load_motion(args.motion or default_motion(m.model_name), m)
    qpos = clip_qpos(m, motion, args.fps)
    export_bvh(mjm, qpos, 1.0 / args.fps, args.out)
    print(f"wrote {args.out}: {len(qpos)} frames at {args.fps:g} fps ({motion.duration:.3f} s of {motion.name}), "
          f"{m.nbody - 1} joints named as the bodies of {m.model_name!r}; metres, z up, x forward")
    return 0


def export_cmd(args: argparse.Namespace) -> int:
    from wmimic.checkpoint import export_policy

    res = export_policy(args.checkpoint, args.out)
    print(f"wrote {res['path']}: the policy of iteration {res['iteration']} ({res['env_steps']:,} samples), "
          f"{res['bytes'] / 1e6:.1f} MB; play it with wmimic play --checkpoint {res['path']} --usd OUT.usda")
    return 0


def plot_cmd(args: argparse.Namespace) -> int:
    from wmimic.plot import plot_runs

    res = plot_runs(args.run_dirs, args.out, smooth=args.smooth)
    runs = ", ".join(f"{k} ({n} iterations)" for k, n in res["iterations"].items())
    print(f"wrote {res['path']}: {', '.join(res['panels'])} of {runs}, against samples and wall-clock")
    return 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wmimic")
    except PackageNotFoundError:
        return "unknown (not installed)"


def eval_cmd(args: argparse.Namespace) -> int:
    import csv
    import json

    from wmimic.checkpoint import load_checkpoint
    from wmimic.evaluation import CLIP_COLUMNS, evaluate, evaluate_clips
    from wmimic.motion import clip_files

    motion = args.motion
    steering = False
    if motion is None:  # a policy of a library: the table of its clips
        env_cfg = load_checkpoint(args.checkpoint)["config"]["env"]
        spec = env_cfg["motion"]
        if os.path.isdir(spec) or spec.endswith(".toml") or len(clip_files(spec)) > 1:
            motion, steering = spec, env_cfg["task"] != "none"
    if motion is not None:
        table = evaluate_clips(args.checkpoint, clip_files(motion), episodes=args.episodes, device=args.device,
                               seconds=args.seconds, physics=args.physics)
        if steering:  # a task over the library (the heading task steering by speed): its episodes over all clips
            table["library"] = evaluate(args.checkpoint, episodes=args.episodes, device=args.device,
                                        seconds=args.seconds, physics=args.physics)
        out = pathlib.Path(args.json or pathlib.Path(args.checkpoint).with_suffix(".clips.json"))
        if out.suffix == ".csv":
            raise ValueError(f"--json {out}: the table's JSON file; its CSV goes beside it as {out.stem}.csv")
        table_csv = out.with_name(out.stem + ".csv")
        out.write_text(json.dumps(table, indent=2))
        with open(table_csv, "w", newline="") as f:
            writer = csv.DictWriter(f, CLIP_COLUMNS)
            writer.writeheader()
            writer.writerows([*table["rows"], table["mean"]])
        print(f"{'clip':<28} {'episodes':>8} {'falls':>6} {'norm. return':>12} {'body err heading':>16} "
              f"{'body err world':>14} {'root drift end':>14}")
        for r in [*table["rows"], table["mean"]]:
            print(f"{r['clip']:<28} {r['episodes']:>8} {r['falls']:>6} {r['normalized_return']:>12.3f} "
                  f"{r['body_pos_err_heading']:>14.3f} m {r['body_pos_err_world']:>12.3f} m "
                  f"{r['root_pos_err_final']:>12.3f} m")
        if steering:
            lib = table["library"]
            print(f"over the library with its task ({lib['task']}; {lib['episodes']} episodes, the goals changing clip): "
                  + ", ".join(f"{k} {v:.3f}" for k, v in lib.items()
                              if isinstance(v, float) and (k.startswith("goal_") or k in ("fall_rate",
                                                                                          "normalized_return"))))
        print(f"written to {out} and {table_csv}")
        return 0
    res = evaluate(args.checkpoint, episodes=args.episodes, device=args.device, seconds=args.seconds,
                   physics=args.physics)
    out = args.json or str(pathlib.Path(args.checkpoint).with_suffix(".eval.json"))
    with open(out, "w") as f:
        json.dump(res, f, indent=2)
    for k, v in res.items():
        if k != "episode_ends":
            print(f"{k:>27}: {v:.4f}" if isinstance(v, float) else f"{k:>27}: {v}")
    for line in res["episode_ends"]:
        print(f"  {line}")
    print(f"written to {out}")
    return 0


def check_cmd(args: argparse.Namespace) -> int:
    import json

    from wmimic.check import check, print_report

    res = check(args.model, worlds=args.worlds, steps=args.steps, seed=args.seed, device=args.device)
    print_report(res)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)
        print(f"written to {args.json}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wmimic", description="DeepMimic on NVIDIA Warp.")
    parser.add_argument("--version", action="version", version=f"wmimic {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, help):
        return sub.add_parser(name, help=help, description=help, formatter_class=_HelpFormatter)

    args_in = list(sys.argv[1:] if argv is None else argv)
    # the tasks (and torch with them) only for the commands that take their flags: the others start without them
    tasks = {}
    if next((a for a in args_in if not a.startswith("-")), None) in ("train", "play"):
        from wmimic.tasks import TASKS as tasks

    checkpoint_help = "RUN_DIR/best.pt or last.pt, an exported policy, or a shipped policy's name (walk)"

    p = command("play-motion", "play a motion clip through the batched kinematics and report on it")
    p.add_argument("--motion", default=None, help="shipped clip name (walk, stand, hinge_walk) or a .npz / DeepMimic "
                   "file (default: the character's shipped clip, walk for the humanoid)")
    p.add_argument("--model", default=None, help="MJCF file (default: the shipped humanoid)")
    p.add_argument("--seconds", type=POSITIVE, default=3.0, help="how long to play [s]")
    p.add_argument("--fps", type=POSITIVE, default=30.0, help="frames per second")
    p.add_argument("--num-envs", type=COUNT, default=4, help="worlds, each starting at a different clip phase")
    p.add_argument("--device", default=None, help="Warp device (cpu, cuda, cuda:0); Warp's default if omitted")
    p.add_argument("--usd", default=None, help="also write the playback to this .usda / .usdc file")
    p.set_defaults(func=play_motion)

    p = command("retarget", "retarget a BVH motion capture file onto the character as a wmimic clip, with a report")
    p.add_argument("--bvh", required=True, help="the BVH file, or a folder: every .bvh take in it")
    p.add_argument("--out", required=True, help="output clip (.npz; the report goes beside it as .retarget.json), or "
                   "with a folder as --bvh the output folder (a clip and report per take, and report.csv)")
    p.add_argument("--map", default="auto",
                   help="joint map: a shipped one (cmu, mixamo), a JSON file, or auto: the shipped map for the "
                        "character whose source joints the BVH file (a folder's first take) all has")
    p.add_argument("--units", default=None, help="metres per BVH unit, or m, cm, mm, inch, cmu (default: the map's)")
    p.add_argument("--model", default=None, help="MJCF character (default: the shipped humanoid)")
    p.add_argument("--start", type=_number(float, 0.0), default=0.0, help="start of the range [s]")
    p.add_argument("--end", type=POSITIVE, default=None, help="end of the range [s] (default: the end)")
    p.add_argument("--fps", type=POSITIVE, default=30.0, help="frame rate of the clip")
    p.add_argument("--loop", action="store_true", help="the clip loops (wrap): pick a range that closes a cycle")
    p.add_argument("--cycle", action="store_true",
                   help="within the range, pick the segment that closes best as a loop, and loop it")
    p.add_argument("--no-refine", action="store_true",
                   help="skip the gradient refinement through the kinematics (direct joint mapping only)")
    p.add_argument("--iterations", type=COUNT, default=300, help="refinement steps")
    p.add_argument("--foot-lock", action="store_true",
                   help="in the refinement, hold each foot where it stands in the direct solution (its stances: "
                        "runs of frames within 5 cm of the floor and slower than 1 m/s)")
    p.add_argument("--device", default=None, help="Warp device for the refinement (default: Warp's, CUDA if present)")
    p.set_defaults(func=retarget_cmd)

    p = command("play", "roll out a trained policy and write it to USD, with the reference as a ghost")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--checkpoint", help=checkpoint_help)
    g.add_argument("--list", action="store_true",
                   help="list the shipped policies: clip, task, where and how long each was trained, and its "
                        "training's last evaluation")
    p.add_argument("--usd", default=None, help="output .usda or .usdc file")
    p.add_argument("--mp4", default=None, help="also (or instead) a video of the rollout, as wmimic render makes")
    p.add_argument("--gif", default=None, help="the same as a GIF")
    p.add_argument("--num-envs", type=COUNT, default=1, help="worlds, laid out on a grid")
    p.add_argument("--seconds", type=POSITIVE, default=5.0, help="how long to play [s]")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: the run's, the CPU when it has no GPU)")
    p.add_argument("--width", type=COUNT, default=640, help="video width [pixels]")
    p.add_argument("--height", type=COUNT, default=480, help="video height [pixels]")
    p.add_argument("--no-progress", action="store_true", help="no progress bar while rendering")
    for cls in tasks.values():
        for flag, kw in cls.play_arguments().items():
            p.add_argument(flag, **{**kw, "default": argparse.SUPPRESS})
    p.set_defaults(func=play_cmd)

    p = command("train", "train a policy to imitate a clip with PPO")
    p.add_argument("--motion", default=None, help="shipped clip name or a clip file (default: the character's shipped "
                   "clip, the walk for the humanoid); or a library for one policy: a folder of clips, or clips "
                   "separated by commas (each world draws a clip, those that fail more more often)")
    p.add_argument("--model", default=None, help="MJCF character: a file or a shipped character's name (humanoid, "
                   "humanoid_hinge; default: the humanoid)")
    p.add_argument("--num-envs", type=COUNT, default=None, help="worlds (default: 64 on CPU, 4096 on CUDA)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda when present)")
    p.add_argument("--physics", choices=("auto", "warp", "mujoco"), default="auto",
                   help="who steps the physics: wmimic's Warp kernels or MuJoCo C (CPU only); auto: mujoco on CPU")
    p.add_argument("--absolute-targets", action="store_true",
                   help="DeepMimic's absolute PD targets instead of targets relative to the reference pose")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--iterations", type=COUNT, default=None,
                   help="PPO iterations to reach, counted from the run's start (default 40)")
    g.add_argument("--minutes", type=POSITIVE, default=None, help="wall-clock budget instead of iterations")
    p.add_argument("--time-limit", type=POSITIVE, default=20.0, help="longest episode [s]")
    p.add_argument("--terrain", default="", metavar="KIND,KIND,...",
                   help="imitate over terrain: sub-terrains (flat, stairs_up, stairs_down, gaps, beam, stones, "
                        "slope, rough), a row of tiles of rising difficulty each along the clip's way (default: the "
                        "flat floor)")
    p.add_argument("--terrain-levels", type=COUNT, default=5, help="tiles per sub-terrain (default: 5)")
    p.add_argument("--terrain-curriculum", action="store_true",
                   help="start every world on the easiest tile of its sub-terrain, one harder after an episode that "
                        "walked more than half its tile, one easier after a fall (the mean tile index is logged as "
                        "terrain_level); without it, each restart draws a tile at random")
    p.add_argument("--obs", choices=("tracking", "deepmimic"), default="tracking",
                   help="observation: DeepMimic's plus future reference frames as targets, or DeepMimic's alone")
    p.add_argument("--fall-contacts", type=_body_list, default=None, metavar="BODY,BODY,...",
                   help="bodies whose ground contact ends an episode as a fall, or none (default: the clip's; "
                        "DeepMimic clips get DeepMimic's per-skill set, others every body but the feet)")
    p.add_argument("--root-rot-fail", type=_on_off, default=None, metavar="{on,off}",
                   help="a fall when the root turns more than 90 degrees from the reference's (default: the clip's)")
    p.add_argument("--task", default="none", choices=sorted(tasks) or None,
                   help="goal on top of imitation (wmimic.tasks): none, heading (walk or run in a target "
                        "direction), strike (hit a target with a hand or foot), ...")
    p.add_argument("--task-weight", type=_number(float, 0.0), default=0.3,
                   help="w_G of the reward r = (1 - w_G) r_imitation + w_G r_task, with a task")
    for _, _, flag, kw in _task_flags(tasks):
        p.add_argument(flag, **kw)
    p.add_argument("--eval-every", type=INDEX, default=50,
                   help="iterations between the evaluations that pick best.pt (and after the last); 0: none")
    p.add_argument("--save-every", type=COUNT, default=1,
                   help="iterations between writes of last.pt (and after the last iteration, or a stop); more than 1 "
                        "saves about 5%% of a GPU iteration, and a crash loses the iterations since the last write")
    p.add_argument("--eval-envs", type=COUNT, default=16, help="episodes of each evaluation, from fixed phases")
    p.add_argument("--eval-seconds", type=POSITIVE, default=10.0, help="length of the evaluation episodes [s]")
    p.add_argument("--seed", type=INDEX, default=0, help="random seed of the policy, the worlds and the updates")
    p.add_argument("--matmul-precision", choices=("highest", "high", "medium"), default="highest",
                   help="float32 matrix products of the networks: high allows TF32 tensor cores on CUDA, highest "
                        "keeps full float32")
    p.add_argument("--out", default=None, help="run directory (default runs/MOTION)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last.pt")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--nproc", type=COUNT, default=None,
                   help="processes (GPUs) for data-parallel training, launched through torchrun")
    p.set_defaults(func=train_cmd)

    p = command("render", "render a USD file written by play or play-motion: a frame to PNG, or a video (MP4, GIF)")
    p.add_argument("--usd", required=True, help="a file written by play or play-motion")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--png", help="one frame (--frame) to this PNG file")
    g.add_argument("--mp4", help="every frame, at the file's frame rate, to this MP4 (H.264) file")
    g.add_argument("--gif", help="every frame, at the file's frame rate, to this GIF file")
    p.add_argument("--frame", type=INDEX, default=0, help="time code, with --png")
    p.add_argument("--world", type=_world, default=0, help="which world of the grid, or all")
    p.add_argument("--camera", choices=("follow", "fixed"), default="follow",
                   help="follow the character, or look at its whole track from one place")
    p.add_argument("--width", type=COUNT, default=640, help="image width [pixels]")
    p.add_argument("--height", type=COUNT, default=480, help="image height [pixels]")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=render_cmd)

    p = command("eval", "evaluate a checkpoint deterministically and write the metrics as JSON")
    p.add_argument("--checkpoint", required=True, help=checkpoint_help)
    p.add_argument("--episodes", type=COUNT, default=16, help="episodes (one per world)")
    p.add_argument("--seconds", type=POSITIVE, default=None, help="episode length [s] (default: the run's limit)")
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: the run's, the CPU when it has no GPU)")
    p.add_argument("--json", default=None, help="output file (default: CHECKPOINT.eval.json)")
    p.add_argument("--physics", choices=("auto", "warp", "mujoco"), default=None,
                   help="who steps the physics (default: the run's; auto is MuJoCo C on the CPU)")
    p.add_argument("--motion", default=None, metavar="CLIPS",
                   help="evaluate on these clips instead of the run's, one after another, as a table: a folder of "
                        "clips, or clip files and shipped names separated by commas (written as JSON and CSV); a "
                        "policy trained on a library gets the table of its clips without it")
    p.set_defaults(func=eval_cmd)

    p = command("plot", "plot the learning curves of one or more run directories (their metrics.csv)")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR", help="run directories of wmimic train")
    p.add_argument("--out", default="curves.png", help="output image (.png, .svg or .pdf)")
    p.add_argument("--smooth", type=COUNT, default=1, help="average each curve over this many iterations")
    p.set_defaults(func=plot_cmd)

    p = command("export-bvh", "write a clip as a BVH file (joints named as the character's bodies), to view it or "
                "retarget it onto another character")
    p.add_argument("--motion", default=None, help="shipped clip name or a clip file (default: the character's clip)")
    p.add_argument("--model", default=None, help="the clip's character: a file or a shipped name (default: humanoid)")
    p.add_argument("--out", required=True, help="output .bvh file")
    p.add_argument("--fps", type=POSITIVE, default=30.0, help="frame rate of the file")
    p.set_defaults(func=export_bvh_cmd)

    p = command("export", "write a run's policy alone (actor and normalizer, a few MB) for play and eval")
    p.add_argument("--checkpoint", required=True, help="RUN_DIR/best.pt or last.pt")
    p.add_argument("--out", required=True, help="output .pt file")
    p.set_defaults(func=export_cmd)

    p = command("precompile", "compile the CUDA binaries of every kernel module a training, evaluation or step "
                "benchmark loads into a Warp kernel cache, on a machine without a GPU (NVRTC); a GPU machine given "
                "that cache (WARP_CACHE_PATH) compiles nothing")
    p.add_argument("--arch", type=COUNT, default=90, help="CUDA compute capability, as 90 for H100 and H200")
    p.add_argument("--model", type=lambda t: tuple(n.strip() for n in t.split(",") if n.strip()),
                   default=("humanoid", "humanoid_hinge"), metavar="NAME,NAME,...",
                   help="shipped characters whose per-size kernels to compile")
    p.add_argument("--cache", default=None,
                   help="kernel cache folder to fill, as WARP_CACHE_PATH names one (default: Warp's, here)")
    p.set_defaults(func=precompile_cmd)

    p = command("check", "load a character's MJCF as wmimic does (or say what it refuses), list what it built, and "
                "step it beside MuJoCo")
    p.add_argument("--model", required=True, help="MJCF file or a shipped character's name (humanoid, humanoid_hinge)")
    p.add_argument("--worlds", type=COUNT, default=8, help="worlds stepped beside MuJoCo")
    p.add_argument("--steps", type=COUNT, default=500, help="steps")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial velocities and controls")
    p.add_argument("--device", default=None, help="Warp device (cpu, cuda); Warp's default if omitted")
    p.add_argument("--json", default=None, help="also write the report to this JSON file")
    p.set_defaults(func=check_cmd)

    args = parser.parse_args(args_in)
    args.argv = args_in

    from wmimic.render import RenderError
    from wmimic.checkpoint import TrainingError

    try:
        return args.func(args)
    except (FileNotFoundError, ValueError, TrainingError, RenderError) as e:
        print(f"wmimic {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wmimic {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""Steps per second of wmimic.step with terrain boxes (wmimic/terrain.py) against the flat floor, on one device:
the humanoid standing (its MJCF pose) on rough ground of a given number of boxes (``--boxes 0,10,100,1000``), and
the largest qpos difference from mj_step after the timed steps. From ``BROADPHASE_MIN_BOXES`` boxes on the
broadphase (wmimic.collision_driver.broadphase_layout) gives each character geom candidate slots for the boxes near
it, so the contact slots and the cost stop growing with the terrain's size; below it every character geom is a
pair with every box."""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import warp as wp

import wmimic
from wmimic.terrain import add_terrain, tile_boxes


def rough_boxes(n: int):
    """``n`` boxes of rough ground (2 to 4 cm high), the first ones under the character."""
    boxes = []
    level, col = 0.0, 0
    while len(boxes) < n:
        boxes += tile_boxes("rough", -1.5 + 3.0 * col, -1.5, level, (3.0, 3.0), np.random.default_rng(col))
        col += 1
    return boxes[:n]


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--boxes", default="0,10,100,1000,10000")
    p.add_argument("--worlds", type=int, default=16)
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--device", default=None)
    args = p.parse_args()
    device = args.device or ("cuda" if wp.is_cuda_available() else "cpu")
    print(f"device {device}, {args.worlds} worlds, {args.steps} steps")
    print(f"{'boxes':>6} {'broadphase':>10} {'contact slots':>13} {'steps/s':>12} {'vs flat':>8} {'qpos vs mj_step':>16}")
    flat = None
    for n in (int(v) for v in args.boxes.split(",")):
        boxes = rough_boxes(n)
        mjm = add_terrain(wmimic.character_file(""), boxes) if n else wmimic.load_mjcf(wmimic.character_file(""))
        mjd = mujoco.MjData(mjm)
        mjd.qpos[:] = mjm.qpos0
        mjd.qpos[2] += 0.045
        m = wmimic.put_model(mjm, device=device)
        d = wmimic.make_data(m, args.worlds)
        d.qpos.assign(np.tile(mjd.qpos, (args.worlds, 1)))
        wmimic.step(m, d)  # compile and load
        for _ in range(1):
            mujoco.mj_step(mjm, mjd)
        wp.synchronize()
        t0 = time.perf_counter()
        for _ in range(args.steps):
            wmimic.step(m, d)
        wp.synchronize()
        rate = args.worlds * args.steps / (time.perf_counter() - t0)
        for _ in range(args.steps):
            mujoco.mj_step(mjm, mjd)
        err = float(np.abs(d.qpos.numpy()[0] - mjd.qpos).max())
        flat = rate if flat is None else flat
        print(f"{n:>6} {'yes' if m.ncand else 'no':>10} {m.nconmax:>13} {rate:>12,.0f} {rate / flat:>8.2f} {err:>16.1e}")


if __name__ == "__main__":
    main()

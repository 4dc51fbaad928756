"""Authoring of the clips that wmimic ships (``motions/``): a standing pose and a synthesized walking cycle.

Run ``python tools/synth.py`` to regenerate them. The walk is built procedurally for the humanoid: the pelvis
moves forward at constant speed with a small vertical bob, each foot follows a stance/swing trajectory that
stays flat on the ground during stance, and two-link inverse kinematics in the sagittal plane gives hip pitch,
knee and ankle angles; the arms swing against the legs.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from wmimic import quat
from wmimic.character import character_path
from wmimic.motion import Motion, save_motion

THIGH = 0.421546
"""Hip to knee [m] (DeepMimic humanoid3d)."""
SHIN = 0.40987
"""Knee to ankle [m]."""
ANKLE_HEIGHT = 0.05
"""Ankle above the sole of a flat foot [m]."""
HIP_Y = 0.084887
"""Lateral hip offset from the pelvis [m]."""


def _qadr(mjm: mujoco.MjModel, joint: str) -> int:
    return int(mjm.jnt_qposadr[mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def _pitch(angle: np.ndarray) -> np.ndarray:
    """Rotation about +y (pitch) as w, x, y, z quaternions."""
    return quat.exp(np.stack([0 * angle, angle, 0 * angle], axis=-1))


def _leg_ik(dx: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip pitch, knee angle and ankle pitch [rad] that put the ankle at (dx, dz) from the hip, foot flat.

    Pitch is about +y (a positive pitch swings the leg backwards); the knee hinge turns about -y and flexes with
    negative angles, as in the humanoid.
    """
    d = np.clip(np.hypot(dx, dz), 0.2, THIGH + SHIN - 1e-4)
    inner = np.arccos(np.clip((THIGH**2 + SHIN**2 - d**2) / (2 * THIGH * SHIN), -1, 1))
    knee = -(np.pi - inner)
    gamma = np.arctan2(-dx, -dz)
    delta = np.arccos(np.clip((THIGH**2 + d**2 - SHIN**2) / (2 * THIGH * d), -1, 1))
    hip = gamma - delta
    ankle = knee - hip
    return hip, knee, ankle


def stand(mjm: mujoco.MjModel, seconds: float = 1.0, fps: float = 30.0) -> Motion:
    """The humanoid standing still in its MJCF pose (feet flat on the floor)."""
    n = int(round(seconds * fps)) + 1
    return Motion(
        qpos=np.tile(mjm.qpos0, (n, 1)),
        frame_times=np.arange(n) / fps,
        loop="wrap",
        source="tools/synth.py stand: the humanoid's MJCF pose held still",
        character="humanoid",
    )


def walk(mjm: mujoco.MjModel, speed: float = 0.8, period: float = 1.0, fps: float = 30.0) -> Motion:
    """One gait cycle (two steps) of walking along +x at ``speed`` [m/s], ``period`` [s] per cycle."""
    n = int(round(period * fps)) + 1
    t = np.linspace(0.0, period, n)
    phase = t / period
    stride = speed * period
    pelvis_z = 0.82 + 0.01 * np.cos(4 * np.pi * phase)
    pelvis_x = speed * t
    qpos = np.tile(mjm.qpos0, (n, 1))
    qpos[:, 0] = pelvis_x
    qpos[:, 2] = pelvis_z
    qpos[:, 3:7] = _pitch(0.05 + 0 * t)
    duty = 0.6
    for side, offset in (("right", 0.0), ("left", 0.5)):
        ph = (phase + offset) % 1.0
        # The foot is planted during stance and swings one stride forward during swing.
        stance = ph < duty
        s = np.where(stance, 0.0, (ph - duty) / (1 - duty))
        plant_x = pelvis_x - speed * ph * period + 0.5 * stride * duty
        foot_x = plant_x + np.where(stance, 0.0, stride * (0.5 - 0.5 * np.cos(np.pi * s)))
        lift = np.where(stance, 0.0, 0.07 * np.sin(np.pi * s))
        dx = foot_x - pelvis_x
        dz = (ANKLE_HEIGHT + lift) - pelvis_z
        hip, knee, ankle = _leg_ik(dx, dz)
        qpos[:, _qadr(mjm, f"{side}_hip") : _qadr(mjm, f"{side}_hip") + 4] = _pitch(hip - 0.05)
        qpos[:, _qadr(mjm, f"{side}_knee")] = knee
        qpos[:, _qadr(mjm, f"{side}_ankle") : _qadr(mjm, f"{side}_ankle") + 4] = _pitch(ankle)
        arm = 0.35 * np.sin(2 * np.pi * (phase + offset + 0.5) + np.pi / 2)
        qpos[:, _qadr(mjm, f"{side}_shoulder") : _qadr(mjm, f"{side}_shoulder") + 4] = _pitch(-arm)
        qpos[:, _qadr(mjm, f"{side}_elbow")] = 0.3 + 0.15 * np.sin(2 * np.pi * (phase + offset + 0.5))
    return Motion(
        qpos=qpos,
        frame_times=t,
        loop="wrap",
        source=f"tools/synth.py walk: procedural gait, {speed} m/s, {period} s cycle, leg inverse kinematics",
        character="humanoid",
    )


def main():
    mjm = mujoco.MjModel.from_xml_path(character_path("humanoid"))
    folder = os.path.join(os.path.dirname(character_path("humanoid")), os.pardir, "motions")
    for name, motion in (("stand", stand(mjm)), ("walk", walk(mjm))):
        path = os.path.normpath(os.path.join(folder, f"{name}.npz"))
        save_motion(motion, path)
        print(f"wrote {path}: {motion.nframe} frames, {motion.duration:.3f} s, loop {motion.loop}")


if __name__ == "__main__":
    main()

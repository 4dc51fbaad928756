"""wmimic: DeepMimic on NVIDIA Warp.

The public API mirrors MuJoCo's: :func:`put_model` and :func:`make_data` build the device model and batched data,
and each pipeline stage is a function of ``(m, d)`` named as MuJoCo's.
"""

from __future__ import annotations

from wmimic._warp_init import init_warp

init_warp()

from wmimic.collision_driver import collision
from wmimic.constraint import fwd_constraint, make_constraint, tendon
from wmimic.control import control_step, mujoco_pd_ctrl, pd_control
from wmimic.forward import (
    crb,
    euler,
    factor_m,
    factor_solve_m,
    forward,
    fwd_acceleration,
    fwd_actuation,
    passive,
    rne,
    solve_m,
    step,
)
from wmimic.character import character_file, character_path
from wmimic.io import make_data, put_model
from wmimic.mjcf import load_mjcf
from wmimic.motion import Motion, MotionError, load_motion, save_motion
from wmimic.reference import reference_state
from wmimic.reward import imitation_reward, pose_metrics, reward_buffers
from wmimic.smooth import com_pos, com_vel, kinematics
from wmimic.types import Data, Model

__all__ = [
    "Data",
    "Model",
    "Motion",
    "MotionError",
    "character_file",
    "character_path",
    "crb",
    "euler",
    "factor_m",
    "factor_solve_m",
    "forward",
    "fwd_acceleration",
    "fwd_actuation",
    "passive",
    "rne",
    "solve_m",
    "step",
    "collision",
    "com_pos",
    "fwd_constraint",
    "make_constraint",
    "control_step",
    "mujoco_pd_ctrl",
    "pd_control",
    "com_vel",
    "imitation_reward",
    "kinematics",
    "load_mjcf",
    "load_motion",
    "make_data",
    "pose_metrics",
    "put_model",
    "reference_state",
    "reward_buffers",
    "save_motion",
    "tendon",
]

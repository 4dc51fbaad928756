"""Characters: the shipped MJCF files, and what an MJCF says about its character beyond MuJoCo's physics.

DeepMimic's numbers ride in each body's ``user`` field (:data:`NUSER_BODY`); a model without them gets defaults
from its tree and its default pose.
"""

from __future__ import annotations

import importlib.resources
import os

import mujoco
import numpy as np

from wmimic.poses import body_geoms, lowest_point

NUSER_BODY = 5
"""Character numbers in each body's ``user`` field: kp, kd, diff_weight, end_effector, fall_contact."""

STANDING_TOLERANCE = 0.02
"""A body stands on the floor in the default pose when its lowest geom point is within this [m] of the character's
lowest point (:func:`standing_bodies`)."""


def character_path(name: str = "humanoid") -> str:
    """Path of a shipped MJCF character (``characters/NAME.xml``)."""
    path = importlib.resources.files("wmimic.characters") / f"{name}.xml"
    if not path.is_file():
        shipped = sorted(p.name[:-4] for p in importlib.resources.files("wmimic.characters").iterdir()
                         if p.name.endswith(".xml"))
        raise FileNotFoundError(f"no shipped character {name!r}; expected one of {shipped}")
    return str(path)


def character_file(name_or_path: str | os.PathLike = "") -> str:
    """The MJCF file of a character: a path to an existing file, or the name of a shipped character
    (``humanoid``, ``humanoid_hinge``); empty: the shipped humanoid."""
    text = os.fspath(name_or_path)
    if not text:
        return character_path("humanoid")
    if os.path.isfile(text):
        return text
    if os.sep not in text and not text.endswith(".xml"):
        return character_path(text)
    raise FileNotFoundError(f"{text}: no such MJCF file")


def character_data(mjm: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Per-body character numbers (nbody,) each: ``kp`` [N m/rad], ``diffweight``, ``endeff`` and ``fallcontact``
    (0 or 1), from ``body_user`` or, for a model without them, defaults.

    Defaults: diff_weight 1 for every body with a joint, end effectors are the leaf bodies, no PD gains (such a model
    is driven through position actuators, see :func:`wmimic.control.actuator_layout`), and the fall set is every
    body but those that stand on the floor in the default pose (:func:`standing_bodies`); none for a model without a
    free joint. The kd column is not read: a character's kd is its joints' MJCF ``damping``.
    """
    if mjm.nuser_body >= NUSER_BODY:
        user = np.asarray(mjm.body_user[:, :NUSER_BODY], dtype=np.float64)
        return {
            "kp": user[:, 0],
            "diffweight": user[:, 2],
            "endeff": (user[:, 3] > 0.5).astype(np.int32),
            "fallcontact": (user[:, 4] > 0.5).astype(np.int32),
        }
    has_child = np.zeros(mjm.nbody, dtype=bool)
    has_child[mjm.body_parentid[1:]] = True
    leaf = ~has_child
    leaf[0] = False
    fall = np.zeros(mjm.nbody, dtype=np.int32)
    if np.any(np.asarray(mjm.jnt_type) == int(mujoco.mjtJoint.mjJNT_FREE)):
        fall[1:] = 1
        fall[standing_bodies(mjm)] = 0
    return {
        "kp": np.zeros(mjm.nbody),
        "diffweight": (mjm.body_jntnum > 0).astype(np.float64),
        "endeff": leaf.astype(np.int32),
        "fallcontact": fall,
    }


def ground_height(mjm: mujoco.MjModel) -> float:
    """Height [m] of the first plane geom of the world body (the floor); 0 without one."""
    for g in range(mjm.ngeom):
        if mjm.geom_type[g] == int(mujoco.mjtGeom.mjGEOM_PLANE) and mjm.geom_bodyid[g] == 0:
            return float(mjm.geom_pos[g, 2])
    return 0.0


def standing_bodies(mjm: mujoco.MjModel) -> np.ndarray:
    """The bodies (indices) whose geoms reach within :data:`STANDING_TOLERANCE` of the character's lowest point in
    the default pose ``qpos0``: a humanoid's feet, when its MJCF stands it on the floor."""
    d = mujoco.MjData(mjm)
    mujoco.mj_kinematics(mjm, d)
    g = body_geoms(mjm)
    if not len(g):
        return np.zeros(0, dtype=int)
    low = lowest_point(np.asarray(mjm.geom_type)[g], np.asarray(mjm.geom_size)[g], d.geom_xpos[g],
                       d.geom_xmat.reshape(-1, 3, 3)[g])
    return np.unique(np.asarray(mjm.geom_bodyid)[g][low <= low.min() + STANDING_TOLERANCE])

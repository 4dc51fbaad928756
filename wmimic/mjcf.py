"""MJCF files in: MuJoCo compiles them, and errors and reports name their elements as the MJCF does."""

from __future__ import annotations

import os

import mujoco


def load_mjcf(path: str | os.PathLike) -> mujoco.MjModel:
    """Compiles an MJCF file with MuJoCo, with an error that names the file when it cannot."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such MJCF file")
    try:
        return mujoco.MjModel.from_xml_path(path)
    except ValueError as e:
        raise ValueError(f"{path}: MuJoCo could not compile this MJCF: {e}") from e


def model_name(mjm: mujoco.MjModel) -> str:
    """The model's name (``<mujoco model="...">``), which leads ``mjModel.names``."""
    return bytes(mjm.names).split(b"\0", 1)[0].decode()


def element_name(mjm: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    """An element's MJCF name, or ``#i`` for an unnamed one: how errors and reports name a joint, geom or body."""
    return mujoco.mj_id2name(mjm, obj, int(i)) or f"#{i}"


def geom_type_name(geom_type: int) -> str:
    """How errors and reports name a geom type: MuJoCo's, lower case (``sphere``, ``box``)."""
    return mujoco.mjtGeom(int(geom_type)).name[7:].lower()


def element_names(mjm: mujoco.MjModel, obj: mujoco.mjtObj, n: int) -> list[str]:
    """The MJCF names of the first ``n`` elements of a kind, "" for unnamed ones."""
    return [mujoco.mj_id2name(mjm, obj, i) or "" for i in range(n)]

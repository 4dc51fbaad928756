"""Building a :class:`Model` from a MuJoCo ``MjModel`` and allocating :class:`Data`.

:func:`put_model` checks the model (:mod:`wmimic.support`), then calls one builder per stage; each layout lives beside
its stage: actuation and PD control in :mod:`wmimic.control`, geom pairs in :mod:`wmimic.collision_driver`, tendons,
constraint rows and the solver's Hessian pattern in :mod:`wmimic.constraint`, the character's numbers in
:mod:`wmimic.character`.
"""

from __future__ import annotations

import mujoco
import numpy as np
import warp as wp

from wmimic.character import character_data, ground_height
from wmimic.collision_driver import broadphase_layout, pair_fields, pair_layout
from wmimic.constraint import constraint_layout, dof_mask, dof_pairs, tendon_layout
from wmimic.control import actuator_layout
from wmimic.mjcf import element_names, model_name
from wmimic.support import check_model
from wmimic.types import Data, Model, data_fields, farray, iarray


def _quat_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo's w, x, y, z quaternions as Warp's x, y, z, w."""
    return np.ascontiguousarray(np.asarray(q)[..., [1, 2, 3, 0]])


def _sizes(mjm: mujoco.MjModel) -> dict:
    """Sizes, names and the physics options the kernels take as scalars."""
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit
    return {
        "nq": mjm.nq,
        "nv": mjm.nv,
        "nbody": mjm.nbody,
        "njnt": mjm.njnt,
        "ngeom": mjm.ngeom,
        "nu": mjm.nu,
        "ntree": int(mjm.ntree),
        "model_name": model_name(mjm),
        "body_names": element_names(mjm, mujoco.mjtObj.mjOBJ_BODY, mjm.nbody),
        "jnt_names": element_names(mjm, mujoco.mjtObj.mjOBJ_JOINT, mjm.njnt),
        "geom_names": element_names(mjm, mujoco.mjtObj.mjOBJ_GEOM, mjm.ngeom),
        "opt_timestep": float(mjm.opt.timestep),
        "opt_gravity": wp.vec3(*mjm.opt.gravity),
        "opt_iterations": int(mjm.opt.iterations),
        "opt_tolerance": float(mjm.opt.tolerance),
        "opt_ls_iterations": int(mjm.opt.ls_iterations),
        "opt_ls_tolerance": float(mjm.opt.ls_tolerance),
        "solver_cg": mjm.opt.solver == int(mujoco.mjtSolver.mjSOL_CG),
        "disable_warmstart": bool(flags & dsbl.mjDSBL_WARMSTART),
        "disable_island": bool(flags & dsbl.mjDSBL_ISLAND),
        "disable_gravity": bool(flags & dsbl.mjDSBL_GRAVITY),
        "disable_spring": bool(flags & dsbl.mjDSBL_SPRING),
        "disable_damper": bool(flags & dsbl.mjDSBL_DAMPER),
        "disable_clampctrl": bool(flags & dsbl.mjDSBL_CLAMPCTRL),
        "disable_actuation": bool(flags & dsbl.mjDSBL_ACTUATION),
        "implicit_damping": bool(np.any(mjm.dof_damping > 0))
        and not flags & (dsbl.mjDSBL_EULERDAMP | dsbl.mjDSBL_DAMPER),
        "implicitfast": int(mjm.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST),
    }


def _tree(mjm: mujoco.MjModel, mask: np.ndarray, device: str) -> dict:
    """The kinematic tree and its inertias: bodies, joints, dofs and geoms, the level order of the recursions and
    the ancestor pairs of the mass matrix."""
    parent = np.asarray(mjm.body_parentid)
    treeend = np.arange(1, mjm.nbody + 1)
    for b in range(mjm.nbody - 1, 0, -1):
        treeend[parent[b]] = max(treeend[parent[b]], treeend[b])
    depth = np.zeros(mjm.nbody, dtype=np.int32)
    for b in range(1, mjm.nbody):
        depth[b] = depth[parent[b]] + 1
    level = np.argsort(depth, kind="stable").astype(np.int32)
    levels = tuple((int(np.searchsorted(depth[level], k)), int(np.sum(depth == k))) for k in range(depth.max() + 1))
    subtree = [[] for _ in range(mjm.nbody)]  # each body's subtree (itself included), ascending; none for the world
    for b in range(1, mjm.nbody):
        a = b
        while a > 0:
            subtree[a].append(b)
            a = parent[a]
    subtree_num = np.array([len(x) for x in subtree], dtype=np.int32)
    m_pairs = dof_pairs(mjm)
    return {
        "qpos0": farray(mjm.qpos0, device),
        "qpos_spring": farray(mjm.qpos_spring, device),
        "body_parentid": iarray(parent, device),
        "body_levels": levels,
        "body_level": iarray(level, device),
        "body_rootid": iarray(mjm.body_rootid, device),
        "body_treeend": iarray(treeend, device),
        "body_jntadr": iarray(mjm.body_jntadr, device),
        "body_jntnum": iarray(mjm.body_jntnum, device),
        "body_dofadr": iarray(mjm.body_dofadr, device),
        "body_dofnum": iarray(mjm.body_dofnum, device),
        "body_dofmask": iarray(mask, device),
        "body_pos": farray(mjm.body_pos, device, wp.vec3),
        "body_quat": farray(_quat_xyzw(mjm.body_quat), device, wp.quat),
        "body_ipos": farray(mjm.body_ipos, device, wp.vec3),
        "body_iquat": farray(_quat_xyzw(mjm.body_iquat), device, wp.quat),
        "body_mass": farray(mjm.body_mass, device),
        "body_subtreemass": farray(mjm.body_subtreemass, device),
        "body_inertia": farray(mjm.body_inertia, device, wp.vec3),
        "jnt_type": iarray(mjm.jnt_type, device),
        "jnt_qposadr": iarray(mjm.jnt_qposadr, device),
        "jnt_dofadr": iarray(mjm.jnt_dofadr, device),
        "jnt_bodyid": iarray(mjm.jnt_bodyid, device),
        "jnt_pos": farray(mjm.jnt_pos, device, wp.vec3),
        "jnt_axis": farray(mjm.jnt_axis, device, wp.vec3),
        "jnt_stiffness": farray(mjm.jnt_stiffness, device),
        "jnt_range": farray(mjm.jnt_range, device, wp.vec2),
        "jnt_margin": farray(mjm.jnt_margin, device),
        "dof_bodyid": iarray(mjm.dof_bodyid, device),
        "dof_treeid": iarray(np.asarray(mjm.dof_treeid) if mjm.nv else np.zeros(1), device),
        "dof_armature": farray(mjm.dof_armature, device),
        "dof_damping": farray(mjm.dof_damping, device),
        "geom_type": iarray(mjm.geom_type, device),
        "geom_bodyid": iarray(mjm.geom_bodyid, device),
        "geom_pos": farray(mjm.geom_pos, device, wp.vec3),
        "geom_quat": farray(_quat_xyzw(mjm.geom_quat), device, wp.quat),
        "geom_size": farray(mjm.geom_size, device, wp.vec3),
        "body_subtree_num": iarray(subtree_num, device),
        "body_subtree_adr": iarray(np.cumsum(subtree_num) - subtree_num, device),
        "body_subtree": iarray([b for x in subtree for b in x], device),
        "m_pair_i": iarray([i for i, _ in m_pairs], device),
        "m_pair_j": iarray([j for _, j in m_pairs], device),
    }


def _character(mjm: mujoco.MjModel, char: dict[str, np.ndarray], device: str) -> dict:
    """The character's per-body numbers ``char`` (:func:`wmimic.character.character_data`) and the floor height."""
    return {
        "body_diffweight": farray(char["diffweight"], device),
        "body_endeff": iarray(char["endeff"], device),
        "body_kp": farray(char["kp"], device),
        "body_fallcontact": iarray(char["fallcontact"], device),
        "ground_height": ground_height(mjm),
    }


HOST_FIELDS = ("jnt_type", "jnt_qposadr", "jnt_dofadr", "jnt_bodyid", "jnt_actadr", "dof_motor", "dof_servo",
               "con_geom1", "con_geom2", "con_efcadr", "con_dim", "efc_type")
"""The integer Model fields copied to ``Model.host``, for orchestration code that must not read the device."""


def put_model(mjm: mujoco.MjModel, device: str | None = None) -> Model:
    """Copies the constants of a compiled MuJoCo model to a Warp device.

    Args:
      mjm: the compiled model (``mujoco.MjModel``).
      device: Warp device ("cpu", "cuda", "cuda:0"); Warp's default device when None.

    Returns:
      The :class:`Model`, its arrays on ``device``.

    Raises:
      ValueError: for model features wmimic does not support, naming the model element and option
        (:func:`wmimic.support.check_model`).
    """
    device = str(wp.get_device(device))
    check_model(mjm)
    mask = dof_mask(mjm)
    fields = _sizes(mjm)
    fields.update(_tree(mjm, mask, device))
    fields.update(actuator_layout(mjm, device))
    pairs, bp = broadphase_layout(mjm, pair_layout(mjm))
    fields.update(pair_fields(pairs, bp, device))
    tendons, ten_dofs = tendon_layout(mjm, mask, device)
    fields.update(tendons)
    fields.update(constraint_layout(mjm, pairs, mask, ten_dofs, device))
    char = character_data(mjm)
    fields.update(_character(mjm, char, device))
    host = {k: fields[k].numpy().copy() for k in HOST_FIELDS}
    host.update(qpos0=np.asarray(mjm.qpos0, dtype=np.float64), body_mass=np.asarray(mjm.body_mass, dtype=np.float64),
                body_diffweight=char["diffweight"])
    side_stream = wp.Stream(device) if wp.get_device(device).is_cuda else None
    return Model(device=device, side_stream=side_stream, host=host, **fields)


def make_data(m: Model, nworld: int = 1, requires_grad: bool = False) -> Data:
    """Allocates Data for ``nworld`` worlds, with ``qpos = qpos0`` and everything else zero.

    Args:
      m: the model.
      nworld: number of worlds.
      requires_grad: allocate gradient buffers, for ``wp.Tape``.

    Returns:
      The :class:`Data`, its arrays on ``m.device`` with a leading ``nworld`` axis.
    """
    if nworld < 1:
        raise ValueError(f"nworld must be at least 1, got {nworld}")
    fields = {}
    for name, (shape, dtype) in data_fields(m, nworld).items():
        fields[name] = wp.zeros(shape, dtype=dtype, device=m.device, requires_grad=requires_grad)
    fields["qpos"].assign(np.tile(m.host["qpos0"], (nworld, 1)))
    return Data(nworld=nworld, **fields)

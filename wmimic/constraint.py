"""Tendons, constraint construction and the constraint solver, stage by stage as MuJoCo's (mj_tendon,
mj_makeConstraint with mj_referenceConstraint, mj_fwdConstraint), and their layouts: the tendons' dofs, the
constraint rows and the solver's Hessian pattern. Kernels: kernels/constraint.py, kernels/island.py,
kernels/solver.py.

The solver loop is ``wp.capture_while`` on a device flag: on CUDA it is a conditional node of the captured graph
(no host synchronization), on the CPU a loop that reads the flag.
"""

from __future__ import annotations

import enum

import mujoco
import numpy as np
import warp as wp
import warp._src.context as _wp_context

from wmimic.kernels import constraint as _c
from wmimic.kernels import dynamics as _dyn
from wmimic.kernels import island as _isl
from wmimic.kernels import solver as _sol
from wmimic.kernels.constraint import vec5
from wmimic.kernels.math import JointType
from wmimic.types import Data, Model, farray, iarray


def tendon(m: Model, d: Data):
    """As mj_tendon: ``ten_length`` and ``ten_J`` of every tendon; needs kinematics and com_pos."""
    if m.ntendon == 0:
        return
    wp.launch(_c.tendon, dim=(d.nworld, m.ntendon),
              inputs=[m.tendon_adr, m.tendon_num, m.wrap_type, m.wrap_qposadr, m.wrap_dofadr, m.wrap_body,
                      m.wrap_local, m.wrap_coef, m.body_rootid, m.body_dofmask, m.ten_dofadr, m.ten_dofnum, m.ten_dof,
                      d.qpos, d.xpos, d.xmat, d.subtree_com, d.cdof],
              outputs=[d.ten_length, d.ten_J], device=m.device)


def make_constraint(m: Model, d: Data):
    """As mj_makeConstraint and mj_referenceConstraint: ``efc_J``, ``efc_pos``, ``efc_margin``, ``efc_R``,
    ``efc_D``, ``efc_aref`` and ``nefc``; needs :func:`wmimic.collision_driver.collision`, com_pos and qvel."""
    if m.njmax == 0:
        return
    if m.nlimit:
        wp.launch(_c.limit_rows, dim=(d.nworld, m.nlimit, 3),
                  inputs=[m.lim_jnt, m.lim_side, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, m.jnt_range, m.jnt_margin,
                          d.qpos],
                  outputs=[d.efc_J, d.efc_pos, d.efc_margin, d.efc_active], device=m.device)
    if m.ntendonlimit:
        wp.launch(_c.tendon_limit_rows, dim=(d.nworld, m.ntendonlimit),
                  inputs=[m.nlimit, m.tlim_tendon, m.tlim_side, m.tendon_range, m.tendon_margin, m.efc_dofadr,
                          m.efc_dofnum, m.efc_dof, d.ten_length, d.ten_J],
                  outputs=[d.efc_J, d.efc_pos, d.efc_margin, d.efc_active], device=m.device)
    if m.neq:
        wp.launch(_c.equality_rows, dim=(d.nworld, m.neq),
                  inputs=[m.eq_type, m.eq_obj1id, m.eq_obj2id, m.eq_efcadr, m.eq_data, m.eq_qposadr1, m.eq_dofadr1,
                          m.eq_qposadr2, m.eq_dofadr2, m.eq_ref, m.eq_relpose, m.body_rootid, m.body_dofmask,
                          m.efc_dofadr, m.efc_dofnum, m.efc_dof, d.qpos, d.qvel, d.xpos, d.xquat, d.xmat,
                          d.subtree_com, d.cdof, d.cvel, d.cdof_dot],
                  outputs=[d.efc_J, d.efc_pos, d.efc_margin, d.efc_active, d.efc_jdotv], device=m.device)
    if m.nconmax:
        wp.launch(_c.contact_rows, dim=(d.nworld, m.nconmax),
                  inputs=[m.con_geom1, m.con_geom2, m.con_efcadr, m.con_dim, m.con_friction, m.con_includemargin,
                          m.geom_bodyid, m.body_rootid, m.body_dofmask, m.efc_dofadr, m.efc_dofnum, m.efc_dof,
                          d.subtree_com, d.cdof, d.contact_dist, d.contact_pos, d.contact_frame, d.contact_active],
                  outputs=[d.efc_J, d.efc_pos, d.efc_margin, d.efc_active], device=m.device)
    if m.nfriction:
        wp.launch(_c.friction_rows, dim=(d.nworld, m.nfriction),
                  inputs=[m.njmax, m.nfriction, m.fric_dof, m.fric_tendon, m.efc_dofadr, m.efc_dofnum, m.efc_dof,
                          d.ten_J],
                  outputs=[d.efc_J, d.efc_pos, d.efc_margin, d.efc_active], device=m.device)
    wp.launch(_c.efc_params, dim=(d.nworld, m.njmax),
              inputs=[m.efc_dofadr, m.efc_dofnum, m.efc_dof, m.efc_solimp, m.efc_k, m.efc_b, m.efc_diagapprox,
                      m.efc_rscale, m.efc_impadr, m.efc_impnum, d.qvel, d.efc_J, d.efc_pos, d.efc_margin,
                      d.efc_active, d.efc_jdotv],
              outputs=[d.efc_R, d.efc_D, d.efc_aref], device=m.device)
    wp.launch(_c.efc_row_list, dim=d.nworld, inputs=[m.njmax, d.efc_active], outputs=[d.efc_rows, d.nefc],
              device=m.device)


def _solver_search(m: Model, d: Data):
    """The next direction of the worlds still running: the Hessian (M for CG), then its Cholesky solve (and CG's
    Polak-Ribiere step) with M p and J p."""
    wp.launch(_sol.solver_hessian, dim=(d.nworld, m.h_pair_i.shape[0]),
              inputs=[int(m.solver_cg), m.h_pair_i, m.h_pair_j, d.qM, d.solver_quad, d.solver_nquad, d.efc_J,
                      d.efc_D, d.solver_done, d.solver_hstale],
              outputs=[d.solver_H], device=m.device)
    wp.launch_tiled(_sol.newton_kernel(m.nv), dim=d.nworld,
                    inputs=[int(m.solver_cg), m.efc_dofadr, m.efc_dofnum, m.efc_dof, d.qM, d.efc_rows, d.nefc,
                            d.efc_J, d.solver_grad, d.solver_done, d.solver_H, d.dof_island, d.solver_island,
                            d.solver_island_niter, d.solver_hstale, d.solver_gradold,
                            d.solver_Mgradold],
                    outputs=[d.solver_Mgrad, d.solver_search, d.solver_Mp, d.efc_Jp], block_dim=_dyn.TILE_BLOCK_DIM,
                    device=m.device)


def _solver_check(m: Model, d: Data):
    """MuJoCo's convergence test on the worlds not done, passing a converged island's world to its next island,
    raising the loop's flag for those that go on."""
    d.solver_continue.zero_()
    wp.launch_tiled(_sol.solver_check, dim=d.nworld, block_dim=_sol.SOLVER_BLOCK_DIM,
                    inputs=[int(m.solver_cg), m.nv, m.opt_iterations, m.opt_tolerance, d.qM, d.solver_grad,
                            d.solver_Mgrad, d.solver_island_niter, d.solver_improvement, d.nisland, d.dof_island],
                    outputs=[d.solver_island, d.solver_start, d.solver_done, d.solver_continue], device=m.device)


def _solver_pass(m: Model, d: Data):
    """One pass in MuJoCo's order: an island's start or an iteration's line search and move, with the new point's
    gradient; the next direction; the convergence test."""
    wp.launch_tiled(_sol.solver_update, dim=d.nworld, block_dim=_sol.SOLVER_BLOCK_DIM,
                    inputs=[m.nv, int(not m.disable_warmstart), m.opt_tolerance, m.opt_ls_iterations,
                            m.opt_ls_tolerance, m.efc_dofadr, m.efc_dofnum, m.efc_dof, m.efc_frictionloss, d.qM,
                            d.efc_rows, d.nefc, d.qfrc_smooth, d.qacc_smooth, d.qacc_warmstart, d.efc_J, d.efc_D,
                            d.efc_aref, d.solver_Mp, d.solver_search, d.nisland, d.dof_island, d.efc_island,
                            d.efc_Jp, d.efc_Jaref, d.solver_Ma, d.solver_qacc, d.solver_cost, d.solver_niter,
                            d.solver_island, d.solver_start, d.solver_island_niter, d.solver_done],
                    outputs=[d.efc_state, d.solver_active, d.solver_nactive, d.solver_quad, d.solver_nquad,
                             d.solver_hstale, d.solver_grad, d.solver_improvement],
                    device=m.device)
    _solver_search(m, d)
    _solver_check(m, d)


def fwd_constraint(m: Model, d: Data):
    """As mj_fwdConstraint: ``qacc`` from ``qacc_smooth`` by Newton's method on the primal problem, island by
    island as MuJoCo (one problem where islands are disabled; qacc_smooth on the dofs no row constrains), then
    ``efc_force``, ``efc_state`` and ``qfrc_constraint``; needs :func:`make_constraint` and fwd_acceleration.
    The solver iterates in float64 on the float32 problem data (the Hessian of a stiff contact problem is too
    ill-conditioned for a float32 solve to reach the problem's own precision)."""
    if m.njmax == 0:
        return
    if _wp_context.runtime.tape is not None:
        raise NotImplementedError(
            f"wmimic.fwd_constraint (the constraint solve: contacts, joint limits, equality constraints, friction "
            f"loss) has no adjoint yet, and this model makes up to {m.njmax} constraint rows: a wp.Tape through it "
            f"would give wrong gradients. Differentiate with constraints disabled (MjModel.opt.disableflags |= "
            f"mjDSBL_CONSTRAINT) or run the step outside the tape")
    wp.launch(_isl.solver_islands, dim=d.nworld,
              inputs=[m.nv, m.ntree, int(m.disable_island), m.dof_treeid, m.efc_treeadr, m.efc_treenum, m.efc_tree,
                      d.qacc_smooth, d.efc_rows, d.nefc],
              outputs=[d.tree_parent, d.tree_island, d.dof_island, d.efc_island, d.nisland, d.efc_state,
                       d.solver_qacc, d.solver_island, d.solver_start, d.solver_niter, d.solver_done, d.solver_nactive],
              device=m.device)
    _solver_pass(m, d)
    wp.capture_while(d.solver_continue, _solver_pass, m=m, d=d)
    wp.launch_tiled(_sol.solver_finish, dim=d.nworld, block_dim=_sol.SOLVER_BLOCK_DIM,
                    inputs=[m.nv, m.njmax, m.efc_frictionloss, d.efc_D, d.efc_J, d.solver_active, d.solver_nactive,
                            d.solver_qacc],
                    outputs=[d.efc_Jaref, d.efc_state, d.efc_force, d.qacc, d.qfrc_constraint, d.qacc_warmstart],
                    device=m.device)


class EfcType(enum.IntEnum):
    """The kinds of efc rows wmimic builds (``Model.efc_type``)."""

    LIMIT = 0
    """A joint's or a tendon's limit."""
    PYRAMID = 1
    """An edge of a pyramidal contact."""
    FRICTIONLESS = 2
    """A frictionless contact (condim 1)."""
    FRICTION = 3
    """Friction loss of a dof or a tendon."""
    EQUALITY = 4
    """A row of an equality constraint."""


EFC_TYPE_NAMES = {EfcType.LIMIT: "limit", EfcType.PYRAMID: "contact (pyramid edge)",
                  EfcType.FRICTIONLESS: "contact (frictionless)", EfcType.FRICTION: "friction loss",
                  EfcType.EQUALITY: "equality"}
"""How ``wmimic check`` names each kind of row."""


def dof_mask(mjm: mujoco.MjModel) -> np.ndarray:
    """1 where dof j moves body i, its own or an ancestor's (nbody, nv) int32."""
    mask = np.zeros((mjm.nbody, mjm.nv), dtype=np.int32)
    for body in range(mjm.nbody):
        a = body
        while a > 0:
            n = mjm.body_dofnum[a]
            mask[body, mjm.body_dofadr[a]:mjm.body_dofadr[a] + n] = 1
            a = mjm.body_parentid[a]
    return mask


def dof_pairs(mjm: mujoco.MjModel) -> list[tuple[int, int]]:
    """The (i, j) dof pairs with j = i or a dof that moves i's body's ancestors: where the mass matrix's lower
    triangle can be nonzero, row by row."""
    pairs = []
    for i in range(mjm.nv):
        j = i
        while j >= 0:
            pairs.append((i, j))
            j = mjm.dof_parentid[j]
    return pairs


def _solparams(solref: np.ndarray, solimp: np.ndarray, timestep: float, refsafe: bool):
    """MuJoCo's clamped solimp and the reference stiffness K and damping B (mj_makeImpedance)."""
    solref = np.array(solref, dtype=np.float64)
    solimp = np.array(solimp, dtype=np.float64)
    if (solref[0] > 0) != (solref[1] > 0):
        solref = np.array([0.02, 1.0])
    if refsafe and solref[0] > 0:
        solref[0] = max(solref[0], 2 * timestep)
    lo, hi = mujoco.mjMINIMP, mujoco.mjMAXIMP
    solimp[0] = min(hi, max(lo, solimp[0]))
    solimp[1] = min(hi, max(lo, solimp[1]))
    solimp[2] = max(0.0, solimp[2])
    solimp[3] = min(hi, max(lo, solimp[3]))
    solimp[4] = max(1.0, solimp[4])
    dmax = solimp[1]
    minval = mujoco.mjMINVAL
    if solref[0] > 0:
        k = 1 / max(minval, dmax * dmax * solref[0] ** 2 * solref[1] ** 2)
    else:
        k = -solref[0] / max(minval, dmax * dmax)
    if solref[1] > 0:
        b = 2 / max(minval, dmax * solref[0])
    else:
        b = -solref[1] / max(minval, dmax)
    return solimp, k, b


def _csr(lists: list[list[int]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-entry lists as (count, first index, the entries one list after another), int32; the entries hold one 0
    where every list is empty (a kernel argument needs an element)."""
    num = np.array([len(x) for x in lists], dtype=np.int32)
    flat = np.array([i for x in lists for i in x] or [0], dtype=np.int32)
    return num, np.cumsum(num, dtype=np.int32) - num, flat


def tendon_layout(mjm: mujoco.MjModel, mask: np.ndarray, device: str) -> tuple[dict, list[list[int]]]:
    """The tendon stage's fields (``tendon_*``, ``wrap_*``, ``ten_dof*``) on ``device``, and each tendon's dofs."""
    # per wrap: a joint's qpos address and dof, or a site's body and position in it (-1 where not)
    wrap_type = np.asarray(mjm.wrap_type, dtype=np.int32).reshape(-1)
    wrap_obj = np.asarray(mjm.wrap_objid, dtype=np.int64).reshape(-1)
    joint = wrap_type == int(mujoco.mjtWrap.mjWRAP_JOINT)
    site = wrap_type == int(mujoco.mjtWrap.mjWRAP_SITE)
    wrap_qposadr = np.array([mjm.jnt_qposadr[o] if j else -1 for o, j in zip(wrap_obj, joint)], dtype=np.int32)
    wrap_dof = np.array([mjm.jnt_dofadr[o] if j else -1 for o, j in zip(wrap_obj, joint)], dtype=np.int32)
    wrap_body = np.array([mjm.site_bodyid[o] if k else -1 for o, k in zip(wrap_obj, site)], dtype=np.int32)
    wrap_local = np.array([mjm.site_pos[o] if k else np.zeros(3) for o, k in zip(wrap_obj, site)]).reshape(-1, 3)

    def tendon_dofs(t):
        w = slice(mjm.tendon_adr[t], mjm.tendon_adr[t] + mjm.tendon_num[t])
        dofs = set(wrap_dof[w][wrap_dof[w] >= 0].tolist())
        for b in wrap_body[w][wrap_body[w] >= 0]:
            dofs.update(np.flatnonzero(mask[b]).tolist())
        return sorted(dofs)

    ten_dofs = [tendon_dofs(t) for t in range(mjm.ntendon)]
    ten_dofnum, ten_dofadr, ten_dof = _csr(ten_dofs)
    fields = {
        "ntendon": int(mjm.ntendon),
        "tendon_adr": iarray(np.asarray(mjm.tendon_adr), device),
        "tendon_num": iarray(np.asarray(mjm.tendon_num), device),
        "tendon_range": farray(np.asarray(mjm.tendon_range).reshape(-1, 2), device, wp.vec2),
        "tendon_margin": farray(np.asarray(mjm.tendon_margin), device),
        "tendon_stiffness": farray(np.asarray(mjm.tendon_stiffness).reshape(-1), device),
        "tendon_lengthspring": farray(np.asarray(mjm.tendon_lengthspring).reshape(-1, 2), device, wp.vec2),
        "tendon_damping": farray(np.asarray(mjm.tendon_damping).reshape(-1), device),
        "wrap_type": iarray(wrap_type, device),
        "wrap_qposadr": iarray(wrap_qposadr, device),
        "wrap_dofadr": iarray(wrap_dof, device),
        "wrap_body": iarray(wrap_body, device),
        "wrap_local": farray(wrap_local.reshape(-1, 3), device, wp.vec3),
        "wrap_coef": farray(np.asarray(mjm.wrap_prm).reshape(-1), device),
        "ten_dofadr": iarray(ten_dofadr, device),
        "ten_dofnum": iarray(ten_dofnum, device),
        "ten_dof": iarray(ten_dof, device),
    }
    return fields, ten_dofs


class _Rows:
    """The efc rows of a model, appended one by one with their constant parameters."""

    def __init__(self):
        self.type, self.solimp, self.k, self.b, self.diagapprox, self.rscale, self.frictionloss = ([] for _ in range(7))
        self.dofs: list[list[int]] = []
        """The dofs each row's Jacobian can touch."""

    def add(self, kind: EfcType, params, diagapprox: float, dofs: list[int], rscale: float = 1.0,
            frictionloss: float = 0.0):
        solimp, k, b = params
        self.type.append(int(kind))
        self.solimp.append(solimp)
        self.k.append(k)
        self.b.append(b)
        self.diagapprox.append(diagapprox)
        self.rscale.append(rscale)
        self.frictionloss.append(frictionloss)
        self.dofs.append(dofs)


def constraint_layout(mjm: mujoco.MjModel, pairs: list, mask: np.ndarray, ten_dofs: list[list[int]],
                      device: str) -> dict:
    """The fixed constraint rows of every world and the Model fields that describe them, on ``device``.

    Rows in order: joint-limit slots (two sides, or a ball joint's cone), the two sides of each limited tendon, the
    rows of each active equality constraint (3 for a connect, 6 for a weld, 1 for a joint), the contact slots of
    each pair of ``pairs`` (:func:`wmimic.collision_driver.pair_layout`; 4 pyramid edges or 1 frictionless row a slot),
    and one friction-loss row per dof or tendon with frictionloss (see kernels/constraint.py). An equality row has
    frictionloss +inf: the Huber cost without its bound, always quadratic. Also the solver's Hessian pairs.
    """
    flags = int(mjm.opt.disableflags)
    dsbl = mujoco.mjtDisableBit
    refsafe = not flags & dsbl.mjDSBL_REFSAFE
    dt = float(mjm.opt.timestep)

    def params(solref, solimp):
        return _solparams(solref, solimp, dt, refsafe)

    def body_dofs(b1, b2):
        return np.flatnonzero(mask[b1] | mask[b2]).tolist()

    rows = _Rows()
    constrained = not flags & dsbl.mjDSBL_CONSTRAINT
    lim_jnt, lim_side, tlim_tendon, tlim_side = [], [], [], []
    if constrained and not flags & dsbl.mjDSBL_LIMIT:
        for j in np.flatnonzero(mjm.jnt_limited):
            ball = mjm.jnt_type[j] == int(JointType.BALL)
            dofs = list(range(mjm.jnt_dofadr[j], mjm.jnt_dofadr[j] + (3 if ball else 1)))
            p = params(mjm.jnt_solref[j], mjm.jnt_solimp[j])
            for side in [0] if ball else [-1, 1]:
                lim_jnt.append(int(j))
                lim_side.append(side)
                rows.add(EfcType.LIMIT, p, float(mjm.dof_invweight0[mjm.jnt_dofadr[j]]), dofs)
        for t in np.flatnonzero(mjm.tendon_limited):
            p = params(mjm.tendon_solref_lim[t], mjm.tendon_solimp_lim[t])
            for side in (-1, 1):
                tlim_tendon.append(int(t))
                tlim_side.append(side)
                rows.add(EfcType.LIMIT, p, float(mjm.tendon_invweight0[t]), ten_dofs[t])
    eq_ids, eq_efcadr, eq_dofs = [], [], []
    if constrained and not flags & dsbl.mjDSBL_EQUALITY:
        for e in np.flatnonzero(mjm.eq_active0):
            p = params(mjm.eq_solref[e], mjm.eq_solimp[e])
            b1, b2 = int(mjm.eq_obj1id[e]), int(mjm.eq_obj2id[e])
            eq_ids.append(int(e))
            eq_efcadr.append(len(rows.type))
            if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT):
                dofs = sorted([int(mjm.jnt_dofadr[b1])] + ([int(mjm.jnt_dofadr[b2])] if b2 >= 0 else []))
                dA = float(mjm.dof_invweight0[mjm.jnt_dofadr[b1]])
                if b2 >= 0:
                    dA += float(mjm.dof_invweight0[mjm.jnt_dofadr[b2]])
                rows.add(EfcType.EQUALITY, p, dA, dofs, frictionloss=np.inf)
            else:
                dofs = body_dofs(b1, b2)
                for r in range(6 if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_WELD) else 3):
                    rot = int(r > 2)
                    rows.add(EfcType.EQUALITY, p, float(mjm.body_invweight0[b1, rot] + mjm.body_invweight0[b2, rot]),
                             dofs, frictionloss=np.inf)
            eq_dofs.append(dofs)
    con = {"geom1": [], "geom2": [], "efcadr": [], "dim": [], "friction": [], "includemargin": []}
    for pair in pairs:
        p = params(pair.solref, pair.solimp)
        ba, bb = mjm.geom_bodyid[pair.geom1], mjm.geom_bodyid[pair.geom2]
        tran = float(mjm.body_invweight0[ba, 0] + mjm.body_invweight0[bb, 0])
        dofs = body_dofs(ba, bb)
        for _ in range(pair.nslot):
            con["geom1"].append(pair.geom1)
            con["geom2"].append(pair.geom2)
            con["efcadr"].append(len(rows.type))
            con["dim"].append(pair.condim)
            con["friction"].append(pair.friction[[0, 0]])
            con["includemargin"].append(pair.margin)
            if pair.condim == 1:
                rows.add(EfcType.FRICTIONLESS, p, tran, dofs)
            else:
                f0 = pair.friction[0]
                rscale = 2 * f0 * f0 / max(mujoco.mjMINVAL, mjm.opt.impratio)
                for _ in range(4):
                    rows.add(EfcType.PYRAMID, p, tran + f0 * f0 * tran, dofs, rscale)
    fric_dof, fric_tendon = [], []
    if constrained and not flags & dsbl.mjDSBL_FRICTIONLOSS:
        for dof in np.flatnonzero(np.asarray(mjm.dof_frictionloss) > 0):
            fric_dof.append(int(dof))
            fric_tendon.append(-1)
            rows.add(EfcType.FRICTION, params(mjm.dof_solref[dof], mjm.dof_solimp[dof]),
                     float(mjm.dof_invweight0[dof]), [int(dof)], frictionloss=float(mjm.dof_frictionloss[dof]))
        for t in np.flatnonzero(np.asarray(mjm.tendon_frictionloss) > 0):
            fric_dof.append(-1)
            fric_tendon.append(int(t))
            rows.add(EfcType.FRICTION, params(mjm.tendon_solref_fri[t], mjm.tendon_solimp_fri[t]),
                     float(mjm.tendon_invweight0[t]), ten_dofs[t], frictionloss=float(mjm.tendon_frictionloss[t]))
    efc_dofnum, efc_dofadr, efc_dof = _csr(rows.dofs)
    efc_treenum, efc_treeadr, efc_tree = _csr([sorted({int(mjm.dof_treeid[i]) for i in x}) for x in rows.dofs])
    h_pair_i, h_pair_j = _hessian_pairs(mjm, pairs, mask, eq_dofs, ten_dofs, tlim_tendon, fric_tendon)
    fields = {
        "nlimit": len(lim_jnt),
        "lim_jnt": iarray(lim_jnt, device),
        "lim_side": iarray(lim_side, device),
        "ntendonlimit": len(tlim_tendon),
        "tlim_tendon": iarray(tlim_tendon, device),
        "tlim_side": iarray(tlim_side, device),
        "nfriction": len(fric_dof),
        "fric_dof": iarray(fric_dof, device),
        "fric_tendon": iarray(fric_tendon, device),
        "nconmax": len(con["geom1"]),
        "con_geom1": iarray(con["geom1"], device),
        "con_geom2": iarray(con["geom2"], device),
        "con_efcadr": iarray(con["efcadr"], device),
        "con_dim": iarray(con["dim"], device),
        "con_friction": farray(np.asarray(con["friction"], dtype=np.float64).reshape(-1, 2), device, wp.vec2),
        "con_includemargin": farray(np.asarray(con["includemargin"], dtype=np.float64), device),
        "njmax": len(rows.type),
        "efc_type": iarray(rows.type, device),
        "efc_frictionloss": farray(np.asarray(rows.frictionloss, dtype=np.float64), device),
        "efc_solimp": farray(np.asarray(rows.solimp, dtype=np.float64).reshape(-1, 5), device, vec5),
        "efc_k": farray(np.asarray(rows.k, dtype=np.float64), device),
        "efc_b": farray(np.asarray(rows.b, dtype=np.float64), device),
        "efc_diagapprox": farray(np.asarray(rows.diagapprox, dtype=np.float64), device),
        "efc_rscale": farray(np.asarray(rows.rscale, dtype=np.float64), device),
        "efc_dofadr": iarray(efc_dofadr, device),
        "efc_dofnum": iarray(efc_dofnum, device),
        "efc_dof": iarray(efc_dof, device),
        "efc_treeadr": iarray(efc_treeadr, device),
        "efc_treenum": iarray(efc_treenum, device),
        "efc_tree": iarray(efc_tree, device),
        "h_pair_i": iarray(h_pair_i, device),
        "h_pair_j": iarray(h_pair_j, device),
    }
    fields.update(_equality_fields(mjm, eq_ids, eq_efcadr, len(rows.type), device))
    return fields


def _equality_fields(mjm: mujoco.MjModel, eq_ids: list[int], eq_efcadr: list[int], njmax: int, device: str) -> dict:
    """The fields of the active equality constraints (``eq_*``) and each row's impedance group (``efc_imp*``)."""
    eq_ids = np.asarray(eq_ids, dtype=np.int64)
    eq_data = np.asarray(mjm.eq_data, dtype=np.float64).reshape(-1, mujoco.mjNEQDATA)[eq_ids]
    # a joint equality's two joints: qpos address, dof address and qpos0 (-1 and 0 where there is none)
    eq_jnt = np.full((len(eq_ids), 4), -1, dtype=np.int32)
    eq_ref = np.zeros((len(eq_ids), 2))
    for k, e in enumerate(eq_ids):
        if mjm.eq_type[e] == int(mujoco.mjtEq.mjEQ_JOINT):
            for side, j in enumerate((mjm.eq_obj1id[e], mjm.eq_obj2id[e])):
                if j >= 0:
                    eq_jnt[k, 2 * side:2 * side + 2] = mjm.jnt_qposadr[j], mjm.jnt_dofadr[j]
                    eq_ref[k, side] = mjm.qpos0[mjm.jnt_qposadr[j]]
    eq_relpose = eq_data[:, [7, 8, 9, 6]]  # a weld's relpose, w x y z -> Warp's x y z w
    # each row's impedance is taken at the norm of its constraint's violations (a connect's 3 rows, a weld's 6)
    impadr = np.arange(njmax, dtype=np.int32)
    impnum = np.ones(njmax, dtype=np.int32)
    for e, adr in zip(eq_ids, eq_efcadr):
        n = {int(mujoco.mjtEq.mjEQ_CONNECT): 3, int(mujoco.mjtEq.mjEQ_WELD): 6}.get(int(mjm.eq_type[e]), 1)
        impadr[adr:adr + n] = adr
        impnum[adr:adr + n] = n
    return {
        "neq": len(eq_ids),
        "eq_type": iarray(np.asarray(mjm.eq_type)[eq_ids], device),
        "eq_obj1id": iarray(np.asarray(mjm.eq_obj1id)[eq_ids], device),
        "eq_obj2id": iarray(np.asarray(mjm.eq_obj2id)[eq_ids], device),
        "eq_efcadr": iarray(eq_efcadr, device),
        "eq_data": farray(eq_data, device),
        "eq_qposadr1": iarray(eq_jnt[:, 0], device),
        "eq_dofadr1": iarray(eq_jnt[:, 1], device),
        "eq_qposadr2": iarray(eq_jnt[:, 2], device),
        "eq_dofadr2": iarray(eq_jnt[:, 3], device),
        "eq_ref": farray(eq_ref, device, wp.vec2),
        "eq_relpose": farray(eq_relpose, device, wp.quat),
        "efc_impadr": iarray(impadr, device),
        "efc_impnum": iarray(impnum, device),
    }


def _hessian_pairs(mjm: mujoco.MjModel, pairs: list, mask: np.ndarray, eq_dofs: list[list[int]],
                   ten_dofs: list[list[int]], tlim_tendon: list[int], fric_tendon: list[int]):
    """The (i, j), j <= i, entries of the Newton Hessian that can be nonzero, sorted: the mass matrix's, every pair
    of dofs that move the two bodies of a contact between two moving bodies (J' D J couples them; a contact with
    the world spans one body's ancestors only), the dofs of each equality's two bodies or joints, and the dofs of
    each limited or friction-loss tendon."""
    hpairs = set(dof_pairs(mjm))
    for pair in pairs:
        b1, b2 = mjm.geom_bodyid[pair.geom1], mjm.geom_bodyid[pair.geom2]
        if b1 and b2:
            dofs = np.flatnonzero(mask[b1] | mask[b2])
            hpairs.update((int(i), int(j)) for i in dofs for j in dofs if j <= i)
    for dofs in eq_dofs:
        hpairs.update((max(i, j), min(i, j)) for i in dofs for j in dofs)
    for t in set(tlim_tendon) | {t for t in fric_tendon if t >= 0}:
        dofs = ten_dofs[t]
        hpairs.update((int(max(i, j)), int(min(i, j))) for i in dofs for j in dofs)
    return (list(x) for x in zip(*sorted(hpairs))) if hpairs else ([], [])

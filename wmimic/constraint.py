"""Collision, constraint construction and the constraint solver, stage by stage as MuJoCo's (mj_collision,
mj_makeConstraint with mj_referenceConstraint, mj_fwdConstraint). Kernels: kernels/collision.py,
kernels/constraint.py (and the row layout), kernels/solver.py.

The solver loop is ``wp.capture_while`` on a device flag: on CUDA it is a conditional node of the captured graph
(no host synchronization), on the CPU a loop that reads the flag.
"""

from __future__ import annotations

import warp as wp

from wmimic.kernels import collision as _col
from wmimic.kernels import constraint as _c
from wmimic.kernels import dynamics as _dyn
from wmimic.kernels import solver as _sol
from wmimic.types import Data, Model


def collision(m: Model, d: Data):
    """As mj_collision for the model's geom pairs: ``contact_*``, ``ncon`` and ``body_contact``; needs
    kinematics."""
    d.ncon.zero_()
    d.body_contact.zero_()
    if m.npair == 0:
        return
    wp.launch(_col.collide, dim=(d.nworld, m.npair),
              inputs=[m.pair_geom1, m.pair_geom2, m.pair_slot, m.pair_nslot, m.pair_margin, m.geom_type,
                      m.geom_size, d.geom_xpos, d.geom_xmat],
              outputs=[d.contact_dist, d.contact_pos, d.contact_frame, d.contact_active], device=m.device)
    wp.launch(_col.contact_count, dim=(d.nworld, m.nconmax),
              inputs=[m.con_geom1, m.con_geom2, m.geom_bodyid, d.contact_active],
              outputs=[d.ncon, d.body_contact], device=m.device)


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
    ``efc_D``, ``efc_aref`` and ``nefc``; needs :func:`collision`, com_pos and qvel."""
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
              inputs=[int(m.solver_cg), m.h_pair_i, m.h_pair_j, d.qM, d.solver_active, d.solver_nactive, d.efc_J,
                      d.efc_D, d.efc_state, d.solver_done],
              outputs=[d.solver_H], device=m.device)
    wp.launch_tiled(_sol.newton_kernel(m.nv), dim=d.nworld,
                    inputs=[int(m.solver_cg), m.efc_dofadr, m.efc_dofnum, m.efc_dof, d.qM, d.efc_rows, d.nefc,
                            d.efc_J, d.solver_grad, d.solver_done, d.solver_H, d.dof_island, d.solver_island,
                            d.solver_island_niter, d.solver_gradold, d.solver_Mgradold],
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
                    outputs=[d.efc_state, d.solver_active, d.solver_nactive, d.solver_grad, d.solver_improvement],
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
    wp.launch(_sol.solver_islands, dim=d.nworld,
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

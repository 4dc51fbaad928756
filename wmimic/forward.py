"""Forward dynamics and time stepping without constraints, stage by stage as MuJoCo's (engine_forward).

Every stage takes ``(m, d)`` and launches kernels over all worlds; none allocates or synchronizes with the host,
so the step loop can be captured in a CUDA graph.
"""

from __future__ import annotations

import contextlib

import warp as wp
import warp._src.context as _wp_context

from wmimic.collision_driver import collision
from wmimic.constraint import fwd_constraint, make_constraint, tendon
from wmimic.kernels import constraint as _c
from wmimic.kernels import dynamics as _dyn
from wmimic.kernels import solver as _sol
from wmimic.smooth import com_pos, com_vel, kinematics
from wmimic.types import Data, Model


def crb(m: Model, d: Data):
    """As mj_crb: composite inertias ``crb`` and the dense mass matrix ``qM``; needs :func:`com_pos`."""
    d.crb.zero_()
    d.qM.zero_()
    wp.launch(_dyn.subtree_inertia, dim=(d.nworld, m.nbody),
              inputs=[m.body_subtree_num, m.body_subtree_adr, m.body_subtree, d.cinert], outputs=[d.crb],
              device=m.device)
    wp.launch(_dyn.mass_matrix, dim=(d.nworld, m.m_pair_i.shape[0]),
              inputs=[m.m_pair_i, m.m_pair_j, m.dof_bodyid, m.dof_armature, d.cdof, d.crb], outputs=[d.qM],
              device=m.device)


def factor_m(m: Model, d: Data, dt_damping: float = 0.0, out: wp.array | None = None):
    """As mj_factorM: the Cholesky factor of ``qM + dt_damping diag(dof_damping)`` into ``out`` (``d.qLD``)."""
    wp.launch_tiled(_dyn.cholesky_kernels(m.nv).factor_m, dim=d.nworld, inputs=[dt_damping, m.dof_damping, d.qM],
                    outputs=[d.qLD if out is None else out], block_dim=_dyn.TILE_BLOCK_DIM, device=m.device)


def solve_m(m: Model, d: Data, x: wp.array, y: wp.array, factor: wp.array | None = None):
    """As mj_solveM: ``x = M^-1 y`` with the factor ``factor`` (``d.qLD``) of :func:`factor_m`.

    Under a ``wp.Tape`` its adjoint is recorded: ``adj_y += M^-1 adj_x`` and ``adj_qM -= adj_y x^T``.
    """
    factor = d.qLD if factor is None else factor
    wp.launch_tiled(_dyn.cholesky_kernels(m.nv).solve_m, dim=d.nworld, inputs=[factor, y], outputs=[x],
                    block_dim=_dyn.TILE_BLOCK_DIM, device=m.device)
    _record_solve_adjoint(m, d, x, y, factor)


def factor_solve_m(m: Model, d: Data, x: wp.array, y: wp.array, dt_damping: float = 0.0,
                   factor: wp.array | None = None):
    """:func:`factor_m` into ``factor`` (``d.qLD``) then :func:`solve_m`, in one launch; the same adjoint."""
    factor = d.qLD if factor is None else factor
    wp.launch_tiled(_dyn.cholesky_kernels(m.nv).factor_solve_m, dim=d.nworld,
                    inputs=[dt_damping, m.dof_damping, d.qM, y], outputs=[factor, x], block_dim=_dyn.TILE_BLOCK_DIM,
                    device=m.device)
    _record_solve_adjoint(m, d, x, y, factor)


def _record_solve_adjoint(m: Model, d: Data, x: wp.array, y: wp.array, factor: wp.array):
    """On a ``wp.Tape``, the adjoint of x = M^-1 y: ``adj_y += M^-1 adj_x``, ``adj_qM -= adj_y x^T``."""
    tape = _wp_context.runtime.tape
    if tape is None or not (y.requires_grad and x.requires_grad):
        return

    def backward():
        adj_y = wp.zeros_like(y, requires_grad=False)
        wp.launch_tiled(_dyn.cholesky_kernels(m.nv).solve_m, dim=d.nworld, inputs=[factor, x.grad],
                        outputs=[adj_y], block_dim=_dyn.TILE_BLOCK_DIM, device=m.device)
        y.grad += adj_y
        if d.qM.requires_grad:
            wp.launch(_dyn.solve_m_adjoint, dim=(d.nworld, m.nv, m.nv), inputs=[adj_y, x], outputs=[d.qM.grad],
                      device=m.device)

    tape.record_func(backward=backward, arrays=[x, y, d.qM])


def rne(m: Model, d: Data):
    """As mj_rne with zero acceleration: ``qfrc_bias`` (gravity, Coriolis, centrifugal); also the generalized
    force ``qfrc_xfrc`` of ``xfrc_applied``. Needs :func:`com_vel`."""
    gravity = wp.vec3(0.0) if m.disable_gravity else m.opt_gravity
    for start, count in m.body_levels:
        wp.launch(_dyn.body_acc, dim=(d.nworld, count),
                  inputs=[start, m.body_level, m.body_parentid, m.body_dofadr, m.body_dofnum, gravity, d.qvel,
                          d.cdof_dot],
                  outputs=[d.cacc], device=m.device)
    wp.launch(_dyn.body_force, dim=(d.nworld, m.nbody),
              inputs=[m.body_rootid, d.cinert, d.cvel, d.cacc, d.xipos, d.subtree_com, d.xfrc_applied],
              outputs=[d.cfrc_body, d.cfrc_ext], device=m.device)
    d.cfrc_int.zero_()
    d.cfrc_xfrc.zero_()
    wp.launch(_dyn.subtree_force, dim=(d.nworld, m.nbody),
              inputs=[m.body_subtree_num, m.body_subtree_adr, m.body_subtree, d.cfrc_body, d.cfrc_ext],
              outputs=[d.cfrc_int, d.cfrc_xfrc], device=m.device)
    wp.launch(_dyn.dof_force, dim=(d.nworld, m.nv), inputs=[m.dof_bodyid, d.cdof, d.cfrc_int, d.cfrc_xfrc],
              outputs=[d.qfrc_bias, d.qfrc_xfrc], device=m.device)


def passive(m: Model, d: Data):
    """As mj_passive for joint and tendon springs and dampers: ``qfrc_passive``; needs :func:`tendon`."""
    wp.launch(_dyn.passive, dim=(d.nworld, m.njnt),
              inputs=[int(not m.disable_spring), int(not m.disable_damper), m.jnt_type, m.jnt_qposadr, m.jnt_dofadr,
                      m.jnt_stiffness, m.qpos_spring, m.dof_damping, d.qpos, d.qvel],
              outputs=[d.qfrc_passive], device=m.device)
    if m.ntendon:
        wp.launch(_c.tendon_passive, dim=d.nworld,
                  inputs=[int(not m.disable_spring), int(not m.disable_damper), m.tendon_stiffness,
                          m.tendon_lengthspring, m.tendon_damping, m.ten_dofadr, m.ten_dofnum, m.ten_dof, d.qvel,
                          d.ten_length, d.ten_J],
                  outputs=[d.qfrc_passive], device=m.device)


def fwd_actuation(m: Model, d: Data):
    """As mj_fwdActuation: ``actuator_force`` and ``qfrc_actuator`` from ``ctrl``."""
    d.qfrc_actuator.zero_()
    if m.nu == 0 or m.disable_actuation:
        return
    wp.launch(_dyn.actuation, dim=(d.nworld, m.nu),
              inputs=[int(not m.disable_clampctrl), m.actuator_trnid, m.actuator_gear, m.actuator_gain,
                      m.actuator_bias, m.actuator_ctrlrange, m.actuator_forcerange, m.actuator_ctrllimited,
                      m.actuator_forcelimited, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, d.qpos, d.qvel, d.ctrl],
              outputs=[d.actuator_force, d.qfrc_actuator], device=m.device)
    if m.actfrclimited:
        wp.launch(_dyn.clamp_joint_actuation, dim=(d.nworld, m.nv), inputs=[m.dof_actfrclimited, m.dof_actfrcrange],
                  outputs=[d.qfrc_actuator], device=m.device)


def fwd_acceleration(m: Model, d: Data):
    """As mj_fwdAcceleration: ``qfrc_smooth`` and ``qacc_smooth = qM^-1 qfrc_smooth`` (into ``qacc`` directly when
    the model has no constraint rows), factoring qM into ``qLD`` on the way (mj_factorM, which MuJoCo runs after
    mj_crb: nothing between needs the factor)."""
    wp.launch(_dyn.smooth_force, dim=(d.nworld, m.nv),
              inputs=[d.qfrc_passive, d.qfrc_bias, d.qfrc_applied, d.qfrc_actuator, d.qfrc_xfrc],
              outputs=[d.qfrc_smooth], device=m.device)
    factor_solve_m(m, d, d.qacc if m.njmax == 0 else d.qacc_smooth, d.qfrc_smooth)


def forward(m: Model, d: Data):
    """As mj_forward: kinematics, collision and constraints through ``qacc``.

    On CUDA the smooth dynamics (crb through fwd_acceleration) run on the model's ``side_stream``, beside collision
    and make_constraint, which need none of them; fwd_constraint waits for both. Under graph capture the two become
    parallel branches of the graph."""
    kinematics(m, d)
    com_pos(m, d)
    tendon(m, d)
    with wp.ScopedStream(m.side_stream) if m.side_stream is not None else contextlib.nullcontext():
        crb(m, d)
        com_vel(m, d)
        passive(m, d)
        rne(m, d)
        fwd_actuation(m, d)
        fwd_acceleration(m, d)
    collision(m, d)
    make_constraint(m, d)
    if m.side_stream is not None:
        wp.wait_stream(m.side_stream)
    fwd_constraint(m, d)


def euler(m: Model, d: Data, out: Data | None = None):
    """As mj_Euler: joint damping implicit (unless mjDSBL_EULERDAMP), then ``qvel += dt qacc`` and ``qpos``
    integrated on the manifold; with the implicitfast integrator the acceleration is mj_implicit's
    (:func:`_implicitfast`) instead. Writes into ``out`` (default: ``d`` itself, in place); ``time`` advances."""
    out = d if out is None else out
    qacc = d.qacc
    if m.implicitfast:
        _implicitfast(m, d)
        qacc = d.qacc_euler
    elif m.implicit_damping:
        factor_solve_m(m, d, d.qacc_euler, _total_force(m, d), dt_damping=m.opt_timestep, factor=d.qH)
        qacc = d.qacc_euler
    wp.launch(_dyn.integrate_euler, dim=(d.nworld, m.njnt),
              inputs=[m.opt_timestep, m.jnt_type, m.jnt_qposadr, m.jnt_dofadr, d.qpos, d.qvel, qacc],
              outputs=[out.qpos, out.qvel], device=m.device)
    wp.launch(_dyn.advance_time, dim=d.nworld, inputs=[m.opt_timestep, d.time], outputs=[out.time], device=m.device)


def _total_force(m: Model, d: Data) -> wp.array:
    """``qfrc_smooth + qfrc_constraint`` (into ``qfrc_total``; ``qfrc_smooth`` itself for a model without
    constraints), the force an implicit velocity update solves for."""
    if not m.njmax:
        return d.qfrc_smooth
    wp.launch(_sol.total_force, dim=(d.nworld, m.nv), inputs=[d.qfrc_smooth, d.qfrc_constraint],
              outputs=[d.qfrc_total], device=m.device)
    return d.qfrc_total


def _implicitfast(m: Model, d: Data):
    """As mj_implicit with the implicitfast integrator: ``qacc_euler = (qM + h D)^-1 (qfrc_smooth + qfrc_constraint)``
    with D the joint damping plus each unclamped actuator's velocity gain through its gear (the derivative of the
    passive and actuator forces with respect to qvel, which is symmetric here; no Coriolis derivative). qM and the
    actuator part are summed in ``qH``, the factor kernel adds the damping diagonal and factors it in place. Not
    differentiated (no ``wp.Tape`` adjoint)."""
    if _wp_context.runtime.tape is not None:
        raise NotImplementedError("wmimic.euler with the implicitfast integrator has no adjoint yet: a wp.Tape through "
                                  "it would give wrong gradients; differentiate a model with the Euler integrator")
    h = m.opt_timestep
    wp.copy(d.qH, d.qM)
    if m.nu and not m.disable_actuation:
        wp.launch(_dyn.implicit_actuators, dim=(d.nworld, m.nu),
                  inputs=[h, m.actuator_trnid, m.actuator_gear, m.actuator_bias, m.actuator_forcerange,
                          m.actuator_forcelimited, m.jnt_type, m.jnt_dofadr, m.dof_actfrclimited,
                          m.dof_actfrcrange, d.actuator_force, d.qfrc_actuator],
                  outputs=[d.qH], device=m.device)
    wp.launch_tiled(_dyn.cholesky_kernels(m.nv).factor_solve_m, dim=d.nworld,
                    inputs=[0.0 if m.disable_damper else h, m.dof_damping, d.qH, _total_force(m, d)],
                    outputs=[d.qH, d.qacc_euler], block_dim=_dyn.TILE_BLOCK_DIM, device=m.device)


def step(m: Model, d: Data, out: Data | None = None):
    """As mj_step with the Euler or implicitfast integrator: :func:`forward` then :func:`euler`.

    With ``out`` the next state goes there and ``d`` keeps the current one, which is what ``wp.Tape`` needs to
    differentiate the step.
    """
    forward(m, d)
    euler(m, d, out)


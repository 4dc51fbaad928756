"""MuJoCo's soft-constraint problem solved by Newton's method (or CG) with MuJoCo's line search and convergence test,
on each island apart, as MuJoCo 4.0's engine_solver: each island's start, the Hessian and its Cholesky solve, the
line search and move, the convergence test, and the forces at the solution. The islands and the solver's starting
state come from kernels/island.py; the problem and the row layout from kernels/constraint.py.
"""

from __future__ import annotations

import functools
from typing import Any

import warp as wp

from .math import MINVAL

f64 = wp.float64
SOLVER_BLOCK_DIM = 32
"""Threads per world of the solver's block kernels (warm start, gradient, line search) on CUDA: one warp
(bench/RESULTS.md compares block sizes)."""


@wp.func
def _row_state(dr: f64, f: float, x: f64) -> int:
    """A row's state at x = J qacc - aref (mjtConstraintState): a limit or contact row (frictionloss ``f`` 0) is
    quadratic (1) where x < 0, else satisfied (0); a friction-loss row quadratic where |x| < R f, else linear at
    +f (2, x <= -R f) or -f (3)."""
    if f == 0.0:
        return wp.where(x < f64(0.0), 1, 0)
    rf = f64(f) / dr
    if x <= -rf:
        return 2
    if x >= rf:
        return 3
    return 1


@wp.func
def _row_force(dr: f64, f: float, state: int, x: f64) -> f64:
    """The row's force -s'(x) in ``state``: -D x where quadratic, +f or -f where linear, 0 where satisfied."""
    if state == 1:
        return -dr * x
    if state == 2:
        return f64(f)
    if state == 3:
        return -f64(f)
    return f64(0.0)


@wp.func
def _row_cost(dr: f64, f: float, x: f64) -> f64:
    """A row's constraint cost s(x) (see kernels/constraint.py): 1/2 D min(0, x)^2, or for a friction-loss row
    1/2 D x^2 inside |x| < R f and f |x| - 1/2 R f^2 beyond."""
    state = _row_state(dr, f, x)
    if state == 1:
        return f64(0.5) * dr * x * x
    if state >= 2:
        return f64(f) * wp.abs(x) - f64(0.5) * f64(f) * f64(f) / dr
    return f64(0.0)


@wp.func
def _gauss_cost(ma: f64, qfrc_smooth: float, qacc: f64, qacc_smooth: float) -> f64:
    """A dof's Gauss term 1/2 (M qacc - qfrc_smooth)_i (qacc - qacc_smooth)_i, with ma = (M qacc)_i."""
    return f64(0.5) * (ma - f64(qfrc_smooth)) * (qacc - f64(qacc_smooth))


@wp.func
def _row_dot(
    x0: f64, worldid: int, row: int, efc_dofadr: wp.array[int], efc_dofnum: wp.array[int], efc_dof: wp.array[int],
    efc_J: wp.array3d[float], v: wp.array2d[f64],
) -> f64:
    """x0 + J_row v in float64, over the dofs the row can touch (``efc_dof``)."""
    x = x0
    adr = efc_dofadr[row]
    for t in range(efc_dofnum[row]):
        i = efc_dof[adr + t]
        x += f64(efc_J[worldid, row, i]) * v[worldid, i]
    return x


@wp.func
def _m_row_dot(worldid: int, i: int, nv: int, qM: wp.array3d[float], v: wp.array2d[Any]) -> f64:
    """Row i of qM times v, in float64 (v float32 or float64)."""
    x = f64(0.0)
    for j in range(nv):
        x += f64(qM[worldid, i, j]) * f64(v[worldid, j])
    return x


@wp.func
def _block_sum(x: f64) -> f64:
    """Sum over the threads of the block (every thread gets it; on the CPU the block is one thread)."""
    return wp.tile_sum(wp.tile(x))[0]


@wp.func_native("WP_TILE_SYNC();")
def _block_sync():
    """Barrier of the block's threads: what any of them wrote before it, all of them read after it (nothing to do
    when the block is one thread)."""
    ...


@wp.func
def _active_list(
    worldid: int, lane: int, nthread: int, efc_rows: wp.array2d[int], nefc: wp.array[int],
    efc_state: wp.array2d[int], solver_active: wp.array2d[int], solver_nactive: wp.array[int],
    solver_quad: wp.array2d[int], solver_nquad: wp.array[int], solver_hstale: wp.array[int],
) -> int:
    """Lists the world's active rows in row order (``solver_active``, the first ``solver_nactive``) and, apart,
    its quadratic ones, the rows of the Hessian (``solver_quad``, the first ``solver_nquad``); raises
    ``solver_hstale`` where the quadratic rows differ from the previous list's (the Hessian is then to be remade:
    it depends on nothing else during a solve). Returns the active count to every thread of the block. The
    block's threads take the rows ``nthread`` at a time, each one row, and place them by a prefix sum over the
    block (the order stays the rows'), between two barriers: what the block read of the lists before is read."""
    _block_sync()
    n = nefc[worldid]
    nact = int(0)
    nquad = int(0)
    changed = int(0)
    for j in range((n + nthread - 1) // nthread):
        k = j * nthread + lane
        r = int(0)
        state = int(0)
        if k < n:
            r = efc_rows[worldid, k]
            state = efc_state[worldid, r]
        act = wp.where(state != 0, 1, 0)
        quad = wp.where(state == 1, 1, 0)
        act_before = wp.untile(wp.tile_scan_exclusive(wp.tile(act)))
        quad_before = wp.untile(wp.tile_scan_exclusive(wp.tile(quad)))
        if act != 0:
            solver_active[worldid, nact + act_before] = r
        if quad != 0:
            q = nquad + quad_before
            if solver_quad[worldid, q] != r:
                changed = 1
            solver_quad[worldid, q] = r
        nact += wp.tile_sum(wp.tile(act))[0]
        nquad += wp.tile_sum(wp.tile(quad))[0]
    changed = wp.tile_sum(wp.tile(changed))[0]
    if lane == 0:
        if changed != 0 or nquad != solver_nquad[worldid]:
            solver_hstale[worldid] = 1
        solver_nquad[worldid] = nquad
        solver_nactive[worldid] = nact
    _block_sync()
    return nact


@wp.func
def _gradient(
    worldid: int, lane: int, nthread: int, nv: int, island: int, dof_island: wp.array2d[int], nactive: int,
    qfrc_smooth: wp.array2d[float],
    solver_Ma: wp.array2d[f64], solver_active: wp.array2d[int], efc_J: wp.array3d[float], efc_D: wp.array2d[float],
    efc_frictionloss: wp.array[float], efc_state: wp.array2d[int], efc_Jaref: wp.array2d[f64],
    solver_grad: wp.array2d[f64],
) -> f64:
    """The cost gradient Ma - qfrc_smooth - J' force over the active rows (:func:`_row_force`; D Jaref on a
    quadratic row) on this thread's dofs of ``island`` (0 on the other dofs, so that the Newton direction stays in
    the island); returns the block's squared norm of it."""
    g2 = f64(0.0)
    for i in range(lane, nv, nthread):
        if dof_island[worldid, i] != island:
            solver_grad[worldid, i] = f64(0.0)
            continue
        g = solver_Ma[worldid, i] - f64(qfrc_smooth[worldid, i])
        for k in range(nactive):
            r = solver_active[worldid, k]
            g -= f64(efc_J[worldid, r, i]) * _row_force(f64(efc_D[worldid, r]), efc_frictionloss[r],
                                                         efc_state[worldid, r], efc_Jaref[worldid, r])
        solver_grad[worldid, i] = g
        g2 += g * g
    return _block_sum(g2)


@wp.func
def _island_start(
    worldid: int, lane: int, nthread: int, island: int, nv: int, warmstart: int, efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int], efc_dof: wp.array[int], qM: wp.array3d[float], qfrc_smooth: wp.array2d[float],
    qacc_smooth: wp.array2d[float], qacc_warmstart: wp.array2d[float], efc_rows: wp.array2d[int],
    nefc: wp.array[int], efc_J: wp.array3d[float], efc_D: wp.array2d[float], efc_frictionloss: wp.array[float],
    efc_aref: wp.array2d[float], dof_island: wp.array2d[int], efc_island: wp.array2d[int],
    solver_qacc: wp.array2d[f64], efc_Jaref: wp.array2d[f64], efc_Jp: wp.array2d[f64],
    efc_state: wp.array2d[int], solver_active: wp.array2d[int], solver_nactive: wp.array[int],
    solver_quad: wp.array2d[int], solver_nquad: wp.array[int], solver_hstale: wp.array[int],
    solver_Ma: wp.array2d[f64], solver_grad: wp.array2d[f64],
) -> f64:
    """An island's starting point, as MuJoCo's solver takes it: the warm start (the previous step's qacc) when its
    cost over the island is lower than qacc_smooth's. The costs: the island's rows' (:func:`_row_cost`) at both
    points, and the Gauss term 1/2 (M qacc - qfrc_smooth)' (qacc - qacc_smooth) over its dofs at the warm start (0
    at qacc_smooth; M couples only dofs of one tree). Then on the island: Jaref = J qacc - aref (``efc_Jp`` holds
    the warm start's meanwhile), the row states (:func:`_row_state`), Ma = M qacc; the list of the active rows and
    the gradient. Returns the starting cost. The block's threads share rows and dofs."""
    nrow = nefc[worldid]
    cost = f64(0.0)
    warm = f64(0.0)
    for k in range(lane, nrow, nthread):
        row = efc_rows[worldid, k]
        if efc_island[worldid, row] != island:
            continue
        dr = f64(efc_D[worldid, row])
        xs = -f64(efc_aref[worldid, row])
        xw = xs
        adr = efc_dofadr[row]
        for t in range(efc_dofnum[row]):
            i = efc_dof[adr + t]
            jval = f64(efc_J[worldid, row, i])
            xs += jval * f64(qacc_smooth[worldid, i])
            xw += jval * f64(qacc_warmstart[worldid, i])
        efc_Jaref[worldid, row] = xs
        efc_Jp[worldid, row] = xw
        f = efc_frictionloss[row]
        cost += _row_cost(dr, f, xs)
        warm += _row_cost(dr, f, xw)
    for i in range(lane, nv, nthread):
        if dof_island[worldid, i] != island:
            continue
        ma = _m_row_dot(worldid, i, nv, qM, qacc_warmstart)
        solver_Ma[worldid, i] = ma
        warm += _gauss_cost(ma, qfrc_smooth[worldid, i], f64(qacc_warmstart[worldid, i]), qacc_smooth[worldid, i])
    cost = _block_sum(cost)
    warm = _block_sum(warm)
    use_warm = warmstart != 0 and warm < cost
    for k in range(lane, nrow, nthread):
        row = efc_rows[worldid, k]
        if efc_island[worldid, row] != island:
            continue
        x = wp.where(use_warm, efc_Jp[worldid, row], efc_Jaref[worldid, row])
        efc_Jaref[worldid, row] = x
        efc_state[worldid, row] = _row_state(f64(efc_D[worldid, row]), efc_frictionloss[row], x)
    for i in range(lane, nv, nthread):
        if dof_island[worldid, i] != island:
            continue
        solver_qacc[worldid, i] = f64(wp.where(use_warm, qacc_warmstart[worldid, i], qacc_smooth[worldid, i]))
        if not use_warm:
            solver_Ma[worldid, i] = _m_row_dot(worldid, i, nv, qM, qacc_smooth)
    nactive = _active_list(worldid, lane, nthread, efc_rows, nefc, efc_state, solver_active, solver_nactive,
                           solver_quad, solver_nquad, solver_hstale)
    if lane == 0:  # a new solve (or island): its Hessian is made afresh
        solver_hstale[worldid] = 1
    _gradient(worldid, lane, nthread, nv, island, dof_island, nactive, qfrc_smooth, solver_Ma, solver_active, efc_J,
              efc_D, efc_frictionloss, efc_state, efc_Jaref, solver_grad)
    return wp.where(use_warm, warm, cost)


@wp.kernel
def solver_hessian(
    # Model:
    cg: int,
    h_pair_i: wp.array[int],
    h_pair_j: wp.array[int],
    # Data in:
    qM: wp.array3d[float],
    solver_quad: wp.array2d[int],
    solver_nquad: wp.array[int],
    efc_J: wp.array3d[float],
    efc_D: wp.array2d[float],
    solver_done: wp.array[int],
    solver_hstale: wp.array[int],
    # Data out:
    solver_H: wp.array3d[f64],
):
    """H = M + J' diag(D over the quadratic rows) J on the lower triangle's pairs (i, j) that can be nonzero
    (``h_pair``: the mass matrix's (dof, ancestor dof), the dof pairs of the two bodies of a contact between two
    moving bodies, of an equality constraint and of a tendon with limit or friction-loss rows), the rows the
    quadratic ones (``solver_quad``, the first ``solver_nquad``); the other entries stay 0 from allocation. For
    CG (``cg``), H = M. Only where ``solver_hstale`` says the quadratic rows changed since H was made (or a solve
    starts): otherwise H, and the factor the Newton kernel keeps, are what they would be made again. Launch dim:
    (nworld, nhpair)."""
    worldid, pairid = wp.tid()
    if solver_done[worldid] != 0 or solver_hstale[worldid] == 0:
        return
    i = h_pair_i[pairid]
    j = h_pair_j[pairid]
    h = f64(qM[worldid, i, j])
    if cg != 0:  # CG preconditions with M alone
        solver_H[worldid, i, j] = h
        return
    for k in range(solver_nquad[worldid]):
        r = solver_quad[worldid, k]
        h += f64(efc_D[worldid, r]) * f64(efc_J[worldid, r, i]) * f64(efc_J[worldid, r, j])
    solver_H[worldid, i, j] = h


@functools.cache
def newton_kernel(nv: int) -> wp.Kernel:
    """The next search direction for ``nv`` dofs (the tile shape is a compile-time constant, hence a kernel per
    ``nv``): Mgrad = H^-1 grad by a tiled float64 Cholesky of H's lower triangle (cuSolverDx on CUDA; H = M for
    CG), which then stays current (``solver_hstale`` 0) until the quadratic rows change; 0 off the island being
    solved; then search = Mgrad (Newton's method, ``cg`` 0), or for CG MuJoCo's
    Polak-Ribiere direction search = Mgrad + beta search with beta = grad' (Mgrad - Mgradold) /
    max(MINVAL, gradold' Mgradold), not clamped at 0 (a numpy CG matched MuJoCo 4.0.1's to 2e-13 so, and 4e-2 off
    with the clamp), 0 on an island's first; then, with p = -search, M p and J p of the
    instantiated rows, for the worlds not done. One block per world. Launch: ``wp.launch_tiled``, dim nworld."""

    @wp.kernel(enable_backward=False, module="unique")
    def solver_newton(
        # Model:
        cg: int,
        efc_dofadr: wp.array[int],
        efc_dofnum: wp.array[int],
        efc_dof: wp.array[int],
        # Data in:
        qM: wp.array3d[float],
        efc_rows: wp.array2d[int],
        nefc: wp.array[int],
        efc_J: wp.array3d[float],
        solver_grad: wp.array2d[f64],
        solver_done: wp.array[int],
        solver_H: wp.array3d[f64],
        dof_island: wp.array2d[int],
        solver_island: wp.array[int],
        solver_island_niter: wp.array[int],
        # Data in/out:
        solver_hstale: wp.array[int],
        solver_gradold: wp.array2d[f64],
        solver_Mgradold: wp.array2d[f64],
        # Data out:
        solver_Mgrad: wp.array2d[f64],
        solver_search: wp.array2d[f64],
        solver_Mp: wp.array2d[f64],
        efc_Jp: wp.array2d[f64],
    ):
        worldid, lane = wp.tid()
        if solver_done[worldid] != 0:
            return
        nthread = wp.block_dim()
        h = wp.tile_load(solver_H[worldid], shape=(nv, nv))
        wp.tile_cholesky_inplace(h)
        wp.tile_store(solver_Mgrad[worldid], wp.tile_cholesky_solve(h, wp.tile_load(solver_grad[worldid], shape=nv)))
        if lane == 0:  # H stays current until the quadratic rows change
            solver_hstale[worldid] = 0
        _block_sync()
        island = solver_island[worldid]
        num = f64(0.0)
        den = f64(0.0)
        for i in range(lane, nv, nthread):  # the direction stays in the island (H is block diagonal over islands)
            if dof_island[worldid, i] != island:
                solver_Mgrad[worldid, i] = f64(0.0)
            if cg != 0:
                num += solver_grad[worldid, i] * (solver_Mgrad[worldid, i] - solver_Mgradold[worldid, i])
                den += solver_gradold[worldid, i] * solver_Mgradold[worldid, i]
        beta = f64(0.0)
        if cg != 0 and solver_island_niter[worldid] > 0:
            beta = _block_sum(num) / wp.max(f64(MINVAL), _block_sum(den))
        for i in range(lane, nv, nthread):
            mg = solver_Mgrad[worldid, i]
            if cg != 0:
                if beta != f64(0.0):
                    mg += beta * solver_search[worldid, i]
                solver_search[worldid, i] = mg
                solver_gradold[worldid, i] = solver_grad[worldid, i]
                solver_Mgradold[worldid, i] = solver_Mgrad[worldid, i]
            else:
                solver_search[worldid, i] = mg
        _block_sync()
        for i in range(lane, nv, nthread):
            solver_Mp[worldid, i] = -_m_row_dot(worldid, i, nv, qM, solver_search)
        for k in range(lane, nefc[worldid], nthread):
            row = efc_rows[worldid, k]
            efc_Jp[worldid, row] = -_row_dot(f64(0.0), worldid, row, efc_dofadr, efc_dofnum, efc_dof, efc_J,
                                             solver_search)

    return solver_newton


@wp.func
def _inertia_scale(
    worldid: int, lane: int, nthread: int, nv: int, island: int, dof_island: wp.array2d[int], qM: wp.array3d[float],
) -> f64:
    """MuJoCo's scale of the solver's improvement, gradient and line-search tolerance: 1 / trace(M) over the
    island's dofs."""
    t = f64(0.0)
    for i in range(lane, nv, nthread):
        if dof_island[worldid, i] == island:
            t += f64(qM[worldid, i, i])
    return f64(1.0) / _block_sum(t)


@wp.func
def _ls_eval(
    worldid: int, lane: int, nthread: int, nrow: int, efc_rows: wp.array2d[int], island: int,
    efc_island: wp.array2d[int], efc_D: wp.array2d[float], efc_frictionloss: wp.array[float],
    efc_Jp: wp.array2d[f64], efc_Jaref: wp.array2d[f64], c1: f64, c2: f64, alpha: f64, cost0: f64,
) -> wp.vec4d:
    """A line-search point as MuJoCo's: (alpha, cost(alpha) - cost0, d cost / d alpha, d2 cost / d alpha2) at
    qacc + alpha p, where the Gauss term grows by c1 alpha + c2 alpha^2 / 2 from alpha = 0 and the rows' costs are
    :func:`_row_cost`; the second derivative at least MINVAL."""
    cost = f64(0.0)
    g = f64(0.0)
    h = f64(0.0)
    for k in range(lane, nrow, nthread):
        r = efc_rows[worldid, k]
        if efc_island[worldid, r] != island:
            continue
        dr = f64(efc_D[worldid, r])
        f = efc_frictionloss[r]
        jp = efc_Jp[worldid, r]
        x = efc_Jaref[worldid, r] + alpha * jp
        state = _row_state(dr, f, x)
        cost += _row_cost(dr, f, x)
        g -= _row_force(dr, f, state, x) * jp
        if state == 1:
            h += dr * jp * jp
    cost = alpha * (c1 + f64(0.5) * alpha * c2) + _block_sum(cost) - cost0
    g = c1 + alpha * c2 + _block_sum(g)
    h = wp.max(c2 + _block_sum(h), f64(MINVAL))
    return wp.vec4d(alpha, cost, g, h)


@wp.func
def _ls_next(p: wp.vec4d) -> f64:
    """The Newton point from line-search point p: alpha - d / d2."""
    return p[0] - p[2] / p[3]


@wp.func
def _ls_closer(p: wp.vec4d, q: wp.vec4d) -> bool:
    """Whether q may replace the bracket end p (MuJoCo's updateBracket): both on the same side of the minimum, q's
    derivative nearer zero."""
    zero = f64(0.0)
    return (p[2] < zero and q[2] < zero and p[2] < q[2]) or (p[2] > zero and q[2] > zero and p[2] > q[2])


@wp.func
def _iterate(
    worldid: int, lane: int, nthread: int, island: int, nv: int, tolerance: float, ls_iterations: int,
    ls_tolerance: float, efc_frictionloss: wp.array[float], qM: wp.array3d[float], efc_rows: wp.array2d[int],
    nefc: wp.array[int], qfrc_smooth: wp.array2d[float], qacc_smooth: wp.array2d[float], efc_J: wp.array3d[float],
    efc_D: wp.array2d[float], solver_Mp: wp.array2d[f64], solver_search: wp.array2d[f64],
    dof_island: wp.array2d[int], efc_island: wp.array2d[int], efc_Jp: wp.array2d[f64], efc_Jaref: wp.array2d[f64],
    solver_Ma: wp.array2d[f64], solver_qacc: wp.array2d[f64], solver_cost: wp.array[f64],
    solver_niter: wp.array[int], solver_island_niter: wp.array[int], efc_state: wp.array2d[int],
    solver_active: wp.array2d[int], solver_nactive: wp.array[int], solver_quad: wp.array2d[int],
    solver_nquad: wp.array[int], solver_hstale: wp.array[int], solver_grad: wp.array2d[f64],
    solver_improvement: wp.array[f64],
) -> int:
    """One Newton iteration on ``island`` (see :func:`solver_update`); returns 1 where the line search finds no
    step (the island's solve ends), else 0."""
    zero = f64(0.0)
    scale = _inertia_scale(worldid, lane, nthread, nv, island, dof_island, qM)
    c1 = zero
    c2 = zero
    s2 = zero
    for i in range(lane, nv, nthread):
        p = -solver_search[worldid, i]
        c1 += p * (solver_Ma[worldid, i] - f64(qfrc_smooth[worldid, i]))
        c2 += p * solver_Mp[worldid, i]
        s2 += p * p
    c1 = _block_sum(c1)
    c2 = _block_sum(c2)
    snorm = wp.sqrt(_block_sum(s2))
    nrow = nefc[worldid]
    alpha = zero
    decrease = zero
    if snorm >= f64(MINVAL):
        gtol = f64(tolerance) * f64(ls_tolerance) * snorm / scale
        p0 = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D, efc_frictionloss, efc_Jp,
                      efc_Jaref, c1, c2, zero, zero)
        cost0 = p0[1]
        p0 = wp.vec4d(zero, zero, p0[2], p0[3])
        p1 = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D, efc_frictionloss, efc_Jp,
                      efc_Jaref, c1, c2, _ls_next(p0), cost0)
        neval = int(2)
        best = p1  # the point taken
        found = int(0)
        if wp.abs(p1[2]) < gtol and (p1[0] == zero or p1[1] < zero):
            found = 1
        if found == 0:  # Newton steps while the derivative keeps its sign
            direction = wp.where(p1[2] < zero, f64(1.0), f64(-1.0))
            p2 = p0
            while p1[2] * direction <= -gtol and neval < ls_iterations:
                p2 = p1
                p1 = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D, efc_frictionloss,
                              efc_Jp, efc_Jaref, c1, c2, _ls_next(p1), cost0)
                neval += 1
                if wp.abs(p1[2]) < gtol and p1[1] < zero:
                    found = 1
                    break
            best = p1
            if found == 0 and neval >= ls_iterations:  # could not bracket: the last point
                found = 1
            if found == 0:  # the bracket [p1, p2]
                p2next = p1
                p1next = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D, efc_frictionloss,
                                  efc_Jp, efc_Jaref, c1, c2, _ls_next(p1), cost0)
                neval += 1
                while neval < ls_iterations:
                    pmid = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D,
                                    efc_frictionloss, efc_Jp, efc_Jaref, c1, c2, f64(0.5) * (p1[0] + p2[0]), cost0)
                    neval += 1
                    for c in range(3):  # the lowest candidate whose derivative is below tolerance
                        q = wp.where(c == 0, p1next, wp.where(c == 1, p2next, pmid))
                        if wp.abs(q[2]) < gtol and (found == 0 or q[1] < best[1]):
                            best = q
                            found = 1
                    if found != 0:
                        break
                    n1 = p1next
                    n2 = p2next
                    moved1 = int(0)
                    moved2 = int(0)
                    for c in range(3):
                        q = wp.where(c == 0, n1, wp.where(c == 1, n2, pmid))
                        if _ls_closer(p1, q):
                            p1 = q
                            moved1 = 1
                    for c in range(3):
                        q = wp.where(c == 0, n1, wp.where(c == 1, n2, pmid))
                        if _ls_closer(p2, q):
                            p2 = q
                            moved2 = 1
                    if moved1 != 0:
                        p1next = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D,
                                          efc_frictionloss, efc_Jp, efc_Jaref, c1, c2, _ls_next(p1), cost0)
                        neval += 1
                    if moved2 != 0:
                        p2next = _ls_eval(worldid, lane, nthread, nrow, efc_rows, island, efc_island, efc_D,
                                          efc_frictionloss, efc_Jp, efc_Jaref, c1, c2, _ls_next(p2), cost0)
                        neval += 1
                    if moved1 == 0 and moved2 == 0:  # no bracket end moved: the midpoint
                        best = pmid
                        found = 1
                        break
                if found == 0:  # out of evaluations: the lower bracket end if it improves, else no step
                    best = p0
                    if p1[1] <= p2[1] and p1[1] < zero:
                        best = p1
                    elif p2[1] <= p1[1] and p2[1] < zero:
                        best = p2
        alpha = best[0]
        decrease = -best[1]
    if alpha == zero:  # no step: the island is done, as MuJoCo's, without counting the iteration
        return 1
    cost = zero
    for i in range(lane, nv, nthread):
        if dof_island[worldid, i] != island:
            continue
        a = solver_qacc[worldid, i] - alpha * solver_search[worldid, i]
        ma = solver_Ma[worldid, i] + alpha * solver_Mp[worldid, i]
        solver_qacc[worldid, i] = a
        solver_Ma[worldid, i] = ma
        cost += _gauss_cost(ma, qfrc_smooth[worldid, i], a, qacc_smooth[worldid, i])
    for k in range(lane, nrow, nthread):
        r = efc_rows[worldid, k]
        if efc_island[worldid, r] != island:
            continue
        x = efc_Jaref[worldid, r] + alpha * efc_Jp[worldid, r]
        efc_Jaref[worldid, r] = x
        efc_state[worldid, r] = _row_state(f64(efc_D[worldid, r]), efc_frictionloss[r], x)
        cost += _row_cost(f64(efc_D[worldid, r]), efc_frictionloss[r], x)
    cost = _block_sum(cost)
    nactive = _active_list(worldid, lane, nthread, efc_rows, nefc, efc_state, solver_active, solver_nactive,
                           solver_quad, solver_nquad, solver_hstale)
    _gradient(worldid, lane, nthread, nv, island, dof_island, nactive, qfrc_smooth, solver_Ma, solver_active, efc_J,
              efc_D, efc_frictionloss, efc_state, efc_Jaref, solver_grad)
    if lane == 0:
        solver_cost[worldid] = cost
        solver_niter[worldid] = solver_niter[worldid] + 1
        solver_island_niter[worldid] = solver_island_niter[worldid] + 1
        solver_improvement[worldid] = scale * decrease
    return 0


@wp.kernel
def solver_update(
    # Model:
    nv: int,
    warmstart: int,
    tolerance: float,
    ls_iterations: int,
    ls_tolerance: float,
    efc_dofadr: wp.array[int],
    efc_dofnum: wp.array[int],
    efc_dof: wp.array[int],
    efc_frictionloss: wp.array[float],
    # Data in:
    qM: wp.array3d[float],
    efc_rows: wp.array2d[int],
    nefc: wp.array[int],
    qfrc_smooth: wp.array2d[float],
    qacc_smooth: wp.array2d[float],
    qacc_warmstart: wp.array2d[float],
    efc_J: wp.array3d[float],
    efc_D: wp.array2d[float],
    efc_aref: wp.array2d[float],
    solver_Mp: wp.array2d[f64],
    solver_search: wp.array2d[f64],
    nisland: wp.array[int],
    dof_island: wp.array2d[int],
    efc_island: wp.array2d[int],
    # Data in/out:
    efc_Jp: wp.array2d[f64],
    efc_Jaref: wp.array2d[f64],
    solver_Ma: wp.array2d[f64],
    solver_qacc: wp.array2d[f64],
    solver_cost: wp.array[f64],
    solver_niter: wp.array[int],
    solver_island: wp.array[int],
    solver_start: wp.array[int],
    solver_island_niter: wp.array[int],
    solver_done: wp.array[int],
    # Data out:
    efc_state: wp.array2d[int],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    solver_quad: wp.array2d[int],
    solver_nquad: wp.array[int],
    solver_hstale: wp.array[int],
    solver_grad: wp.array2d[f64],
    solver_improvement: wp.array[f64],
):
    """One pass of the solver on the world's current island, as MuJoCo 4.0's Newton solver runs it on each island
    apart: where the island starts (``solver_start``), its starting point (:func:`_island_start`); otherwise one
    iteration's move. First MuJoCo's line search along p = -search (0 off the island), on the cost relative to
    alpha = 0 (a convex piecewise quadratic in the step alpha): one Newton step from 0; then Newton steps on while
    the derivative keeps its sign; then a bracket between the last two points, shrunk by its ends' Newton points and
    its midpoint; it stops at a point whose derivative is below gtol = tolerance ls_tolerance |p| trace(M) (over the
    island) and (outside the bracket) whose cost is lower, or after ``ls_iterations`` points (then the last point,
    or the bracket's lower end if lower than 0, else 0). A step of 0 ends the island's solve without counting an
    iteration (the next island starts at once). Then qacc += alpha p, Ma += alpha M p and Jaref += alpha J p
    (updated, not recomputed, as MuJoCo does), the row states and the active rows' list, the cost and the gradient,
    and the improvement (the line search's cost decrease over trace(M)) for :func:`solver_check`. The rows visited
    are the island's instantiated ones (``efc_rows``), whose D is positive. One block per world: the threads share
    the dofs and rows, sums are block reductions, so every thread takes the same branches.
    Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    if solver_done[worldid] != 0:
        return
    nthread = wp.block_dim()
    island = solver_island[worldid]
    if solver_start[worldid] == 0:
        ended = _iterate(worldid, lane, nthread, island, nv, tolerance, ls_iterations, ls_tolerance,
                         efc_frictionloss, qM, efc_rows, nefc, qfrc_smooth, qacc_smooth, efc_J, efc_D, solver_Mp,
                         solver_search, dof_island, efc_island, efc_Jp, efc_Jaref, solver_Ma, solver_qacc,
                         solver_cost, solver_niter, solver_island_niter, efc_state, solver_active, solver_nactive,
                         solver_quad, solver_nquad, solver_hstale, solver_grad, solver_improvement)
        if ended == 0:
            return
        if island + 1 >= nisland[worldid]:
            if lane == 0:
                solver_done[worldid] = 1
            return
        island += 1  # the next island starts at once
    cost = _island_start(worldid, lane, nthread, island, nv, warmstart, efc_dofadr, efc_dofnum, efc_dof, qM,
                         qfrc_smooth, qacc_smooth, qacc_warmstart, efc_rows, nefc, efc_J, efc_D, efc_frictionloss,
                         efc_aref, dof_island, efc_island, solver_qacc, efc_Jaref, efc_Jp, efc_state, solver_active,
                         solver_nactive, solver_quad, solver_nquad, solver_hstale, solver_Ma, solver_grad)
    if lane == 0:
        solver_cost[worldid] = cost
        solver_island[worldid] = island
        solver_start[worldid] = 0
        solver_island_niter[worldid] = 0


@wp.kernel
def solver_check(
    # Model:
    cg: int,
    nv: int,
    iterations: int,
    tolerance: float,
    # Data in:
    qM: wp.array3d[float],
    solver_grad: wp.array2d[f64],
    solver_Mgrad: wp.array2d[f64],
    solver_island_niter: wp.array[int],
    solver_improvement: wp.array[f64],
    nisland: wp.array[int],
    dof_island: wp.array2d[int],
    # Data in/out:
    solver_island: wp.array[int],
    solver_start: wp.array[int],
    solver_done: wp.array[int],
    # Data out:
    solver_continue: wp.array[int],
):
    """MuJoCo 4.0's convergence test on the current island, once the next direction is known, with the gradient
    norm and Newton's decrement 1/2 grad' H^-1 grad (none for CG, ``cg``) over trace(M) (the island's):
    before the island's first iteration, done when both are below tolerance; after an iteration, when either is,
    or the improvement is (and positive), or at the iteration limit (``iterations`` per island, as MuJoCo's). A
    done island passes the solve to the next one (``solver_start``), the last ends the world's. While any world
    goes on, the loop's flag is raised. One block per world. Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    if solver_done[worldid] != 0:
        return
    nthread = wp.block_dim()
    island = solver_island[worldid]
    scale = _inertia_scale(worldid, lane, nthread, nv, island, dof_island, qM)
    g2 = f64(0.0)
    gs = f64(0.0)
    for i in range(lane, nv, nthread):
        g = solver_grad[worldid, i]
        g2 += g * g
        gs += g * solver_Mgrad[worldid, i]
    gradient = scale * wp.sqrt(_block_sum(g2))
    decrement = wp.max(f64(0.0), f64(0.5) * scale * _block_sum(gs))
    tol = f64(tolerance)
    niter = solver_island_niter[worldid]
    small_decrement = decrement < tol
    if cg != 0:  # CG has no Newton decrement: the gradient alone decides before the first iteration
        small_decrement = niter == 0
    if niter == 0:
        done = (gradient < tol and small_decrement) or iterations == 0
    else:
        improvement = solver_improvement[worldid]
        done = (improvement > f64(0.0) and improvement < tol) or gradient < tol or small_decrement or (
            niter >= iterations)
    if lane == 0:
        if not done:
            solver_continue[0] = 1
        elif island + 1 < nisland[worldid]:
            solver_island[worldid] = island + 1
            solver_start[worldid] = 1
            solver_continue[0] = 1
        else:
            solver_done[worldid] = 1


@wp.kernel
def solver_finish(
    # Model:
    nv: int,
    njmax: int,
    efc_frictionloss: wp.array[float],
    # Data in:
    efc_D: wp.array2d[float],
    efc_J: wp.array3d[float],
    solver_active: wp.array2d[int],
    solver_nactive: wp.array[int],
    solver_qacc: wp.array2d[f64],
    # Data in/out:
    efc_Jaref: wp.array2d[f64],
    efc_state: wp.array2d[int],
    # Data out:
    efc_force: wp.array2d[float],
    qacc: wp.array2d[float],
    qfrc_constraint: wp.array2d[float],
    qacc_warmstart: wp.array2d[float],
):
    """The solution: efc_force from each row's state (:func:`_row_force`: -D Jaref on the quadratic rows, +-f on
    a saturated friction-loss row; Jaref and state zeroed on the rows not instantiated), qfrc_constraint =
    J' efc_force, qacc from the solver, kept as the next step's warm start. One
    block per world. Launch: ``wp.launch_tiled``, dim nworld."""
    worldid, lane = wp.tid()
    nthread = wp.block_dim()
    for r in range(lane, njmax, nthread):
        dr = efc_D[worldid, r]
        if dr == 0.0:
            efc_Jaref[worldid, r] = f64(0.0)
            efc_state[worldid, r] = 0
        efc_force[worldid, r] = float(_row_force(f64(dr), efc_frictionloss[r], efc_state[worldid, r],
                                                 efc_Jaref[worldid, r]))
    _block_sync()
    nactive = solver_nactive[worldid]
    for i in range(lane, nv, nthread):
        f = float(0.0)
        for k in range(nactive):
            r = solver_active[worldid, k]
            f += efc_J[worldid, r, i] * efc_force[worldid, r]
        qfrc_constraint[worldid, i] = f
        a = float(solver_qacc[worldid, i])
        qacc[worldid, i] = a
        qacc_warmstart[worldid, i] = a


@wp.kernel
def total_force(
    # Data in:
    qfrc_smooth: wp.array2d[float],
    qfrc_constraint: wp.array2d[float],
    # Data out:
    qfrc_total: wp.array2d[float],
):
    """qfrc_smooth + qfrc_constraint, the right-hand side of Euler's implicit-damping solve.
    Launch dim: (nworld, nv)."""
    worldid, i = wp.tid()
    qfrc_total[worldid, i] = qfrc_smooth[worldid, i] + qfrc_constraint[worldid, i]

"""MuJoCo's constraint islands (mj_island, engine_island): the groups of trees that a world's constraint rows join,
found by union-find over the rows' trees, and the solver's starting state that kernels/solver.py iterates from.
"""

from __future__ import annotations

import warp as wp

f64 = wp.float64


@wp.func
def _tree_root(worldid: int, t: int, tree_parent: wp.array2d[int]) -> int:
    """The root of tree t's set in the union-find links (a link points to a lower tree; a root links to itself or,
    once marked as holding rows, holds -1)."""
    r = t
    while tree_parent[worldid, r] >= 0 and tree_parent[worldid, r] != r:
        r = tree_parent[worldid, r]
    return r


@wp.kernel
def solver_islands(
    # Model:
    nv: int,
    ntree: int,
    disable_island: int,
    dof_treeid: wp.array[int],
    efc_treeadr: wp.array[int],
    efc_treenum: wp.array[int],
    efc_tree: wp.array[int],
    # Data in:
    qacc_smooth: wp.array2d[float],
    efc_rows: wp.array2d[int],
    nefc: wp.array[int],
    # Data out:
    tree_parent: wp.array2d[int],
    tree_island: wp.array2d[int],
    dof_island: wp.array2d[int],
    efc_island: wp.array2d[int],
    nisland: wp.array[int],
    efc_state: wp.array2d[int],
    solver_qacc: wp.array2d[f64],
    solver_island: wp.array[int],
    solver_start: wp.array[int],
    solver_niter: wp.array[int],
    solver_done: wp.array[int],
    solver_nactive: wp.array[int],
):
    """MuJoCo's islands (mj_island): the trees that the world's instantiated rows join, directly or through other
    rows (a row joins the trees of its dofs, ``efc_tree``), numbered by their first tree; a tree without rows is in
    none. Where islands are disabled, one island of every tree (none without rows). Then the solver's start: qacc =
    qacc_smooth (what an unconstrained dof keeps), the rows satisfied until their island starts, the first island to
    start, no iterations, no active rows. One thread per world. Launch dim: nworld."""
    worldid = wp.tid()
    nrow = nefc[worldid]
    n = int(0)
    if disable_island != 0 or ntree == 1:
        label = wp.where(nrow > 0, 0, -1)
        for t in range(ntree):
            tree_island[worldid, t] = label
        n = wp.where(nrow > 0, 1, 0)
    else:
        for t in range(ntree):
            tree_parent[worldid, t] = t
        for k in range(nrow):  # union: the higher root links to the lower
            r = efc_rows[worldid, k]
            adr = efc_treeadr[r]
            for c in range(1, efc_treenum[r]):
                a = _tree_root(worldid, efc_tree[adr], tree_parent)
                b = _tree_root(worldid, efc_tree[adr + c], tree_parent)
                if a != b:
                    tree_parent[worldid, wp.max(a, b)] = wp.min(a, b)
        for k in range(nrow):  # mark the roots of the sets that hold rows
            r = efc_rows[worldid, k]
            if efc_treenum[r] > 0:
                tree_parent[worldid, _tree_root(worldid, efc_tree[efc_treeadr[r]], tree_parent)] = -1
        for t in range(ntree):  # number the marked roots in tree order; a linked tree takes its lower link's island
            p = tree_parent[worldid, t]
            if p == -1:
                tree_island[worldid, t] = n
                n += 1
            elif p == t:
                tree_island[worldid, t] = -1
            else:
                tree_island[worldid, t] = tree_island[worldid, p]
    for i in range(nv):
        dof_island[worldid, i] = tree_island[worldid, dof_treeid[i]]
        solver_qacc[worldid, i] = f64(qacc_smooth[worldid, i])
    for k in range(nrow):
        r = efc_rows[worldid, k]
        efc_island[worldid, r] = wp.where(efc_treenum[r] > 0, tree_island[worldid, efc_tree[efc_treeadr[r]]], -1)
        efc_state[worldid, r] = 0
    nisland[worldid] = n
    solver_island[worldid] = 0
    solver_start[worldid] = wp.where(n > 0, 1, 0)
    solver_niter[worldid] = 0
    solver_done[worldid] = wp.where(n > 0, 0, 1)
    solver_nactive[worldid] = 0

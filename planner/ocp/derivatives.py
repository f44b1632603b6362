r"""The lap NLP's derivatives from one node's, compiled to C.

The lap NLP (:class:`planner.ocp.lap_ocp.LapOCP`) is a sum of node terms, node ``k`` coupled
only to node ``k + 1`` (:func:`planner.ocp.lap_ocp.lap_node_function`). CasADi's default
oracle differentiates the whole flattened lap instead: about 400,000 SX instructions
for the Lagrangian Hessian at 5 m, evaluated in CasADi's virtual machine, and too
large to compile (gcc ran 220 s at ``-O1`` and was killed). Here the gradient,
Jacobian and Hessian of *one* node's terms are generated and compiled once (a few
hundred lines of C, under a second of gcc, cached on disk), mapped over the nodes, and
scattered into the lap's sparse matrices by a constant matrix. They are handed to
``nlpsol`` as its ``grad_f``, ``jac_g`` and ``hess_lag`` options; the problem itself
(cost, constraints, bounds) is unchanged.

With MUMPS, a lap solve took about 0.83x the time with CasADi's own derivatives, with
the same iterates up to rounding (``benchmarks/bench_planner.py``, ``cold_vs_previous``,
``compiled``); what was left was mostly Ipopt's linear algebra, which
:mod:`planner.ocp.linear_solver` then made faster. A compiled library depends on the node
function (model and limits) and on the number of nodes, because the loop over the nodes
is compiled too (with the loop in CasADi's virtual machine a solve took 0.87x instead of
0.83x, 40 thetas, one run each), but not on the track's curvature, which is an input.

A receding-horizon window is small enough for CasADi's own derivatives to be compiled
as they are (:func:`compiled_oracle`).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import numpy.typing as npt
import scipy.sparse as sps

from planner.ocp.compiling import compile_functions
from planner.ocp.lap_ocp import with_successor

Array = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def _lap_index(local: IntArray, n_nodes: int, n_vars: int) -> IntArray:
    r"""``N x len(local)``: the lap variable of each ``z`` index of each node (node ``N`` is ``0``)."""
    k = np.arange(n_nodes)[:, None]
    return ((k + local // n_vars) % n_nodes) * n_vars + local % n_vars


def _scatter(lap_row: IntArray, lap_col: IntArray, shape: tuple[int, int], upper: bool) -> tuple[ca.Sparsity, ca.DM]:
    r"""The lap matrix's sparsity and the constant ``A`` with ``nonzeros = A @ node_nonzeros``.

    Args:
        lap_row: ``N x nnz``: the lap row of each node's local nonzero.
        lap_col: ``N x nnz``: its lap column.
        shape: The lap matrix's shape.
        upper: Keep only the upper triangle (a symmetric Hessian); entries that two
            nodes share are summed.

    Returns:
        ``(sparsity, A)``; ``node_nonzeros`` are the nodes' local nonzeros, node after node.
    """
    n_nodes, nnz = lap_row.shape
    source = np.arange(n_nodes * nnz).reshape(n_nodes, nnz)
    keep = lap_row <= lap_col if upper else np.ones(lap_row.shape, dtype=bool)
    lap_row, lap_col, source = lap_row[keep], lap_col[keep], source[keep]
    linear, position = np.unique(lap_col * shape[0] + lap_row, return_inverse=True)
    sparsity = ca.Sparsity.triplet(shape[0], shape[1], (linear % shape[0]).tolist(), (linear // shape[0]).tolist())
    A = sps.csc_matrix((np.ones(source.size), (position, source)), shape=(linear.size, n_nodes * nnz))
    return sparsity, ca.DM(ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist()), A.data)


def lap_derivatives(
    node: ca.Function,
    n_nodes: int,
    node_data: Array,
    h: float,
    cache_dir: Path | None = None,
) -> dict[str, ca.Function]:
    r"""``nlpsol`` options ``grad_f``, ``jac_g`` and ``hess_lag`` of the lap NLP, compiled.

    Args:
        node: :func:`planner.ocp.lap_ocp.lap_node_function` (``z, kappa_ref, h, theta -> cost, g``).
        n_nodes: ``N``.
        node_data: ``2 x N`` reference curvatures (``LapOCP.node_kappa_ref``).
        h: Step length (m).
        cache_dir: Folder of compiled libraries.

    Returns:
        The three functions, with the signatures of CasADi's own ``nlp_grad_f``,
        ``nlp_jac_g`` and ``nlp_hess_l``.

    Raises:
        CompileError: If the node derivatives cannot be compiled.
    """
    z, kappa_ref, step, theta = (node.sx_in(i) for i in range(4))
    cost, g = node(z, kappa_ref, step, theta)
    n_vars, n_g = z.numel() // 2, g.numel()
    sigma, lam = ca.SX.sym("sigma"), ca.SX.sym("lam", n_g)
    hessian = ca.hessian(sigma * cost + ca.dot(lam, g), z)[0]
    jacobian = ca.jacobian(g, z)
    nonzeros = lambda matrix: ca.vertcat(*matrix.nonzeros())  # noqa: E731
    inputs = [z, kappa_ref, step, theta]
    local = [
        ca.Function("lap_node_grad", inputs, [cost, ca.gradient(cost, z)]),
        ca.Function("lap_node_jac", inputs, [g, nonzeros(jacobian)]),
        ca.Function("lap_node_hess", [*inputs, sigma, lam], [nonzeros(hessian)]),
    ]
    mapped = [f.map(n_nodes, "serial") for f in local]
    compiled = compile_functions(mapped, cache_dir)
    grad_nodes, jac_nodes, hess_nodes = (compiled[f.name()] for f in mapped)

    x, p = ca.MX.sym("x", n_vars * n_nodes), ca.MX.sym("p", theta.numel())
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g * n_nodes)
    data = (with_successor(ca.reshape(x, n_vars, n_nodes)), ca.DM(node_data), ca.DM(h), p)

    costs, G = grad_nodes(*data)
    gradient = ca.vec(G[:n_vars, :] + ca.horzcat(G[n_vars:, -1:], G[n_vars:, :-1]))  # node k's and k-1's share
    jac_rows, jac_cols = (np.asarray(i, dtype=np.int64) for i in jacobian.sparsity().get_triplet())
    constraint_row = jac_rows[None, :] * n_nodes + np.arange(n_nodes)[:, None]  # g is ordered constraint by constraint
    jac_sparsity, jac_scatter = _scatter(
        constraint_row, _lap_index(jac_cols, n_nodes, n_vars), (n_g * n_nodes, x.numel()), upper=False
    )
    hess_rows, hess_cols = (np.asarray(i, dtype=np.int64) for i in hessian.sparsity().get_triplet())
    hess_sparsity, hess_scatter = _scatter(
        _lap_index(hess_rows, n_nodes, n_vars),
        _lap_index(hess_cols, n_nodes, n_vars),
        (x.numel(), x.numel()),
        upper=True,
    )
    constraints, J = jac_nodes(*data)
    H = hess_nodes(*data, lam_f, ca.reshape(lam_g, n_nodes, n_g).T)
    return {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [ca.sum2(costs), gradient], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function(
            "nlp_jac_g",
            [x, p],
            [ca.vec(constraints.T), ca.MX(jac_sparsity, ca.mtimes(jac_scatter, ca.vec(J)))],
            ["x", "p"],
            ["g", "jac_g_x"],
        ),
        "hess_lag": ca.Function(
            "nlp_hess_l",
            [x, p, lam_f, lam_g],
            [ca.MX(hess_sparsity, ca.mtimes(hess_scatter, ca.vec(H)))],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        ),
    }


#: The derivatives an ``nlpsol`` evaluates at every iteration (:func:`compiled_oracle`).
ORACLE_DERIVATIVES = ("nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def compiled_oracle(solver: ca.Function, cache_dir: Path | None = None) -> dict[str, ca.Function]:
    r"""An ``nlpsol``'s own derivative functions, compiled to C, for its ``cache`` option.

    A solver of the same NLP built with ``{"cache": compiled_oracle(solver)}`` evaluates
    the compiled functions instead of CasADi's virtual machine: the same operations, so
    the same iterates. For a 40-stage window (FATROP, 5 m steps: 36,000 SX instructions)
    the library compiles in about 6 s at ``-O1``, once per window size and model (it is
    cached on disk), and a closed-loop lap took 0.82x the time (``-O2``: 12 s to
    compile, no faster; ``-O0``: 0.98x).

    Args:
        solver: A CasADi ``nlpsol`` (any plugin).
        cache_dir: Folder of compiled libraries.

    Returns:
        ``name -> compiled function`` for :data:`ORACLE_DERIVATIVES`.

    Raises:
        CompileError: If they cannot be compiled.
    """
    functions = [solver.get_function(name) for name in ORACLE_DERIVATIVES]
    return compile_functions(functions, cache_dir, stem="pkpbo_oracle", extra_flags=("-O1",))

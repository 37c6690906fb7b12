"""A dense convex quadratic programme with linear inequalities, solved exactly (no QP package needed).

``minimise 0.5 |S c + r|^2 + 0.5 mu |c|^2  subject to  G c <= g``

is turned into a least-distance programme (Lawson & Hanson 1974, ch. 23: with ``H = S^T S + mu I = L L^T``
and ``z = L^T c + L^-1 S^T r``, it is ``minimise |z|`` subject to ``E z >= f``), solved by non-negative
least squares (``scipy.optimize.nnls``, an exact active-set method). Only the constraints that matter
are handed to it: the rows violated by the current solution are added until none is violated by more
than ``tol`` (a cutting-plane loop; with thousands of rate rows per joint and a few dozen active,
that is far cheaper than all rows at once).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.optimize import nnls


class InfeasibleError(ValueError):
    """The constraints admit no solution (within the least-distance test)."""


def _ldp(h_chol, lin, rows, bounds):
    """Minimiser of ``0.5 c^T H c + lin^T c`` subject to ``rows c <= bounds`` (H given by its Cholesky)."""
    low = h_chol[0]
    # H = L L^T with L lower triangular (cho_factor(lower=True)); c = L^-T (z - L^-1 lin)
    w = solve_triangular(low, lin, lower=True)
    if rows.shape[0] == 0:
        return -cho_solve(h_chol, lin)
    e = -solve_triangular(low, rows.T, lower=True).T  # -G L^-T  (m x n)
    f = -bounds + e @ w  # E z >= f  <=>  G c <= g
    a = np.vstack([e.T, f[None, :]])
    rhs = np.zeros(a.shape[0])
    rhs[-1] = 1.0
    u, _ = nnls(a, rhs, maxiter=50 * a.shape[1] + 100)
    res = a @ u - rhs
    if abs(res[-1]) < 1e-12:
        raise InfeasibleError("the constraints are infeasible")
    z = -res[:-1] / res[-1]
    return solve_triangular(low.T, z - w, lower=False)


def solve_qp(s: np.ndarray, r: np.ndarray, rows: np.ndarray, bounds: np.ndarray, mu: float = 1e-9,
             tol: float = 1e-9, max_rounds: int = 60, batch: int = 400) -> tuple[np.ndarray, dict]:
    """The solution ``c`` and ``{"rounds", "active_rows", "max_violation"}`` (see the module docstring).

    Args:
        s, r: least-squares cost ``|S c + r|^2 / 2`` (rows x n, rows).
        rows, bounds: constraints ``rows c <= bounds`` (m x n, m).
        mu: Tikhonov weight (makes H positive definite).
        tol: accepted violation (the units of ``bounds``).
    """
    n = s.shape[1]
    h = s.T @ s + mu * np.eye(n)
    lin = s.T @ r
    chol = cho_factor(h, lower=True)
    c = -cho_solve(chol, lin)
    chosen = np.zeros(len(bounds), bool)
    for rounds in range(1, max_rounds + 1):
        viol = rows @ c - bounds
        worst = float(viol.max()) if len(viol) else 0.0
        if worst <= tol:
            return c, {"rounds": rounds, "active_rows": int(chosen.sum()), "max_violation": max(worst, 0.0)}
        new = np.flatnonzero((viol > tol) & ~chosen)
        if len(new) == 0:
            break
        new = new[np.argsort(-viol[new])][:batch]
        chosen[new] = True
        c = _ldp(chol, lin, rows[chosen], bounds[chosen])
    viol = rows @ c - bounds
    return c, {"rounds": max_rounds, "active_rows": int(chosen.sum()), "max_violation": float(max(viol.max(), 0.0))}

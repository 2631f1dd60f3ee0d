"""Small dense least-squares kernels shared by the LSP (:mod:`.lsp`) and output-error
(:mod:`.output_error`) estimators, compiled with numba.

The fits are small (3-6 columns, a few hundred to a few thousand rows) and run once per gust
cycle, live and in ``store-rig analyze``; in NumPy their cost is call overhead, not
arithmetic.  Every routine works on unit-norm columns (column scaling does not change a
least-squares solution but keeps the normal equations well scaled) and is dimensionless
unless its arguments carry units.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from numpy.typing import NDArray


@njit(cache=True)
def gram(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """A^T A (p x p) of a C-contiguous A (n x p), by BLAS."""
    return A.T @ A


@njit(cache=True)
def column_norms(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Euclidean norm of each column of A (n x p)."""
    n, p = A.shape
    out = np.zeros(p)
    for i in range(n):
        for j in range(p):
            out[j] += A[i, j] * A[i, j]
    return np.sqrt(out)


@njit(cache=True)
def _safe_norms(G: NDArray[np.float64]) -> NDArray[np.float64]:
    """Column norms from the diagonal of a Gram matrix, zero norms replaced by 1."""
    norms = np.sqrt(np.diag(G).copy())
    for j in range(norms.size):
        if norms[j] == 0.0:
            norms[j] = 1.0
    return norms


@njit(cache=True)
def scaled_gram(A: NDArray[np.float64], norms: NDArray[np.float64]) -> NDArray[np.float64]:
    """G = As^T As with As = A / norms (columns scaled to unit norm)."""
    return gram(A) / np.outer(norms, norms)


@njit(cache=True)
def scaled_rhs(A: NDArray[np.float64], norms: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """As^T y with As = A / norms (A C-contiguous)."""
    return (A.T @ y) / norms


@njit(cache=True)
def inv_or_pinv(G: NDArray[np.float64]) -> NDArray[np.floating]:
    """Inverse of a symmetric Gram matrix, the pseudo-inverse if it is singular."""
    try:
        return np.linalg.inv(G)
    except Exception:  # numba raises LinAlgError on an exactly singular matrix
        return np.linalg.pinv(G)


@njit(cache=True)
def solve_normal(A: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least squares by the normal equations on unit-norm columns (zero columns kept at zero);
    ``lstsq`` (rcond 1e-12) if the normal matrix is singular."""
    G = gram(A)
    norms = _safe_norms(G)
    b = scaled_rhs(A, norms, y)
    try:
        th = np.linalg.solve(G / np.outer(norms, norms), b)
    except Exception:  # numba raises LinAlgError on an exactly singular matrix
        th = np.linalg.lstsq(A / norms, y, 1e-12)[0]
    return th / norms


@njit(cache=True)
def cond_from_gram(G: NDArray[np.float64]) -> float:
    """Condition number of A with unit-norm columns from its Gram matrix G = A^T A (the
    square root of that of the scaled G); inf for a zero column or a singular matrix."""
    d = np.diag(G)
    for j in range(d.size):
        if not d[j] > 0.0:
            return math.inf
    norms = np.sqrt(d)
    ev = np.linalg.eigvalsh(G / np.outer(norms, norms))
    if not ev[0] > 0.0:
        return math.inf
    return math.sqrt(ev[-1] / ev[0])


@njit(cache=True)
def normalised_cond(A: NDArray[np.float64]) -> float:
    """Condition number of A with unit-norm columns; inf for a zero or non-finite column,
    or a singular Gram matrix."""
    for v in A.flat:
        if not math.isfinite(v):
            return math.inf
    return cond_from_gram(gram(A))


@njit(cache=True)
def ols_covariance(Y: NDArray[np.float64],
                   Z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Eq. (14) of seed 000: Q = (Y^T Y)^-1 Y^T Z, its covariance s^2 (Y^T Y)^-1 with
    s^2 = r.r / (n - p), and the residual r = Z - Y Q.  A zero regressor makes the normal
    matrix singular; it is then solved by the pseudo-inverse."""
    n, p = Y.shape
    G = gram(Y)
    norms = _safe_norms(G)
    Ginv = inv_or_pinv(G / np.outer(norms, norms))
    Q = (Ginv @ scaled_rhs(Y, norms, Z)) / norms
    r = Z - Y @ Q
    s2 = np.dot(r, r) / max(n - p, 1)
    cov = s2 * Ginv / np.outer(norms, norms)
    return Q, cov, r


@njit(cache=True)
def bartlett_meat(U: NDArray[np.float64], lags: int) -> NDArray[np.float64]:
    """sum_t u_t v_t^T with v_t = sum_|l|<=L (1 - |l| / (L + 1)) u_(t-l) (zero outside), the
    Bartlett-weighted sum formed as a box sum of a box sum (two running sums)."""
    n, p = U.shape
    L = lags
    # V1[i] = sum_{j=0..L} U[i-j] over the zero-extended U, i < n + L
    V1 = np.zeros((n + L, p))
    run = np.zeros(p)
    for i in range(n + L):
        for k in range(p):
            if i < n:
                run[k] += U[i, k]
            if i - L - 1 >= 0 and i - L - 1 < n:
                run[k] -= U[i - L - 1, k]
            V1[i, k] = run[k]
    # V[t] = sum_{j=0..L} V1[t + j]
    V = np.empty((n, p))
    for k in range(p):
        run[k] = 0.0
        for i in range(L + 1):
            run[k] += V1[i, k]
    for t in range(n):
        for k in range(p):
            V[t, k] = run[k]
            run[k] -= V1[t, k]
            if t + L + 1 < n + L:
                run[k] += V1[t + L + 1, k]
    return (U.T @ V) / (L + 1.0)


@njit(cache=True)
def hac_covariance(J: NDArray[np.float64], r: NDArray[np.float64], lags: int) -> NDArray[np.float64]:
    """Newey-West sandwich covariance (J^T J)^-1 S (J^T J)^-1 of least-squares parameters,
    S with Bartlett weights over lags up to ``lags`` (capped at n / 3); J (n x p) the
    Jacobian of the model output, r (n) the residual, in their own units."""
    return hac_from_gram(J, r, gram(J), lags)


@njit(cache=True)
def hac_from_gram(J: NDArray[np.float64], r: NDArray[np.float64], G: NDArray[np.float64],
                  lags: int) -> NDArray[np.float64]:
    """:func:`hac_covariance` with the Gram matrix G = J^T J already formed."""
    n, p = J.shape
    norms = _safe_norms(G)
    bread = inv_or_pinv(G / np.outer(norms, norms))
    U = np.empty((n, p))
    for i in range(n):
        for j in range(p):
            U[i, j] = J[i, j] / norms[j] * r[i]
    L = max(0, min(lags, n // 3))
    if L > 0:
        meat = bartlett_meat(U, L)
    else:
        meat = U.T @ U
    meat = 0.5 * (meat + meat.T)
    cov = bread @ meat @ bread
    return cov / np.outer(norms, norms)

"""The first-order lag X = lambda / (t_tau s + lambda) of alpha (seed 000 Eq. 8, the state of
C_z1), by the trapezoidal (Tustin) rule from rest at the first sample: the kernel the
equation-error fit (:mod:`.lsp`) and the output-error fit (:mod:`.output_error`) share.

``alpha`` rad (or any unit: the lag is linear), ``lam`` lambda (dimensionless), ``t_tau`` =
b / U s, ``dt`` s.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray


@njit(cache=True)
def lag_response_and_slope(alpha: NDArray[np.float64], lam: float, t_tau: float,
                           dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """X of :func:`lag_response` and dX/dlambda (recursion differentiated), from rest."""
    n = alpha.size
    X = np.empty(n)
    dX = np.empty(n)
    den = 2.0 * t_tau + lam * dt
    p = (2.0 * t_tau - lam * dt) / den
    g = lam * dt / den
    dp = -4.0 * t_tau * dt / (den * den)
    dg = 2.0 * t_tau * dt / (den * den)
    X[0] = alpha[0]
    dX[0] = 0.0
    for i in range(1, n):
        s = alpha[i] + alpha[i - 1]
        X[i] = p * X[i - 1] + g * s
        dX[i] = dp * X[i - 1] + p * dX[i - 1] + dg * s
    return X, dX


@njit(cache=True)
def lag_response(alpha: NDArray[np.float64], lam: float, t_tau: float, dt: float) -> NDArray[np.float64]:
    """X = lambda / (t_tau s + lambda) of alpha by the trapezoidal rule, from rest at alpha[0]."""
    n = alpha.size
    X = np.empty(n)
    den = 2.0 * t_tau + lam * dt
    p = (2.0 * t_tau - lam * dt) / den
    g = lam * dt / den
    X[0] = alpha[0]
    for i in range(1, n):
        X[i] = p * X[i - 1] + g * (alpha[i] + alpha[i - 1])
    return X

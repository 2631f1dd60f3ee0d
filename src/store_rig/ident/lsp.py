"""Seed 000's least-squares procedure (LSP, Sec. III.C, Eqs. 11-18), one fit per gust cycle.

Step 1, linear coefficients (Eqs. 11-14)
----------------------------------------
Eqs. (7)-(8) with C_z2 = 0 and C_z1 = C_z - s_z t_tau alpha' eliminated give

    t_tau C_z' = lambda_z (a_z alpha - C_z) + t_tau (delta_z + lambda_z s_z) alpha' + s_z t_tau^2 alpha''

The seed discretises Eq. (8) over the three points (i-1, i, i+1) with the central difference
t_tau (x(i+1) - x(i-1)) / 2 dt and the two-point average (x(i+1) + x(i-1)) / 2 of the
undifferentiated terms; its parameters

    q1 = delta_z / (1 + dt lambda_z / t_tau),  q2 = lambda_z / (1 + dt lambda_z / t_tau),  q3 = s_z

and the back-substitution lambda_z = q2 / (1 - dt q2 / t_tau), delta_z = q1 (1 + dt lambda_z /
t_tau), s_z = q3 of Eq. (14) are exactly those of that discretisation.  The printed Eq. (11)
keeps only the (i+1) half of it, and all three of its regressors are multiples of
alpha(i+1): the matrix [Y1] of Eq. (12) would have rank one.  Implemented here is the
complete three-point equation, one row per triple j = 3 i (non-overlapping triples, as the
seed's N/3 rows):

    t (C(j+1) - C(j-1)) / 2dt = lambda [a (alpha(j+1) + alpha(j-1)) / 2 - (C(j+1) + C(j-1)) / 2]
                               + beta t (alpha(j+1) - alpha(j-1)) / 2dt
                               + s t^2 (alpha'(j+1) - alpha'(j-1)) / 2dt + c0

with beta = delta + lambda s and an intercept c0 that absorbs transducer offsets.  Solved by
Eq. (14), {Q} = ([Y]^T [Y])^-1 [Y]^T {Z}; the seed's q1..q3 are reported beside
(lambda, delta, s).  Standard errors from the least-squares covariance s^2 ([Y]^T [Y])^-1
(delta by the delta method); the condition number is that of [Y] with unit-norm columns.

This is an equation-error fit: C_z (containing the measured acceleration) and alpha''
(a second difference of measured signals) are regressors, so their noise biases the result
(errors in variables) -- the reason for :mod:`.output_error`.

Step 2, nonlinear coefficients (Eqs. 15-18)
-------------------------------------------
With the linear coefficients known, Z2 = C_z - C_z1 - s_z t_tau alpha' is C_z2 of Eq. (9),
C_z1 re-simulated from the measured alpha with Eq. (8).  The seed's Eqs. (15)-(16) again
print only the halves of a three-point scheme (rank one as printed); the complete
three-point form of Eq. (9) at sample j is

    t^2 (Z2(j+1) - 2 Z2(j) + Z2(j-1)) / dt^2 = -d t (Z2(j+1) - Z2(j-1)) / 2dt
                                             - w (Z2(j) + dC(j)) - (w e) t (dC(j+1) - dC(j-1)) / 2dt + c0

linear in (d, w, w e, c0).  The seed's p1..p4 follow from (w, d, e) and are reported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from .lag import lag_response
from .linalg import normalised_cond, ols_covariance

if TYPE_CHECKING:
    from numpy.typing import NDArray

LINEAR_NAMES = ("lambda", "delta", "s")
NONLINEAR_NAMES = ("w", "d", "e")


@dataclass
class CycleFit:
    """One least-squares fit (one gust cycle, or one window for the output-error method)."""

    names: tuple
    values: np.ndarray
    stderr: np.ndarray
    condition_number: float
    rows: int
    residual_rms: float
    valid: bool = True
    reason: str = ""
    extra: dict = field(default_factory=dict)      # seed's q / p parameters, intercept ...


def rows_every_third(k0: int, k1: int, margin: int = 2) -> np.ndarray:
    """Centre samples j = k0 + margin, k0 + margin + 3, ... < k1 - margin (seed's j = 3 i)."""
    return np.arange(k0 + margin, k1 - margin, 3)


def fit_linear(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float,
               t_tau: float, dt: float, rows: np.ndarray) -> CycleFit:
    """Step 1 on the sample indices ``rows`` (centres j) of the arrays.

    ``c``: C_z, ``alpha``: rad, ``alpha_dot``: rad/s, ``a``: static slope (1/rad),
    ``t_tau`` = l / u (s), ``dt`` sample period (s).  Returns lambda, delta, s.
    """
    Y, Z = _step1_rows(np.asarray(c, float), np.asarray(alpha, float), np.asarray(alpha_dot, float), float(a),
                       float(t_tau), float(dt), np.asarray(rows, np.int64))
    names = LINEAR_NAMES
    sol = _equation_fit(Y, Z, names)
    if isinstance(sol, CycleFit):
        return sol
    Q, cov, r, cond = sol
    lam, beta, s = Q[0], Q[1], Q[2]
    delta = beta - lam * s
    # delta method for delta = beta - lambda s
    se = _delta_method(np.array([[1, 0, 0], [-s, 1, -lam], [0, 0, 1]], dtype=float), cov)
    f = 1.0 + dt * lam / t_tau
    extra = {"q1": delta / f, "q2": lam / f, "q3": s, "intercept": float(Q[3])}
    return CycleFit(names, np.array([lam, delta, s]), se, cond, int(rows.size), float(np.sqrt(np.mean(r * r))),
                    True, "", extra)


def _equation_fit(Y: np.ndarray, Z: np.ndarray, names: tuple):
    """Eq. (14) on the rows [Y], {Z}: (Q, covariance, residual, condition number of the first
    three columns), or the refusing :class:`CycleFit` when fewer than 8 finite rows exist."""
    if Z.size < 8 or not (np.all(np.isfinite(Y)) and np.all(np.isfinite(Z))):
        return CycleFit(names, np.full(3, np.nan), np.full(3, np.nan), math.inf, int(Z.size), math.nan,
                        False, "too few finite rows for the least-squares fit")
    cond = normalised_cond(np.ascontiguousarray(Y[:, :3]))
    Q, cov, r = ols_covariance(Y, Z)
    return Q, cov, r, cond


def _delta_method(g: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Standard errors of g @ (first three parameters), g the 3 x 3 Jacobian of the map."""
    return np.sqrt(np.maximum(np.diag(g @ cov[:3, :3] @ g.T), 0.0))


@njit(cache=True)
def _step1_rows(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float,
                t_tau: float, dt: float, rows: np.ndarray):
    """Rows [Y] and {Z} of the three-point step-1 equation (module docstring), one per centre j."""
    m = rows.size
    Y = np.empty((m, 4))
    Z = np.empty(m)
    for i in range(m):
        jp, jm = rows[i] + 1, rows[i] - 1
        Z[i] = t_tau * (c[jp] - c[jm]) / (2 * dt)
        Y[i, 0] = a * 0.5 * (alpha[jp] + alpha[jm]) - 0.5 * (c[jp] + c[jm])
        Y[i, 1] = t_tau * (alpha[jp] - alpha[jm]) / (2 * dt)
        Y[i, 2] = t_tau * t_tau * (alpha_dot[jp] - alpha_dot[jm]) / (2 * dt)
        Y[i, 3] = 1.0
    return Y, Z


def simulate_c1(alpha: NDArray[np.float64], a: float, lam: float, delta: float, t_tau: float, dt: float) -> np.ndarray:
    """C_z1 of Eq. (8) driven by ``alpha``, trapezoidal (Tustin) rule, from rest at alpha[0].

    Written C_z1 = delta alpha + x with t_tau x' + lambda x = lambda (a - delta) alpha, so
    no derivative of alpha is needed.
    """
    alpha = np.ascontiguousarray(alpha, dtype=float)
    X = lag_response(alpha, lam, t_tau, dt)
    return delta * alpha + (a - delta) * X


def fit_nonlinear(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64],
                  delta_c: NDArray[np.float64], a: float, linear: tuple, t_tau: float, dt: float,
                  rows: np.ndarray, start: int = 0) -> CycleFit:
    """Step 2 (Eqs. 15-18) on the centre samples ``rows``; ``linear`` = (lambda, delta, s).

    ``delta_c`` is Delta C_z(alpha) of Eq. (10) (conditioned like the other signals);
    C_z1 is simulated from sample ``start`` of the arrays.  Returns w, d, e.
    """
    lam, dlt, s = linear
    c1 = np.full(np.shape(c), np.nan)
    c1[start:] = simulate_c1(alpha[start:], a, lam, dlt, t_tau, dt)
    z2 = c - c1 - s * t_tau * alpha_dot
    jp, jm = rows + 1, rows - 1
    Z = t_tau ** 2 * (z2[jp] - 2 * z2[rows] + z2[jm]) / (dt * dt)
    Y = np.column_stack([
        -t_tau * (z2[jp] - z2[jm]) / (2 * dt),
        -(z2[rows] + delta_c[rows]),
        -t_tau * (delta_c[jp] - delta_c[jm]) / (2 * dt),
        np.ones(rows.size),
    ])
    names = NONLINEAR_NAMES
    sol = _equation_fit(Y, Z, names)
    if isinstance(sol, CycleFit):
        return sol
    Q, cov, r, cond = sol
    d, w, we = Q[0], Q[1], Q[2]
    if not w > 0:
        return CycleFit(names, np.array([w, d, np.nan]), np.full(3, np.nan), cond, int(rows.size),
                        float(np.sqrt(np.mean(r * r))), False, f"identified w_z = {w:.3g} is not positive")
    e = we / w
    vals = np.array([w, d, e])
    se = _delta_method(np.array([[0, 1, 0], [1, 0, 0], [0, -we / w ** 2, 1 / w]], dtype=float), cov)
    dp = 2 * t_tau ** 2 + d * t_tau * dt + dt * dt * w
    dm = 2 * t_tau ** 2 - d * t_tau * dt + dt * dt * w
    extra = {"p1": w / dp, "p2": w * e / dp, "p3": w / dm, "p4": w * e / dm, "intercept": float(Q[3])}
    return CycleFit(names, vals, se, cond, int(rows.size), float(np.sqrt(np.mean(r * r))), True, "", extra)


@dataclass
class Aggregate:
    """Average over cycles (seed: 4 cycles for lift, 6 for moment)."""

    names: tuple
    mean: np.ndarray
    scatter: np.ndarray       # sample standard deviation across cycles (ddof = 1; NaN for 1 cycle)
    stderr: np.ndarray        # standard error of the mean from the per-cycle LS errors
    cycles: int


def aggregate(fits: list[CycleFit]) -> Aggregate | None:
    """Mean, scatter and standard error of the mean of valid per-cycle fits."""
    good = [f for f in fits if f.valid]
    if not good:
        return None
    V = np.array([f.values for f in good])
    S = np.array([f.stderr for f in good])
    n = len(good)
    mean = V.mean(axis=0)
    scatter = V.std(axis=0, ddof=1) if n > 1 else np.full(V.shape[1], np.nan)
    stderr = np.sqrt(np.sum(S * S, axis=0)) / n
    return Aggregate(good[0].names, mean, scatter, stderr, n)

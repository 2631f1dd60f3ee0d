"""Output-error estimator: Eqs. (7)-(9) integrated in time, fitted to the measured C_z.

Why
---
The LSP of seed 000 (:mod:`.lsp`) is an equation-error fit: the measured C_z (containing the
accelerometer noise) and alpha'' (a second difference of measured signals) are regressors, so
their noise biases the coefficients (errors in variables; lambda_L is low by 30 % at 1 %
accelerometer noise).  Here only alpha and alpha' are inputs; the model output is simulated
and compared with the measured C_z, whose noise enters as output error, which least squares
does not bias.

Linear step (Eqs. 7-8)
----------------------
Writing C_z1 = delta alpha + x with t_tau x' + lambda x = lambda (a - delta) alpha,

    C_z = a X_lambda + delta (alpha - X_lambda) + s t_tau alpha' + c0 + x0 p^k,

X_lambda = the first-order lag lambda / (t_tau s + lambda) of alpha (trapezoidal rule, from
rest at the first sample), p^k its free response from the unknown initial state x0, c0 an
offset (transducer offsets).  For a given lambda this is linear in (delta, s, c0, x0), so the
fit is a one-dimensional search over lambda with the linear parameters projected out
(variable projection; Brent's method on log lambda, bracketed by a grid on the first fit of a
run and around the previous estimate afterwards).

Nonlinear step (Eq. 9)
----------------------
With (lambda, delta, s) fixed, Z2 = C_z - C_z1 - s t_tau alpha' is fitted with
C_z2 = -w (1 + e t_tau s) / (t_tau^2 s^2 + d t_tau s + w) Delta C_z (trapezoidal rule) plus
an offset and the two free modes, by :func:`scipy.optimize.least_squares` on (w, d, e) with
the linear nuisance parameters projected out.

Standard errors
---------------
From the Jacobian J at the solution.  The residual is conditioned (low-passed) sensor noise,
strongly correlated over tens of samples, so s^2 (J^T J)^-1 would be several times too small;
the covariance is the heteroscedasticity-and-autocorrelation-consistent (Newey-West,
Bartlett-weighted) sandwich (J^T J)^-1 S (J^T J)^-1 with S = sum_l w_l sum_t u_t u_(t-l)^T,
u_t = J_t r_t, over lags up to the correlation length of the conditioning filter.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import numpy as np
from numba import njit
from scipy import optimize, signal

from .lag import lag_response, lag_response_and_slope
from .linalg import (
    column_norms,
    cond_from_gram,
    gram,
    hac_covariance,
    hac_from_gram,
    normalised_cond,
    scaled_gram,
    scaled_rhs,
    solve_normal,
)
from .lsp import LINEAR_NAMES, NONLINEAR_NAMES, CycleFit, simulate_c1

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

LAMBDA_RANGE = (1.0e-3, 20.0)
_GRID = np.geomspace(*LAMBDA_RANGE, 28)


# -- linear step ----------------------------------------------------------------------------
@njit(cache=True)
def _vp_cost(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float, lam: float,
             t_tau: float, dt: float) -> float:
    """Residual sum of squares of the linear model for one lambda, linear parameters
    (delta, s, c0, x0) projected out by normal equations on unit-norm columns.

    The lag response X (:func:`.lag.lag_response`) is formed on the fly, in the same arithmetic."""
    n = alpha.size
    den = 2.0 * t_tau + lam * dt
    pl = (2.0 * t_tau - lam * dt) / den
    gl = lam * dt / den
    eps = lam * dt / (2.0 * t_tau)
    p = (1.0 - eps) / (1.0 + eps)
    G = np.zeros((4, 4))
    rhs = np.zeros(4)
    col = np.empty(4)
    hom = 1.0
    yy = 0.0
    x = alpha[0]
    for i in range(n):
        if i > 0:
            x = pl * x + gl * (alpha[i] + alpha[i - 1])
        col[0] = alpha[i] - x
        col[1] = t_tau * alpha_dot[i]
        col[2] = 1.0
        col[3] = hom
        y = c[i] - a * x
        for j in range(4):
            rhs[j] += col[j] * y
            for k in range(j, 4):
                G[j, k] += col[j] * col[k]
        yy += y * y
        hom *= p
    for j in range(4):
        for k in range(j):
            G[j, k] = G[k, j]
    sc = np.empty(4)
    for j in range(4):
        sc[j] = math.sqrt(G[j, j]) if G[j, j] > 0 else 1.0
    for j in range(4):
        rhs[j] /= sc[j]
        for k in range(4):
            G[j, k] /= sc[j] * sc[k]
    th = np.linalg.solve(G, rhs)
    # r.r = y.y - 2 th.A^T y + th.G th = y.y - th.rhs for the LS solution
    val = yy - np.dot(th, rhs)
    return max(val, 0.0)


@njit(cache=True)
def _brent_loglam(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float,
                  t_tau: float, dt: float, lo: float, hi: float, tol: float) -> float:
    """Brent's minimisation of the projected cost over log lambda in [lo, hi]."""
    golden = 0.3819660112501051
    x = w = v = lo + golden * (hi - lo)
    fx = fw = fv = _vp_cost(c, alpha, alpha_dot, a, math.exp(x), t_tau, dt)
    d = e = 0.0
    for _ in range(100):
        m = 0.5 * (lo + hi)
        tol1 = tol * abs(x) + 1e-10
        tol2 = 2.0 * tol1
        if abs(x - m) <= tol2 - 0.5 * (hi - lo):
            break
        use_golden = True
        if abs(e) > tol1:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and p > q * (lo - x) and p < q * (hi - x):
                e = d
                d = p / q
                u = x + d
                if u - lo < tol2 or hi - u < tol2:
                    d = tol1 if m >= x else -tol1
                use_golden = False
        if use_golden:
            e = (hi - x) if x < m else (lo - x)
            d = golden * e
        u = x + (d if abs(d) >= tol1 else (tol1 if d > 0 else -tol1))
        fu = _vp_cost(c, alpha, alpha_dot, a, math.exp(u), t_tau, dt)
        if fu <= fx:
            if u < x:
                hi = x
            else:
                lo = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                lo = u
            else:
                hi = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return x


def linear_model(alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float, lam: float, delta: float,
                 s: float, t_tau: float, dt: float, c0: float = 0.0, x0: float = 0.0) -> NDArray[np.float64]:
    """C_z of Eqs. (7)-(8) for inputs alpha (rad), alpha' (rad/s): a X + delta (alpha - X)
    + s t_tau alpha' + c0 + x0 p^k (re-simulation for hysteresis loops)."""
    alpha = np.ascontiguousarray(alpha, float)
    X = lag_response(alpha, lam, t_tau, dt)
    out = a * X + delta * (alpha - X) + s * t_tau * np.asarray(alpha_dot, float) + c0
    if x0 != 0.0:
        eps = lam * dt / (2 * t_tau)
        out = out + x0 * ((1 - eps) / (1 + eps)) ** np.arange(alpha.size)
    return out


@njit(cache=True)
def _linear_solution(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64], a: float,
                     lam: float, t_tau: float, dt: float, lags: int):
    """For a given lambda: the linear parameters (delta, s, c0, x0), the residual, the
    Jacobian (columns lambda, delta, s, c0, x0), its HAC covariance and the condition number
    of its first three columns."""
    n = alpha.size
    X, dX = lag_response_and_slope(alpha, lam, t_tau, dt)
    eps = lam * dt / (2.0 * t_tau)
    pole = (1.0 - eps) / (1.0 + eps)
    # d pole / d lambda = -(dt / t_tau) / (1 + eps)^2
    dpole = -(dt / t_tau) / (1.0 + eps) ** 2
    A = np.empty((n, 4))
    y = np.empty(n)
    hom = 1.0
    for i in range(n):
        A[i, 0] = alpha[i] - X[i]
        A[i, 1] = t_tau * alpha_dot[i]
        A[i, 2] = 1.0
        A[i, 3] = hom
        y[i] = c[i] - a * X[i]
        hom *= pole
    th = solve_normal(A, y)
    J = np.empty((n, 5))
    r = np.empty(n)
    hom = 1.0
    for i in range(n):
        r[i] = y[i] - (th[0] * A[i, 0] + th[1] * A[i, 1] + th[2] + th[3] * A[i, 3])
        # d model / d lambda: (a - delta) dX + x0 d(p^k)/d lambda, d(p^k)/d lambda = k p^(k-1) dp
        dhom = i * hom * dpole if i > 0 else 0.0
        if i > 0:
            hom *= pole
        J[i, 0] = (a - th[0]) * dX[i] + th[3] * dhom
        for j in range(4):
            J[i, j + 1] = A[i, j]
    G = gram(J)
    cov = hac_from_gram(J, r, G, lags)
    cond = cond_from_gram(G[:3, :3].copy())
    return th, r, J, cov, cond


def fit_linear(c: npt.ArrayLike, alpha: npt.ArrayLike, alpha_dot: npt.ArrayLike, a: float, t_tau: float, dt: float,
               lags: int,
               lam0: float | None = None) -> tuple[CycleFit, dict]:
    """Output-error fit of (lambda, delta, s) over the whole arrays given.

    Returns the fit and a dict with the Jacobian ``J`` (columns lambda, delta, s, c0, x0),
    the residual ``r`` and the full parameter vector ``theta`` (for per-cycle one-step
    estimates, :func:`one_step`).
    """
    c = np.ascontiguousarray(c, float)
    alpha = np.ascontiguousarray(alpha, float)
    alpha_dot = np.ascontiguousarray(alpha_dot, float)
    names = LINEAR_NAMES
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(alpha)) and np.all(np.isfinite(alpha_dot))):
        return CycleFit(names, np.full(3, np.nan), np.full(3, np.nan), math.inf, c.size, math.nan, False,
                        "non-finite samples in the fit window"), {}

    def cost(loglam: float) -> float:
        return _vp_cost(c, alpha, alpha_dot, a, math.exp(loglam), t_tau, dt)

    lo, hi = math.log(LAMBDA_RANGE[0]), math.log(LAMBDA_RANGE[1])

    def grid_bracket():
        costs = [cost(math.log(v)) for v in _GRID]
        i = int(np.argmin(costs))
        return math.log(_GRID[max(i - 1, 0)]), math.log(_GRID[min(i + 1, _GRID.size - 1)])

    if lam0 is not None and LAMBDA_RANGE[0] < lam0 < LAMBDA_RANGE[1]:
        b_lo, b_hi = max(math.log(lam0 / 1.5), lo), min(math.log(lam0 * 1.5), hi)
    else:
        b_lo, b_hi = grid_bracket()
    # log-lambda tolerance 1e-6: far below the statistical uncertainty of lambda (>= 1e-4)
    x = _brent_loglam(c, alpha, alpha_dot, a, t_tau, dt, b_lo, b_hi, 1e-6)
    if lam0 is not None and (x - b_lo < 1e-3 or b_hi - x < 1e-3) and (b_lo > lo or b_hi < hi):
        b_lo, b_hi = grid_bracket()             # minimum at the edge of the bracket: search all
        x = _brent_loglam(c, alpha, alpha_dot, a, t_tau, dt, b_lo, b_hi, 1e-6)
    lam = math.exp(x)
    th, r, J, cov, cond = _linear_solution(c, alpha, alpha_dot, a, lam, t_tau, dt, int(lags))
    se = np.sqrt(np.maximum(np.diag(cov)[:3], 0.0))
    vals = np.array([lam, th[0], th[1]])
    fit = CycleFit(names, vals, se, cond, int(c.size), float(np.sqrt(np.mean(r * r))), True, "",
                   {"intercept": float(th[2]), "x0": float(th[3]), "edge": bool(x - lo < 1e-3 or hi - x < 1e-3)})
    if fit.extra["edge"]:
        fit.valid = False
        fit.reason = f"lambda at the edge of its search range {LAMBDA_RANGE}"
    theta = np.concatenate(([lam], th))
    return fit, {"J": J, "r": r, "theta": theta}


def one_step(J: np.ndarray, r: np.ndarray, theta: np.ndarray, sl: slice) -> np.ndarray:
    """Gauss-Newton step from the window solution using only the samples ``sl``.

    Gives a per-cycle estimate (asymptotically equivalent to a separate fit on that cycle)
    for the scatter across cycles without refitting.  Returns the first three parameters.
    """
    start, stop, _ = sl.indices(r.size)
    return _one_step(J, r, np.asarray(theta, float), start, stop)


@njit(cache=True)
def _one_step(J: NDArray[np.float64], r: NDArray[np.float64], theta: NDArray[np.float64], start: int,
              stop: int) -> NDArray[np.float64]:
    Jc = J[start:stop]
    norms = column_norms(Jc)
    keep = np.nonzero(norms > 1e-6 * max(norms.max(), 1e-300))[0]
    step = np.zeros(theta.size)
    if keep.size >= 3:
        Js = np.ascontiguousarray(Jc[:, keep])
        nk = norms[keep]
        try:
            sol = np.linalg.solve(scaled_gram(Js, nk), scaled_rhs(Js, nk, np.ascontiguousarray(r[start:stop])))
        except Exception:  # singular
            sol = np.full(keep.size, np.nan)
        step[keep] = sol / nk
    return (theta + step)[:3]


# -- nonlinear step -------------------------------------------------------------------------
def _stall_tf(w: float, d: float, e: float, t_tau: float, dt: float):
    """Eq. (9) transfer -w (1 + e t s) / (t^2 s^2 + d t s + w), trapezoidal rule: (b, a)."""
    c = 2.0 / dt
    n1, n0 = -w * e * t_tau, -w
    d2, d1, d0 = t_tau * t_tau, d * t_tau, w
    a0 = d2 * c * c + d1 * c + d0
    a = np.array([1.0, (2 * d0 - 2 * d2 * c * c) / a0, (d2 * c * c - d1 * c + d0) / a0])
    b = np.array([(n1 * c + n0) / a0, 2 * n0 / a0, (n0 - n1 * c) / a0])
    return b, a


def stall_model(delta_c: NDArray[np.float64], w: float, d: float, e: float, t_tau: float,
                dt: float) -> NDArray[np.float64]:
    """C_z2 of Eq. (9) driven by Delta C_z, from steady state at the first sample."""
    b, a = _stall_tf(w, d, e, t_tau, dt)
    zi = signal.lfilter_zi(b, a) * delta_c[0]
    return signal.lfilter(b, a, delta_c, zi=zi)[0]


def _stall_basis(delta_c: NDArray[np.float64], w: float, d: float, e: float, t_tau: float, dt: float):
    b, a = _stall_tf(w, d, e, t_tau, dt)
    base = signal.lfilter(b, a, delta_c, zi=signal.lfilter_zi(b, a) * delta_c[0])[0]
    n = delta_c.size
    zeros = np.zeros(n)
    homs = [signal.lfilter(b, a, zeros, zi=np.eye(len(a) - 1)[i])[0] for i in range(len(a) - 1)]
    A = np.column_stack([np.ones(n)] + homs)
    return base, A


def fit_nonlinear(c: NDArray[np.float64], alpha: NDArray[np.float64], alpha_dot: NDArray[np.float64],
                  delta_c: NDArray[np.float64], a: float, linear: tuple, t_tau: float, dt: float,
                  window: slice, lags: int, x0: Sequence[float] | np.ndarray | None = None) -> CycleFit:
    """Output-error fit of (w, d, e) of Eq. (9) on ``window`` of the arrays.

    C_z1 is simulated from the first sample of the arrays (the margin before the window
    lets its start transient decay); ``x0`` an initial guess (w, d, e).
    """
    lam, dlt, s = linear
    names = NONLINEAR_NAMES
    c1 = simulate_c1(alpha, a, lam, dlt, t_tau, dt)
    z2 = (c - c1 - s * t_tau * alpha_dot)[window]
    dcw = np.asarray(delta_c, float)[window]
    if not (np.all(np.isfinite(z2)) and np.all(np.isfinite(dcw))):
        return CycleFit(names, np.full(3, np.nan), np.full(3, np.nan), math.inf, z2.size, math.nan, False,
                        "non-finite samples in the fit window")
    if np.ptp(dcw) == 0:
        return CycleFit(names, np.full(3, np.nan), np.full(3, np.nan), math.inf, z2.size, math.nan, False,
                        "Delta C_z constant over the window: no stall excursion to fit")

    def resid(p: NDArray[np.float64]) -> NDArray[np.float64]:
        base, A = _stall_basis(dcw, p[0], p[1], p[2], t_tau, dt)
        y = z2 - base
        th = solve_normal(A, y)
        return y - A @ th

    starts = [np.array([0.05, 0.3, 0.0])]
    if x0 is not None and np.all(np.isfinite(x0)) and x0[0] > 0:
        starts.insert(0, np.asarray(x0, float))
    lb, ub = np.array([1e-4, -5.0, -20.0]), np.array([10.0, 20.0, 20.0])
    best = None
    for p0 in starts:
        p0 = np.clip(p0, lb + 1e-9, ub - 1e-9)
        res = optimize.least_squares(resid, p0, bounds=(lb, ub), x_scale="jac", xtol=1e-10, ftol=1e-12,
                                     max_nfev=200)
        if best is None or res.cost < best.cost:
            best = res
    assert best is not None          # starts is not empty
    p = best.x
    r = resid(p)
    J = best.jac
    J = np.ascontiguousarray(J, float)
    cov = hac_covariance(J, r, int(lags))
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return CycleFit(names, p.copy(), se, normalised_cond(J), int(z2.size), float(np.sqrt(np.mean(r * r))), True, "",
                    {"nfev": int(best.nfev)})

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

import numpy as np
from numba import njit
from scipy import optimize, signal

from .lsp import LINEAR_NAMES, NONLINEAR_NAMES, CycleFit, simulate_c1

LAMBDA_RANGE = (1.0e-3, 20.0)
_GRID = np.geomspace(*LAMBDA_RANGE, 28)


# -- covariance -----------------------------------------------------------------------------
def bartlett_smooth(U: np.ndarray, lags: int) -> np.ndarray:
    """V[t] = sum_l (1 - |l| / (L + 1)) U[t - l], |l| <= L (zero outside), by two box sums."""
    n = U.shape[0]
    L = lags
    c = np.cumsum(np.vstack([np.zeros((1, U.shape[1])), U]), axis=0)
    # causal box over the zero-extended U: V1[i] = sum_{j=0..L} U[i-j], i < n + L
    i = np.arange(n + L)
    V1 = c[np.minimum(i + 1, n)] - c[np.maximum(i - L, 0)]
    c2 = np.cumsum(np.vstack([np.zeros((1, U.shape[1])), V1]), axis=0)
    # anti-causal box: V2[t] = sum_{j=0..L} V1[t+j]
    t = np.arange(n)
    V2 = c2[t + L + 1] - c2[t]
    return V2 / (L + 1.0)


@njit(cache=True)
def _hac_meat(U, lags):
    """sum_t u_t v_t^T with v = Bartlett-weighted sum of u over |l| <= lags (one pass each way)."""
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
    meat = np.zeros((p, p))
    run2 = np.zeros(p)
    for i in range(L + 1):
        for k in range(p):
            run2[k] += V1[i, k]
    for t in range(n):
        for a in range(p):
            for b in range(p):
                meat[a, b] += U[t, a] * run2[b]
        for k in range(p):
            run2[k] -= V1[t, k]
            if t + L + 1 < n + L:
                run2[k] += V1[t + L + 1, k]
    return meat / (L + 1.0)


def _inv(G):
    try:
        return np.linalg.inv(G)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(G)


def hac_covariance(J: np.ndarray, r: np.ndarray, lags: int) -> np.ndarray:
    """Newey-West sandwich covariance of least-squares parameters (Bartlett weights)."""
    n, p = J.shape
    norms = np.linalg.norm(J, axis=0)
    norms[norms == 0] = 1.0
    Js = J / norms
    bread = _inv(Js.T @ Js)
    U = np.ascontiguousarray(Js * r[:, None])
    lags = int(max(0, min(lags, n // 3)))
    meat = _hac_meat(U, lags) if lags > 0 else U.T @ U
    meat = 0.5 * (meat + meat.T)
    cov = bread @ meat @ bread
    return cov / np.outer(norms, norms)


def _cond(J: np.ndarray) -> float:
    """Condition number of J with unit-norm columns (from the Gram matrix)."""
    norms = np.linalg.norm(J, axis=0)
    keep = norms > 0
    if not np.all(np.isfinite(J)) or not keep.any():
        return math.inf
    Js = J[:, keep] / norms[keep]
    ev = np.linalg.eigvalsh(Js.T @ Js)
    if ev[0] <= 0:
        return math.inf
    return float(math.sqrt(ev[-1] / ev[0]))


# -- linear step ----------------------------------------------------------------------------
@njit(cache=True)
def lag_response_and_slope(alpha, lam, t_tau, dt):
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
def lag_response(alpha, lam, t_tau, dt):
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


@njit(cache=True)
def _vp_cost(c, alpha, alpha_dot, a, lam, t_tau, dt):
    """Residual sum of squares of the linear model for one lambda, linear parameters
    (delta, s, c0, x0) projected out by normal equations on unit-norm columns."""
    n = alpha.size
    X = lag_response(alpha, lam, t_tau, dt)
    eps = lam * dt / (2.0 * t_tau)
    p = (1.0 - eps) / (1.0 + eps)
    G = np.zeros((4, 4))
    rhs = np.zeros(4)
    col = np.empty(4)
    hom = 1.0
    yy = 0.0
    for i in range(n):
        col[0] = alpha[i] - X[i]
        col[1] = t_tau * alpha_dot[i]
        col[2] = 1.0
        col[3] = hom
        y = c[i] - a * X[i]
        for j in range(4):
            rhs[j] += col[j] * y
            for k in range(4):
                G[j, k] += col[j] * col[k]
        yy += y * y
        hom *= p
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
def _brent_loglam(c, alpha, alpha_dot, a, t_tau, dt, lo, hi, tol):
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


def _lag_basis(alpha, alpha_dot, lam, t_tau, dt):
    X = lag_response(alpha, lam, t_tau, dt)
    eps = lam * dt / (2 * t_tau)
    hom = ((1 - eps) / (1 + eps)) ** np.arange(alpha.size)
    A = np.column_stack([alpha - X, t_tau * alpha_dot, np.ones(alpha.size), hom])
    return X, A


def _solve(A, y):
    """Least squares by the normal equations on unit-norm columns (4-6 columns)."""
    norms = np.sqrt(np.einsum("ij,ij->j", A, A))
    norms[norms == 0] = 1.0
    As = A / norms
    G = As.T @ As
    try:
        th = np.linalg.solve(G, As.T @ y)
    except np.linalg.LinAlgError:
        th, *_ = np.linalg.lstsq(As, y, rcond=1e-12)
    return th / norms


def linear_model(alpha, alpha_dot, a, lam, delta, s, t_tau, dt, c0=0.0, x0=0.0):
    """C_z of Eqs. (7)-(8) for inputs alpha, alpha' (re-simulation for hysteresis loops)."""
    X, A = _lag_basis(np.asarray(alpha, float), np.asarray(alpha_dot, float), lam, t_tau, dt)
    return a * X + A @ np.array([delta, s, c0, x0])


def fit_linear(c, alpha, alpha_dot, a: float, t_tau: float, dt: float, lags: int,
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

    def cost(loglam):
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
    X, dX = lag_response_and_slope(alpha, lam, t_tau, dt)
    eps = lam * dt / (2 * t_tau)
    pole = (1 - eps) / (1 + eps)
    k = np.arange(alpha.size)
    hom = pole ** k
    A = np.column_stack([alpha - X, t_tau * alpha_dot, np.ones(alpha.size), hom])
    y = c - a * X
    th = _solve(A, y)
    model = a * X + A @ th
    r = c - model
    # d model / d lambda: a X - delta X + x0 p^k, with dp/dlambda = -(dt / t_tau) / (1 + eps)^2
    dpole = -(dt / t_tau) / (1 + eps) ** 2
    dhom = np.zeros(alpha.size)
    dhom[1:] = k[1:] * pole ** (k[1:] - 1) * dpole
    dmodel = (a - th[0]) * dX + th[3] * dhom
    J = np.column_stack([dmodel, A])
    cov = hac_covariance(J, r, lags)
    se = np.sqrt(np.maximum(np.diag(cov)[:3], 0.0))
    vals = np.array([lam, th[0], th[1]])
    fit = CycleFit(names, vals, se, _cond(J[:, :3]), int(c.size), float(np.sqrt(np.mean(r * r))), True, "",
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
    Jc = J[sl]
    rc = r[sl]
    norms = np.sqrt(np.einsum("ij,ij->j", Jc, Jc))
    keep = norms > 1e-6 * max(norms.max(), 1e-300)
    step = np.zeros(theta.size)
    if keep.sum() >= 3:
        Js = Jc[:, keep] / norms[keep]
        try:
            sol = np.linalg.solve(Js.T @ Js, Js.T @ rc)
        except np.linalg.LinAlgError:
            sol = np.full(int(keep.sum()), np.nan)
        step[keep] = sol / norms[keep]
    return (theta + step)[:3]


# -- nonlinear step -------------------------------------------------------------------------
def _stall_tf(w, d, e, t_tau, dt):
    """Eq. (9) transfer -w (1 + e t s) / (t^2 s^2 + d t s + w), trapezoidal rule: (b, a)."""
    c = 2.0 / dt
    n1, n0 = -w * e * t_tau, -w
    d2, d1, d0 = t_tau * t_tau, d * t_tau, w
    a0 = d2 * c * c + d1 * c + d0
    a = np.array([1.0, (2 * d0 - 2 * d2 * c * c) / a0, (d2 * c * c - d1 * c + d0) / a0])
    b = np.array([(n1 * c + n0) / a0, 2 * n0 / a0, (n0 - n1 * c) / a0])
    return b, a


def stall_model(delta_c, w, d, e, t_tau, dt):
    """C_z2 of Eq. (9) driven by Delta C_z, from steady state at the first sample."""
    b, a = _stall_tf(w, d, e, t_tau, dt)
    zi = signal.lfilter_zi(b, a) * delta_c[0]
    return signal.lfilter(b, a, delta_c, zi=zi)[0]


def _stall_basis(delta_c, w, d, e, t_tau, dt):
    b, a = _stall_tf(w, d, e, t_tau, dt)
    base = signal.lfilter(b, a, delta_c, zi=signal.lfilter_zi(b, a) * delta_c[0])[0]
    n = delta_c.size
    zeros = np.zeros(n)
    homs = [signal.lfilter(b, a, zeros, zi=np.eye(len(a) - 1)[i])[0] for i in range(len(a) - 1)]
    A = np.column_stack([np.ones(n)] + homs)
    return base, A


def fit_nonlinear(c, alpha, alpha_dot, delta_c, a: float, linear: tuple, t_tau: float, dt: float,
                  window: slice, lags: int, x0=None) -> CycleFit:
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

    def resid(p):
        base, A = _stall_basis(dcw, p[0], p[1], p[2], t_tau, dt)
        y = z2 - base
        th = _solve(A, y)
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
    p = best.x
    r = resid(p)
    J = best.jac
    cov = hac_covariance(J, r, lags)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return CycleFit(names, p.copy(), se, _cond(J), int(z2.size), float(np.sqrt(np.mean(r * r))), True, "",
                    {"nfev": int(best.nfev)})

"""The store model: structure (seed 000 Eqs. 1-2) with ONERA aerodynamics (Eqs. 7-10).

State vector ``x`` (index constants ``X_*``)::

    [h, h_dot, phi, phi_dot, C_L1, C_L2, C_L2_dot, C_M1, C_M2, C_M2_dot]

h in m (positive opposite to lift), phi in rad (nose-up), coefficients dimensionless.
Displacements are total values; the static equilibrium (h_bar, phi_bar) of
:func:`static_equilibrium` is the fixed point of the same equations.

Equations (rig-model.md), t_tau = l/u, q = rho u^2/2, z in {L, M}::

    m h'' - m_m X_m phi'' + C_h h' + K_h h = -q S0 C_L                      (1)
    J_e phi'' - m_m X_m h'' + C_phi phi' + K_phi phi = q S0 l C_M            (2)
    alpha = theta0 + phi + h'/u + alpha_G
    C_z = C_z1 + C_z2 + s_z t_tau alpha'                                    (7)
    t_tau C_z1' + lambda_z C_z1 = lambda_z a_z alpha + t_tau delta_z alpha'   (8)
    t_tau^2 C_z2'' + d_z t_tau C_z2' + w_z C_z2 = -w_z (dC_z + e_z t_tau dC_z') (9)

alpha' contains h''/u, so the s_z terms of (7) add apparent mass to (1)-(2); the 2x2 system
is solved for (h'', phi'') each evaluation.  The quasi-steady model replaces (7)-(9) by the
static curve C_z = C_z0(alpha).  DOF locks hold phi (plunge-only) or h (pitch-only) fixed.
Extra physics (Coulomb friction, freeplay, cubic stiffness, quadratic damping, amplitude
stops) enter the restoring terms; see :class:`store_rig.model.params.ExtraPhysics`.

Integration: classical RK4 at ``dt / substeps``; the inputs alpha_G (with its derivative,
cubic Hermite between samples) and u (linear) are given per output sample.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from . import params as P

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike

X_H, X_HD, X_PHI, X_PD, X_CL1, X_CL2, X_CL2D, X_CM1, X_CM2, X_CM2D = range(10)
N_STATE = 10

#: Columns of the per-sample output rows of :func:`advance` / :class:`Plant`.
OUTPUT_FIELDS = ("h", "h_dot", "h_ddot", "phi", "phi_dot", "phi_ddot", "alpha", "c_l", "c_m",
                 "c_l1", "c_l2", "c_l2_dot", "c_m1", "c_m2", "c_m2_dot", "airspeed")
N_OUT = len(OUTPUT_FIELDS)
U_MIN = 1.0e-3      # m/s, below this the airstream is taken as off


@njit(cache=True)
def stall_delta(alpha: float, p: np.ndarray, base: int) -> tuple[float, float]:
    """Delta C_z of Eq. (10) and its slope d Delta C_z / d alpha (chosen quadratic curve)."""
    a_s = p[base + P.A_ALPHA_S]
    k = p[base + P.A_K]
    aa = abs(alpha)
    if aa <= a_s or k == 0.0:
        return 0.0, 0.0
    s = 1.0 if alpha > 0 else -1.0
    x = aa - a_s
    return s * k * x * x, 2.0 * k * x


@njit(cache=True)
def static_coefficient(alpha: float, p: np.ndarray, base: int) -> float:
    """Static curve C_z0(alpha) = a_z alpha - Delta C_z(alpha) (Eq. 10)."""
    dc, _ = stall_delta(alpha, p, base)
    return p[base + P.A_A] * alpha - dc


@njit(cache=True)
def _restoring_h(h: float, hd: float, p: np.ndarray) -> float:
    """Structural force on plunge other than inertia, N (damping, springs, friction)."""
    f = -p[P.P_CH] * hd - p[P.P_KH] * h - p[P.P_K3_H] * h * h * h
    if p[P.P_FRIC_H] > 0.0:
        f -= p[P.P_FRIC_H] * math.tanh(hd / p[P.P_FRIC_V])
    return f


@njit(cache=True)
def _restoring_phi(phi: float, pd: float, p: np.ndarray) -> float:
    """Structural moment on pitch other than inertia, N m."""
    fp = p[P.P_FREEPLAY]
    if phi > fp:
        el = phi - fp
    elif phi < -fp:
        el = phi + fp
    else:
        el = 0.0
    mo = -p[P.P_CPHI] * pd - p[P.P_KPHI] * el - p[P.P_K3_PHI] * phi * phi * phi
    mo -= p[P.P_C2_PHI] * pd * abs(pd)
    if p[P.P_FRIC_PHI] > 0.0:
        mo -= p[P.P_FRIC_PHI] * math.tanh(pd / p[P.P_FRIC_V])
    stop = p[P.P_STOP]
    if stop > 0.0:
        rel = phi - p[P.P_STOP_CENTER]
        if rel > stop:
            mo -= p[P.P_STOP_K] * (rel - stop) + p[P.P_STOP_C] * pd
        elif rel < -stop:
            mo -= p[P.P_STOP_K] * (rel + stop) + p[P.P_STOP_C] * pd
    return mo


@njit(cache=True)
def derivs(x: np.ndarray, ag: float, agd: float, u: float, p: np.ndarray, xdot: np.ndarray,
           aux: np.ndarray) -> None:
    """Right-hand side of Eqs. (1)-(2), (7)-(9).

    Fills ``xdot`` (d x / dt) and ``aux`` = [h'', phi'', alpha, alpha', C_L, C_M].
    ``ag`` rad, ``agd`` rad/s, ``u`` m/s.

    One function of about 100 lines on purpose: it is the numba kernel called four times per
    RK4 substep, and keeping the equations in one body, in the seed's order, avoids call
    overhead and lets the equations be checked against the seed side by side.
    """
    h = x[X_H]
    hd = x[X_HD]
    phi = x[X_PHI]
    pd = x[X_PD]
    dof = int(p[P.P_DOF])
    unsteady = p[P.P_AERO] == 0.0
    lb = P.P_L_BASE
    mb = P.P_M_BASE
    fh = _restoring_h(h, hd, p)
    mphi = _restoring_phi(phi, pd, p)
    m = p[P.P_M]
    mx = p[P.P_MM_XM]
    je = p[P.P_JE]
    s0 = p[P.P_S0]
    ll = p[P.P_L]
    for i in range(N_STATE):
        xdot[i] = 0.0
    air = u > U_MIN
    if air:
        q = 0.5 * p[P.P_RHO] * u * u
        tt = ll / u
        alpha0 = p[P.P_THETA0] + phi + hd / u + ag
    else:
        q = 0.0
        tt = 0.0
        alpha0 = p[P.P_THETA0] + phi + ag
    # Aerodynamic coefficients split as C = c0 + c1 * h'' (c1 from the alpha' terms).
    if not air:
        cl0 = 0.0
        cl1 = 0.0
        cm0 = 0.0
        cm1 = 0.0
    elif unsteady:
        ad_part = pd + agd
        cl0 = x[X_CL1] + x[X_CL2] + p[lb + P.A_S] * tt * ad_part
        cl1 = p[lb + P.A_S] * tt / u
        cm0 = x[X_CM1] + x[X_CM2] + p[mb + P.A_S] * tt * ad_part
        cm1 = p[mb + P.A_S] * tt / u
    else:
        cl0 = static_coefficient(alpha0, p, lb)
        cl1 = 0.0
        cm0 = static_coefficient(alpha0, p, mb)
        cm1 = 0.0
    # m11 h'' + m12 phi'' = r1 ; m21 h'' + m22 phi'' = r2
    m11 = m + q * s0 * cl1
    m12 = -mx
    r1 = fh - q * s0 * cl0
    m21 = -mx - q * s0 * ll * cm1
    m22 = je
    r2 = mphi + q * s0 * ll * cm0
    if dof == 0:          # plunge only
        hdd = r1 / m11
        pdd = 0.0
        pd = 0.0
    elif dof == 1:        # pitch only
        hdd = 0.0
        pdd = r2 / m22
        hd = 0.0
    else:
        det = m11 * m22 - m12 * m21
        hdd = (r1 * m22 - m12 * r2) / det
        pdd = (m11 * r2 - m21 * r1) / det
    if air:
        alpha = alpha0
        ad = pd + hdd / u + agd
    else:
        alpha = alpha0
        ad = pd + agd
    cl = cl0 + cl1 * hdd
    cm = cm0 + cm1 * hdd
    xdot[X_H] = hd
    xdot[X_HD] = hdd
    xdot[X_PHI] = pd
    xdot[X_PD] = pdd
    if air and unsteady:
        for base, i1 in ((lb, X_CL1), (mb, X_CM1)):
            a = p[base + P.A_A]
            lam = p[base + P.A_LAMBDA]
            dlt = p[base + P.A_DELTA]
            xdot[i1] = (lam * a * alpha + tt * dlt * ad - lam * x[i1]) / tt
            dc, ddc = stall_delta(alpha, p, base)
            dc2 = dc * dc
            w = p[base + P.A_W0] + p[base + P.A_W2] * dc2
            d = p[base + P.A_D0] + p[base + P.A_D2] * dc2
            e = p[base + P.A_E0] + p[base + P.A_E2] * dc2
            c2 = x[i1 + 1]
            c2d = x[i1 + 2]
            xdot[i1 + 1] = c2d
            xdot[i1 + 2] = (-w * (dc + e * tt * ddc * ad) - d * tt * c2d - w * c2) / (tt * tt)
    aux[0] = hdd
    aux[1] = pdd
    aux[2] = alpha
    aux[3] = ad
    aux[4] = cl
    aux[5] = cm


@njit(cache=True)
def _hermite(a0: float, ad0: float, a1: float, ad1: float, s: float, dt: float) -> tuple[float, float]:
    s2 = s * s
    s3 = s2 * s
    v = (2 * s3 - 3 * s2 + 1) * a0 + (s3 - 2 * s2 + s) * dt * ad0 + (-2 * s3 + 3 * s2) * a1 \
        + (s3 - s2) * dt * ad1
    dv = (6 * s2 - 6 * s) / dt * a0 + (3 * s2 - 4 * s + 1) * ad0 + (-6 * s2 + 6 * s) / dt * a1 \
        + (3 * s2 - 2 * s) * ad1
    return v, dv


@njit(cache=True)
def _output_row(x: np.ndarray, ag: float, agd: float, u: float, p: np.ndarray, row: np.ndarray,
                xdot: np.ndarray, aux: np.ndarray) -> None:
    derivs(x, ag, agd, u, p, xdot, aux)
    row[0] = x[X_H]
    row[1] = xdot[X_H]
    row[2] = aux[0]
    row[3] = x[X_PHI]
    row[4] = xdot[X_PHI]
    row[5] = aux[1]
    row[6] = aux[2]
    row[7] = aux[4]
    row[8] = aux[5]
    row[9] = x[X_CL1]
    row[10] = x[X_CL2]
    row[11] = x[X_CL2D]
    row[12] = x[X_CM1]
    row[13] = x[X_CM2]
    row[14] = x[X_CM2D]
    row[15] = u


@njit(cache=True)
def advance(x: np.ndarray, p: np.ndarray, ag: np.ndarray, agd: np.ndarray, u: np.ndarray, dt: float,
            substeps: int, skip_first: bool, out: np.ndarray) -> None:
    """Integrate over the samples of ``ag``, ``agd``, ``u`` and write one output row each.

    ``x`` holds the state at sample 0 and is overwritten with the state at the last sample.
    If ``skip_first`` the row of sample 0 is not written (it belongs to the previous block),
    and ``out`` has ``len(ag) - 1`` rows; otherwise ``len(ag)`` rows.
    """
    n = ag.shape[0]
    xdot = np.empty(N_STATE)
    aux = np.empty(6)
    k1 = np.empty(N_STATE)
    k2 = np.empty(N_STATE)
    k3 = np.empty(N_STATE)
    k4 = np.empty(N_STATE)
    xt = np.empty(N_STATE)
    r = 0
    if not skip_first:
        _output_row(x, ag[0], agd[0], u[0], p, out[0], xdot, aux)
        r = 1
    h = dt / substeps
    for i in range(1, n):
        a0 = ag[i - 1]
        a1 = ag[i]
        d0 = agd[i - 1]
        d1 = agd[i]
        u0 = u[i - 1]
        u1 = u[i]
        for j in range(substeps):
            s0 = j / substeps
            sm = (j + 0.5) / substeps
            s1 = (j + 1.0) / substeps
            ga, gd = _hermite(a0, d0, a1, d1, s0, dt)
            gam, gdm = _hermite(a0, d0, a1, d1, sm, dt)
            gb, gdb = _hermite(a0, d0, a1, d1, s1, dt)
            ua = u0 + (u1 - u0) * s0
            um = u0 + (u1 - u0) * sm
            ub = u0 + (u1 - u0) * s1
            derivs(x, ga, gd, ua, p, k1, aux)
            for k in range(N_STATE):
                xt[k] = x[k] + 0.5 * h * k1[k]
            derivs(xt, gam, gdm, um, p, k2, aux)
            for k in range(N_STATE):
                xt[k] = x[k] + 0.5 * h * k2[k]
            derivs(xt, gam, gdm, um, p, k3, aux)
            for k in range(N_STATE):
                xt[k] = x[k] + h * k3[k]
            derivs(xt, gb, gdb, ub, p, k4, aux)
            for k in range(N_STATE):
                x[k] += h / 6.0 * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
        _output_row(x, a1, d1, u1, p, out[r], xdot, aux)
        r += 1


def static_equilibrium(rp: P.RigParams, u: float) -> np.ndarray:
    """Static equilibrium state at airspeed ``u`` (m/s): all rates zero, aero states steady.

    Solves Eqs. (1)-(2) with h' = phi' = 0 and C_z = C_z0(theta0 + phi) (seed 000 Sec. III.A)
    by Newton iteration from the linear solution; DOF locks hold the locked displacement at 0.
    Returns the state vector ``x`` (see ``X_*``).
    """
    from scipy.optimize import fsolve

    p = rp.vector()
    q = rp.q(u) if u > U_MIN else 0.0
    s0, ll = rp.S0, rp.l

    def resid(z: np.ndarray) -> list[float]:
        h, phi = z
        if rp.dof_mode == "plunge_only":
            phi = 0.0
        if rp.dof_mode == "pitch_only":
            h = 0.0
        alpha = rp.theta0 + phi
        cl = static_coefficient(alpha, p, P.P_L_BASE)
        cm = static_coefficient(alpha, p, P.P_M_BASE)
        r1 = _restoring_h(h, 0.0, p) - q * s0 * cl
        r2 = _restoring_phi(phi, 0.0, p) + q * s0 * ll * cm
        return [r1 / rp.K_h if rp.dof_mode != "pitch_only" else z[0],
                r2 / rp.K_phi if rp.dof_mode != "plunge_only" else z[1]]

    # linear first guess
    kphi_eff = rp.K_phi - q * s0 * ll * rp.a_M
    phi0 = 0.0 if rp.dof_mode == "plunge_only" or kphi_eff == 0.0 \
        else q * s0 * ll * rp.a_M * rp.theta0 / kphi_eff
    h0 = 0.0 if rp.dof_mode == "pitch_only" else -q * s0 * rp.a_L * (rp.theta0 + phi0) / rp.K_h
    sol, info, ier, msg = fsolve(resid, [h0, phi0], full_output=True, xtol=1e-13)
    # fsolve reports "not making good progress" when xtol cannot be met although the residual
    # is already at round-off; only a residual that is not small is a failure.
    if ier != 1 and not np.max(np.abs(info["fvec"])) < 1e-10:
        raise RuntimeError(f"static equilibrium not found at u = {u:g} m/s: {msg}")
    h, phi = float(sol[0]), float(sol[1])
    x = np.zeros(N_STATE)
    x[X_H] = h
    x[X_PHI] = phi
    alpha = rp.theta0 + phi
    for base, i1, a in ((P.P_L_BASE, X_CL1, rp.a_L), (P.P_M_BASE, X_CM1, rp.a_M)):
        dc, _ = stall_delta(alpha, p, base)
        x[i1] = a * alpha
        x[i1 + 1] = -dc
    return x


def jacobian(rp: P.RigParams, x: np.ndarray, u: float, eps: float = 1e-7) -> np.ndarray:
    """Numerical Jacobian d xdot / d x of :func:`derivs` at ``x``, gust off (central differences)."""
    p = rp.vector()
    J = np.zeros((N_STATE, N_STATE))
    f1 = np.empty(N_STATE)
    f2 = np.empty(N_STATE)
    aux = np.empty(6)
    for k in range(N_STATE):
        step = eps * max(1.0, abs(x[k]))
        xp = x.copy()
        xm = x.copy()
        xp[k] += step
        xm[k] -= step
        derivs(xp, 0.0, 0.0, u, p, f1, aux)
        derivs(xm, 0.0, 0.0, u, p, f2, aux)
        J[:, k] = (f1 - f2) / (2 * step)
    return J


#: RK4's stability boundary is |lambda h| = 2.785 on the real axis and 2.828 on the imaginary
#: axis; a margin keeps the integration accurate as well as stable.
RK4_LIMIT = 2.5


def stability_margin(rp: P.RigParams, speeds: Iterable[float], dt: float, substeps: int) -> tuple[float, float]:
    """Largest |lambda| h over the linearisation at each airspeed in ``speeds``.

    Returns ``(max |lambda| h, airspeed where it occurs)``; h = dt / substeps.  Includes the
    contact stiffness of the amplitude stops and the slope of the regularised friction.
    """
    h = dt / substeps
    worst, where = 0.0, 0.0
    for u in speeds:
        try:
            x = static_equilibrium(rp, u)
        except RuntimeError:
            x = np.zeros(N_STATE)
        lam = np.linalg.eigvals(jacobian(rp, x, u))
        rho = float(np.max(np.abs(lam)))
        ex = rp.extra
        if ex.amplitude_stops > 0:
            rho = max(rho, math.sqrt((1 + ex.stop_stiffness) * rp.K_phi / rp.J_e))
        if ex.pitch_coulomb_friction > 0:
            rho = max(rho, ex.pitch_coulomb_friction / (ex.friction_velocity * rp.J_e))
        if ex.plunge_coulomb_friction > 0:
            rho = max(rho, ex.plunge_coulomb_friction / (ex.friction_velocity * rp.m))
        if rho * h > worst:
            worst, where = rho * h, u
    return worst, where


class Plant:
    """Streaming integrator: feed blocks of gust and airspeed samples, get state rows.

    The same object runs inside the ``store_plant`` node and in offline simulation, so both
    produce identical numbers.  Sample k of the output is the state at t = k dt.

    Parameters
    ----------
    rp : RigParams
    dt : float
        Output sample period, s.
    substeps : int
        RK4 steps per sample.
    x0 : array, optional
        Initial state; default: static equilibrium at the first airspeed seen.
    """

    def __init__(self, rp: P.RigParams, dt: float, substeps: int = 1, x0: ArrayLike | None = None) -> None:
        self.rp = rp
        self.p = rp.vector()
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.x = None if x0 is None else np.array(x0, dtype=float)
        self._prev: tuple[float, float, float] | None = None  # (ag, agd, u) of the last sample output
        self.samples = 0

    def set_params(self, rp: P.RigParams) -> None:
        """Replace the parameters from the next integration step on."""
        self.rp = rp
        self.p = rp.vector()

    def step_block(self, ag: ArrayLike, agd: ArrayLike, u: ArrayLike) -> np.ndarray:
        """Advance over one block of inputs (length n each) and return an (n, N_OUT) array."""
        ag = np.asarray(ag, dtype=float)
        agd = np.asarray(agd, dtype=float)
        u = np.asarray(u, dtype=float)
        n = ag.shape[0]
        out = np.empty((n, N_OUT))
        if n == 0:
            return out
        if self._prev is None:
            if self.x is None:
                self.x = static_equilibrium(self.rp, float(u[0]))
            advance(self.x, self.p, ag, agd, u, self.dt, self.substeps, False, out)
        else:
            a0, d0, u0 = self._prev
            assert self.x is not None       # set with the first block, which set _prev
            advance(
self.x, self.p, np.concatenate(([a0], ag)), np.concatenate(([d0], agd)),
                    np.concatenate(([u0], u)), self.dt, self.substeps, True, out)
        self._prev = (ag[-1], agd[-1], u[-1])
        self.samples += n
        return out


def simulate(rp: P.RigParams, ag: ArrayLike, agd: ArrayLike, u: ArrayLike, dt: float, substeps: int = 1,
             x0: ArrayLike | None = None) -> np.ndarray:
    """Whole-record simulation: rows of :data:`OUTPUT_FIELDS` for every input sample."""
    plant = Plant(rp, dt, substeps, x0)
    return plant.step_block(ag, agd, u)

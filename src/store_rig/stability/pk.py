"""Frequency-domain flutter solution (p-k method) with the ONERA transfer functions.

Cross-check of the state-space analysis of :mod:`store_rig.stability.flutter`.  Linearised about the
static equilibrium (alpha_bar from :func:`store_rig.model.plant.static_equilibrium`), seed 000
Eqs. (7)-(9) become, with the reduced Laplace variable p = s l / u (s in 1/s)::

    C_z(p) / alpha(p) = Q_z(p) = (lambda_z a_z + delta_z p) / (lambda_z + p) + s_z p
                                 - w_z Delta'_z (1 + e_z p) / (p^2 + d_z p + w_z)
    alpha(s) = phi + (s / u) h

(Delta'_z = d Delta C_z / d alpha and w_z, d_z, e_z at alpha_bar; quasi-steady:
Q_z = dC_z0/d alpha at alpha_bar).  The structure (Eqs. 1-2) gives

    D(s) X = [M s^2 + C s + K - q S0 G(s)] X = 0,
    G(s) = [[-Q_L s/u, -Q_L], [l Q_M s/u, l Q_M]],   X = (h, phi).

Because the Q_z are rational, det D(s) = 0 holds exactly at the state-space eigenvalues
(:func:`characteristic_residual`).  The p-k method evaluates G only on the imaginary axis,
at the frequency omega of the mode being solved, and continues it off the axis
(seed 002 Eq. 5, "model a")::

    G(s) ~ Re G(i omega) + (s / omega) Im G(i omega)

or, with the plunge column carried as aerodynamic damping and mass because a plunge
displacement produces no steady force (seed 002 Eq. 6, "model b")::

    G_h(s) ~ (s / omega) Im G_h(i omega) - (s / omega)^2 Re G_h(i omega)

and iterates omega = Im(s) to convergence.  Where Re(s) = 0 (a flutter crossing) the
continuation is exact, so p-k and state space give the same flutter speed and frequency;
away from the axis the p-k damping is an approximation (it differs from the state-space
eigenvalue, more so for heavily damped modes) and the aerodynamic lag roots do not appear
at all.  For the quasi-steady model G is linear in s and model a is exact at every speed.

Units: u m/s, s and lambda 1/s, omega rad/s.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np
from scipy.optimize import brentq

from ..model import params as P
from ..model import plant
from ..model.params import RigParams
from . import flutter

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray


def aero_coefficients(rp: RigParams, u: float, x_eq: np.ndarray | None = None) -> dict:
    """Linearised aerodynamic data at the static equilibrium for speed ``u`` (m/s).

    Returns {"alpha_bar": rad, "L": {...}, "M": {...}} with per coefficient a, lambda, delta,
    s, the stall slope ``dslope`` = d Delta C_z / d alpha and w, d, e at alpha_bar
    (StallCurve: c0 + c2 Delta C_z^2).
    """
    rp = flutter.coupled(rp)
    if x_eq is None:
        x_eq = flutter.equilibrium(rp, u)
    alpha = rp.theta0 + x_eq[plant.X_PHI]
    pv = rp.vector()
    out: dict[str, Any] = {"alpha_bar": float(alpha)}
    for z, base, st in (("L", P.P_L_BASE, rp.stall_L), ("M", P.P_M_BASE, rp.stall_M)):
        dc, ddc = plant.stall_delta(alpha, pv, base)
        dc2 = dc * dc
        out[z] = dict(a=pv[base + P.A_A], lam=pv[base + P.A_LAMBDA], delta=pv[base + P.A_DELTA],
                      s=pv[base + P.A_S], dslope=float(ddc),
                      w=st.w[0] + st.w[1] * dc2, d=st.d[0] + st.d[1] * dc2, e=st.e[0] + st.e[1] * dc2)
    return out


def transfer(coef: dict, p: npt.ArrayLike, aero_model: str) -> NDArray[np.complex128]:
    """Q_z(p) = C_z / alpha at reduced Laplace variable p = s l/u (array or scalar)."""
    p = np.asarray(p, dtype=complex)
    if aero_model == "quasi_steady":
        return np.full(p.shape, coef["a"] - coef["dslope"], dtype=complex)
    c1 = (coef["lam"] * coef["a"] + coef["delta"] * p) / (coef["lam"] + p)
    c2 = -coef["w"] * coef["dslope"] * (1 + coef["e"] * p) / (p * p + coef["d"] * p + coef["w"])
    return c1 + c2 + coef["s"] * p


def force_matrix(rp: RigParams, u: float, s: complex, coefs: dict | None = None) -> np.ndarray:
    """q S0 G(s): generalised aerodynamic force on (h, phi) per unit (h, phi), exact in s."""
    rp = flutter.coupled(rp)
    coefs = coefs or aero_coefficients(rp, u)
    p = s * rp.l / u
    ql = transfer(coefs["L"], p, rp.aero_model)
    qm = transfer(coefs["M"], p, rp.aero_model)
    qs = rp.q(u) * rp.S0
    return qs * np.array([[-ql * s / u, -ql], [rp.l * qm * s / u, rp.l * qm]], dtype=complex)


def characteristic_residual(rp: RigParams, u: float, s: complex, coefs: dict | None = None) -> float:
    """|det D(s)| / |det(M s^2 + C s + K)|: zero at a root of the exact Laplace-domain system."""
    M, C, K = flutter.structural_matrices(rp)
    S = M * s * s + C * s + K
    D = S - force_matrix(rp, u, s, coefs)
    return float(abs(np.linalg.det(D)) / max(abs(np.linalg.det(S)), 1e-300))


def _roots(Ms: np.ndarray, Cs: np.ndarray, Ks: np.ndarray) -> np.ndarray:
    """Eigenvalues of Ms s^2 + Cs s + Ks = 0 (2 DOF, complex matrices)."""
    Mi = np.linalg.inv(Ms)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Mi @ Ks, -Mi @ Cs]])
    return np.linalg.eigvals(A)


def pk_matrices(rp: RigParams, u: float, omega: float, coefs: dict,
                continuation: str = "a") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping, stiffness of the p-k eigenproblem at frequency ``omega`` (rad/s)."""
    M, C, K = flutter.structural_matrices(rp)
    G = force_matrix(rp, u, 1j * omega, coefs)
    G0, G1, G2 = G.real.copy(), G.imag / omega, np.zeros((2, 2))
    if continuation == "b":
        # plunge column: no steady force from h; in-phase part carried as aerodynamic mass
        G2[:, 0] = -G.real[:, 0] / omega ** 2
        G0[:, 0] = 0.0
    elif continuation != "a":
        raise ValueError(f"continuation must be 'a' or 'b', got {continuation!r}")
    return M - G2, C - G1, K - G0


def pk_root(rp: RigParams, u: float, guess: complex, continuation: str = "a",
            coefs: dict | None = None, tol: float = 1e-11, max_iter: int = 300) -> complex:
    """Converged p-k root near ``guess`` (1/s, Im > 0) at airspeed ``u``.

    Fixed-point iteration omega <- Im(s) with under-relaxation when it oscillates.
    Raises RuntimeError if it does not converge.
    """
    rp = flutter.coupled(rp)
    coefs = coefs or aero_coefficients(rp, u)
    s = complex(guess)
    omega = abs(s.imag)
    relax = 1.0
    last_step = None
    for _ in range(max_iter):
        if omega <= 1e-9:
            raise RuntimeError(f"p-k root at u = {u:g} m/s lost its frequency (static root)")
        r = _roots(*pk_matrices(rp, u, omega, coefs, continuation))
        r = r[r.imag > 0]
        if len(r) == 0:
            raise RuntimeError(f"p-k at u = {u:g} m/s: no oscillatory root")
        s = r[np.argmin(np.abs(r - s))]
        step = s.imag - omega
        if abs(step) < tol * max(1.0, omega):
            return s
        if last_step is not None and step * last_step < 0:
            relax = max(0.1, relax * 0.5)
        omega = omega + relax * step
        last_step = step
    raise RuntimeError(f"p-k iteration did not converge at u = {u:g} m/s")


@dataclass
class PKSweep:
    """p-k roots of the structural modes against airspeed (NaN where unresolved)."""

    speeds: np.ndarray
    roots: np.ndarray           # (n_speeds, n_modes) complex, 1/s
    labels: list
    continuation: str


def pk_sweep(rp: RigParams, speeds: npt.ArrayLike, continuation: str = "a") -> PKSweep:
    """Follow each in-vacuo mode through ``speeds`` (m/s, increasing) by the p-k method."""
    rp = flutter.coupled(rp)
    speeds = np.asarray(speeds, dtype=float)
    w, _, ip = flutter.invacuo_modes(rp)
    M, C, K = flutter.structural_matrices(rp)
    r0 = _roots(M.astype(complex), C.astype(complex), K.astype(complex))
    starts = [r0[r0.imag > 0][np.argmin(np.abs(r0[r0.imag > 0].imag - wj))] for wj in w]
    labels = ["plunge" if j == ip else "pitch" for j in range(len(w))]
    roots = np.full((len(speeds), len(w)), np.nan + 0j)
    prev = list(starts)
    for i, u in enumerate(speeds):
        try:
            coefs = aero_coefficients(rp, u)
        except RuntimeError:
            continue
        for j in range(len(w)):
            if not np.isfinite(prev[j]):
                continue
            try:
                roots[i, j] = pk_root(rp, u, prev[j], continuation, coefs)
                prev[j] = roots[i, j]
            except RuntimeError:
                prev[j] = np.nan
    return PKSweep(speeds, roots, labels, continuation)


@dataclass
class PKCheck:
    """A state-space flutter crossing and the p-k solution of the same mode."""

    mode: str
    continuation: str
    u_ss: float
    omega_ss: float
    u_pk: float
    omega_pk: float
    du: float
    domega: float

    def as_dict(self) -> dict:
        return asdict(self)


def pk_crossing(rp: RigParams, u_lo: float, u_hi: float, guess: complex, continuation: str = "a",
                xtol: float = 1e-9) -> tuple[float, float]:
    """Speed (m/s) and frequency (rad/s) where the p-k root through ``guess`` has Re = 0."""
    rp = flutter.coupled(rp)
    cache = {"s": complex(guess)}

    def f(u: float):
        s = pk_root(rp, u, cache["s"], continuation)
        cache["s"] = s
        return s.real

    fa, fb = f(u_lo), f(u_hi)
    if (fa < 0) == (fb < 0):
        raise RuntimeError(f"p-k: no sign change of Re(s) between {u_lo:g} and {u_hi:g} m/s")
    uc = brentq(f, u_lo, u_hi, xtol=xtol, rtol=4 * np.finfo(float).eps)
    s = pk_root(rp, uc, cache["s"], continuation)
    return float(uc), float(s.imag)


def cross_check(rp: RigParams, sweep: flutter.EigenSweep, continuations: Iterable[str] = ("a", "b"),
                half_width: float = 1.0) -> list:
    """p-k solution of every structural flutter crossing of a state-space ``sweep``.

    For each crossing the p-k root is started from the state-space eigenvalue and Re(s) = 0
    is bracketed within +-``half_width`` m/s.  Returns a list of :class:`PKCheck`.
    """
    rp = flutter.coupled(rp)
    out = []
    for c in sweep.crossings:
        if c.kind != "flutter" or sweep.origin[c.branch] == "aero":
            continue
        for cont in continuations:
            guess = complex(0.0, c.omega)
            lo, hi = max(c.u - half_width, 0.1), c.u + half_width
            try:
                u_pk, w_pk = pk_crossing(rp, lo, hi, guess, cont)
            except RuntimeError:
                u_pk, w_pk = math.nan, math.nan
            out.append(PKCheck(c.mode, cont, c.u, c.omega, u_pk, w_pk, u_pk - c.u, w_pk - c.omega))
    return out

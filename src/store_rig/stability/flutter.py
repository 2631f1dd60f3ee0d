"""Linear stability (flutter) of the store about its static equilibrium (seed 000 Sec. IV.A).

The perturbation system of seed 000 Eqs. (19)-(24) is the linearisation of the plant's own
right-hand side, :func:`store_rig.model.plant.derivs`, at :func:`store_rig.model.plant.static_equilibrium`
(coupled mode, gust off): ``d x_hat / dt = J(u) x_hat``.  The seed writes it as
``chi' + A chi = 0``, so its A is ``-J``.  Nothing here re-implements the equations:

* unsteady model: all 10 states ``[h, h', phi, phi', C_L1, C_L2, C_L2', C_M1, C_M2, C_M2']``
  (Eqs. 19-23, including the stall slope d Delta C_z / d alpha and w_z, d_z, e_z at the
  equilibrium angle alpha_bar; the variation of w_z, d_z, e_z with alpha drops out of the
  linearisation because it multiplies C_z2 + Delta C_z = 0 or rates that vanish there);
* quasi-steady model: the 4 structural states (the aerodynamic states have no dynamics),
  with the local slope dC_z0/d alpha at alpha_bar.

Eigenvalues lambda (1/s) are followed along the airspeed by continuity (assignment on the
distance to a linear prediction); every sign change of Re(lambda) of a branch is refined by
Brent's method on the real part of that branch, so the crossing speed does not depend on the
grid step.  The mode is named from the eigenvector: its (h, phi) part is expanded in the
in-vacuo modes of the structure (mass-normalised), and the kinetic-energy share of the
plunge-like in-vacuo mode is ``plunge_fraction``.

Units: airspeed m/s, lambda 1/s, omega rad/s, frequency Hz, theta0 rad (``*_deg`` in deg).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from ..model import plant
from ..model.params import RigParams

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike

STRUCT = (plant.X_H, plant.X_HD, plant.X_PHI, plant.X_PD)


def coupled(rp: RigParams) -> RigParams:
    """The rig free in both DOF (the flutter analysis always uses the coupled 2-DOF mode)."""
    return rp if rp.dof_mode == "coupled" else rp.with_(dof_mode="coupled")


def state_indices(rp: RigParams) -> list[int]:
    """State indices that carry dynamics in the perturbation system of ``rp.aero_model``."""
    if rp.aero_model == "quasi_steady":
        return list(STRUCT)
    return list(range(plant.N_STATE))


def structural_matrices(rp: RigParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mass, damping and stiffness matrices of Eqs. (1)-(2) in (h [m], phi [rad]).

    M = [[m, -m_m X_m], [-m_m X_m, J_e]], C = diag(C_h, C_phi), K = diag(K_h, K_phi).
    """
    mx = rp.m_m * rp.X_m
    M = np.array([[rp.m, -mx], [-mx, rp.J_e]])
    C = np.diag([rp.C_h, rp.C_phi])
    K = np.diag([rp.K_h, rp.K_phi])
    return M, C, K


def invacuo_modes(rp: RigParams) -> tuple[np.ndarray, np.ndarray, int]:
    """Undamped in-vacuo modes: (omega [rad/s], Phi mass-normalised, index of the plunge mode).

    Columns of Phi are (h, phi) shapes with Phi^T M Phi = I.  The plunge-like mode is the one
    whose kinetic energy lies more in h than in phi.
    """
    from scipy.linalg import eigh

    M, _, K = structural_matrices(rp)
    w2, Phi = eigh(K, M)
    shares = [rp.m * Phi[0, j] ** 2 / (Phi[:, j] @ M @ Phi[:, j]) for j in range(2)]
    i_plunge = int(np.argmax(shares))
    return np.sqrt(w2), Phi, i_plunge


def equilibrium(rp: RigParams, u: float) -> np.ndarray:
    """:func:`store_rig.model.plant.static_equilibrium`; RuntimeError where none exists."""
    try:
        return plant.static_equilibrium(rp, u)
    except (ZeroDivisionError, FloatingPointError) as exc:
        raise RuntimeError(f"static equilibrium not found at u = {u:g} m/s: {exc}") from None


def state_matrix(rp: RigParams, u: float, x_eq: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Perturbation system matrix J (d x_hat/dt = J x_hat) at airspeed ``u`` (m/s).

    Returns ``(J, x_eq, idx)``: J restricted to the state indices ``idx`` of the model,
    and the static equilibrium state about which it is taken (seed Eq. 24 has A = -J).
    Raises RuntimeError if no static equilibrium exists (beyond static divergence).
    """
    rp = coupled(rp)
    if x_eq is None:
        x_eq = equilibrium(rp, u)
    J = plant.jacobian(rp, x_eq, u)
    idx = state_indices(rp)
    return J[np.ix_(idx, idx)], x_eq, idx


def plunge_fraction(rp: RigParams, vecs: np.ndarray, idx: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Modal content of eigenvectors (columns of ``vecs`` over the states ``idx``).

    Returns ``(plunge_fraction, structural_content)`` per column: the kinetic-energy share
    of the plunge-like in-vacuo mode in the (h, phi) part, and the share of the state
    vector's norm that is structural motion (h/l, phi, nondimensional as in seed Eqs. 3-4)
    against the aerodynamic coefficients.
    """
    _, Phi, ip = invacuo_modes(rp)
    ih, iphi = idx.index(plant.X_H), idx.index(plant.X_PHI)
    hp = np.vstack([vecs[ih], vecs[iphi]])
    eta = np.linalg.solve(Phi, hp)
    e2 = np.abs(eta) ** 2
    frac = e2[ip] / np.maximum(e2.sum(axis=0), 1e-300)
    struct = np.abs(vecs[ih] / rp.l) ** 2 + np.abs(vecs[iphi]) ** 2
    aero = np.zeros(vecs.shape[1])
    for k, i in enumerate(idx):
        if i not in STRUCT:
            aero += np.abs(vecs[k]) ** 2
    content = struct / np.maximum(struct + aero, 1e-300)
    return frac, content


def eigen(rp: RigParams, u: float,
          x_eq: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (1/s), eigenvectors and modal content of the perturbation system at ``u``."""
    J, x_eq, idx = state_matrix(rp, u, x_eq)
    lam, vecs = np.linalg.eig(J)
    frac, content = plunge_fraction(coupled(rp), vecs, idx)
    return lam, vecs, frac, content, x_eq


def least_damped_rate(rp: RigParams, u: float) -> float:
    """Real part (1/s) of the least-damped oscillatory eigenvalue at ``u`` m/s: the
    linearised envelope rate of the response (negative below the flutter speed; NaN when
    there is no static equilibrium or no oscillatory mode)."""
    try:
        lam = eigen(rp, u)[0]
    except (RuntimeError, ZeroDivisionError, np.linalg.LinAlgError):
        return math.nan
    lam = lam[lam.imag > 0]
    return float(lam.real.max()) if lam.size else math.nan


@dataclass
class Crossing:
    """One passage of an eigenvalue through the imaginary axis.

    ``u`` m/s, ``omega`` rad/s (0 for a real root: static divergence), ``frequency`` Hz;
    ``direction`` is "unstable" when Re(lambda) goes from negative to positive with
    increasing airspeed, else "stable"; ``mode`` is "plunge", "pitch" (from the eigenvector's
    ``plunge_fraction`` at the crossing) or "aero" (aerodynamic-state branch); ``kind`` is
    "flutter" or "divergence"; ``dre_du`` is d Re(lambda)/du, 1/m; ``branch_origin`` the
    name of the branch at low speed ("plunge", "pitch" or "aero"; the branch may have changed
    character by the crossing, which ``mode`` reports).
    """

    u: float
    omega: float
    frequency: float
    direction: str
    kind: str
    mode: str
    plunge_fraction: float
    branch: int
    dre_du: float
    alpha_bar_deg: float
    phi_bar_deg: float
    h_bar: float
    branch_origin: str = ""

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class EigenSweep:
    """Tracked eigenvalues against airspeed for one model and theta0.

    ``lam[i, b]`` is branch b at ``speeds[i]`` (NaN where no equilibrium exists);
    ``plunge[i, b]`` its plunge fraction; ``origin[b]`` "plunge", "pitch" or "aero" from the
    start of the sweep; ``crossings`` the refined crossings (lowest speed first).
    """

    aero_model: str
    theta0: float
    speeds: np.ndarray
    lam: np.ndarray
    plunge: np.ndarray
    content: np.ndarray
    origin: list
    crossings: list = field(default_factory=list)
    no_equilibrium: list = field(default_factory=list)

    @property
    def theta0_deg(self) -> float:
        return math.degrees(self.theta0)

    def flutter_speed(self) -> Crossing | None:
        """Lowest-speed crossing to instability (flutter or divergence), None if stable."""
        for c in self.crossings:
            if c.direction == "unstable":
                return c
        return None

    def upper_branches(self) -> list[int]:
        """Branch indices in the upper half plane (one per complex pair) and the real ones."""
        out = []
        for b in range(self.lam.shape[1]):
            col = self.lam[:, b]
            ok = np.isfinite(col)
            if not ok.any():
                continue
            if np.nanmax(col[ok].imag) > 1e-9 or np.all(np.abs(col[ok].imag) <= 1e-9):
                out.append(b)
        return out


def _match(prev: np.ndarray, pred: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Permutation of ``lam`` that follows the branches predicted at ``pred``."""
    cost = np.abs(pred[:, None] - lam[None, :])
    scale = np.maximum(np.abs(prev[:, None]), 1.0)
    _, col = linear_sum_assignment(cost / scale)
    return col


def _label(frac: float) -> str:
    return "plunge" if frac >= 0.5 else "pitch"


U_START = 0.5   # m/s: branches are named where the aerodynamic roots are still near 0


def _track(rp: RigParams, speeds: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """Eigenvalues over ``speeds`` ordered by continuity; NaN where no equilibrium exists."""
    n_state = len(state_indices(rp))
    n = len(speeds)
    lam = np.full((n, n_state), np.nan + 0j)
    plunge = np.full((n, n_state), np.nan)
    content = np.full((n, n_state), np.nan)
    missing = []
    hist: list[np.ndarray] = []
    last_good = None
    for i, u in enumerate(speeds):
        try:
            li, _, fi, ci, _ = eigen(rp, u)
        except RuntimeError:
            missing.append(float(u))
            hist = []
            continue
        if hist:
            prev = hist[-1]
            pred = prev if len(hist) < 2 else 2.0 * prev - hist[-2]
            perm = _match(prev, pred, li)
        elif last_good is not None:
            perm = _match(last_good, last_good, li)   # resume after a gap
        else:
            perm = np.argsort(-np.abs(li.imag) + 1e-9 * li.real)
        lam[i] = li[perm]
        plunge[i] = fi[perm]
        content[i] = ci[perm]
        hist = (hist + [lam[i].copy()])[-2:]
        last_good = lam[i].copy()
    return lam, plunge, content, missing


def _origins(rp: RigParams, lam0: np.ndarray, frac0: np.ndarray) -> list:
    """Name branches at the low starting speed: structural roots lie near the in-vacuo
    frequencies, aerodynamic ones (rate ~ u/l) near the origin."""
    w, _, _ = invacuo_modes(rp)
    out = []
    for l, f in zip(lam0, frac0):
        if not np.isfinite(l) or abs(l) < 0.5 * w.min():
            out.append("aero")
        else:
            out.append(_label(f))
    return out


def eigen_sweep(rp: RigParams, speeds: ArrayLike, refine: bool = True, xtol: float = 1e-9) -> EigenSweep:
    """Eigenvalues of the perturbation system over ``speeds`` (m/s, increasing), tracked.

    The branches are followed from ``U_START`` (extra points below ``speeds[0]`` at the
    grid's first step, then discarded) so that they are named the same way whatever the
    range.  Every sign change of a branch's real part between two grid speeds is refined
    with :func:`scipy.optimize.brentq` (tolerance ``xtol`` m/s) on that branch's real part.
    Speeds without a static equilibrium (beyond static divergence) are listed in
    ``no_equilibrium``; tracking resumes after them.
    """
    rp = coupled(rp)
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or len(speeds) < 2 or np.any(np.diff(speeds) <= 0):
        raise ValueError("speeds must be an increasing sequence of at least two airspeeds (m/s)")
    if speeds[0] <= plant.U_MIN:
        raise ValueError(f"speeds must be above {plant.U_MIN} m/s (wind off has no aerodynamics)")
    step = speeds[1] - speeds[0]
    lead: np.ndarray | list[float] = (np.arange(U_START, speeds[0] - 0.5 * step, step)
                                      if speeds[0] > U_START + step else [])
    path = np.concatenate([lead, speeds])
    lam, plunge, content, missing = _track(rp, path)
    k = len(lead)
    i0 = np.where(np.isfinite(lam[:, 0]))[0]
    origin = _origins(rp, lam[i0[0]], plunge[i0[0]]) if len(i0) else ["aero"] * lam.shape[1]
    if rp.aero_model == "quasi_steady":
        origin = [o if o != "aero" else "plunge" for o in origin]
    sweep = EigenSweep(rp.aero_model, rp.theta0, speeds, lam[k:], plunge[k:], content[k:], origin,
                       no_equilibrium=[u for u in missing if u >= speeds[0]])
    if refine:
        sweep.crossings = find_crossings(rp, sweep, xtol=xtol)
    return sweep


def _branch_value(rp: RigParams, u: float, target: complex) -> tuple[complex, float, np.ndarray]:
    """Eigenvalue at ``u`` nearest ``target`` with its plunge fraction and the equilibrium."""
    li, _, fi, _, x_eq = eigen(rp, u)
    k = int(np.argmin(np.abs(li - target)))
    return li[k], fi[k], x_eq


def find_crossings(rp: RigParams, sweep: EigenSweep, xtol: float = 1e-9) -> list[Crossing]:
    """Refined imaginary-axis crossings of every branch of ``sweep`` (lowest speed first).

    A complex pair is reported once (its upper member).  Between grid speeds u0 < u1 where
    Re(lambda_b) changes sign, f(u) = Re of the eigenvalue nearest the straight line from
    lambda_b(u0) to lambda_b(u1) is solved for zero by Brent's method.
    """
    rp = coupled(rp)
    out = []
    s = sweep.speeds
    for b in range(sweep.lam.shape[1]):
        col = sweep.lam[:, b]
        for i in range(len(s) - 1):
            l0, l1 = col[i], col[i + 1]
            if not (np.isfinite(l0) and np.isfinite(l1)):
                continue
            if (l0.real < 0) == (l1.real < 0):
                continue
            if l0.imag < -1e-9 or l1.imag < -1e-9:
                continue   # lower member of a complex pair: reported with its conjugate
            u0, u1 = s[i], s[i + 1]

            def target(u: float, l0: complex = l0, l1: complex = l1, u0: float = u0, u1: float = u1) -> complex:
                return l0 + (l1 - l0) * (u - u0) / (u1 - u0)

            def f(u: float, target: Callable[[float], complex] = target) -> float:
                return _branch_value(rp, u, target(u))[0].real

            try:
                f0, f1 = f(u0), f(u1)
                if f0 == 0.0:
                    uc = u0
                elif (f0 < 0) == (f1 < 0):
                    continue   # the nearest-eigenvalue rule jumped branch: not a crossing of b
                else:
                    uc = brentq(f, u0, u1, xtol=xtol, rtol=4 * np.finfo(float).eps)
                lc, fc, x_eq = _branch_value(rp, uc, target(uc))
                h = max(1e-4, 1e-6 * uc)
                ua, ub = max(uc - h, u0), min(uc + h, u1)
                dre = (f(ub) - f(ua)) / (ub - ua)
            except RuntimeError:
                continue   # no equilibrium inside the bracket (at static divergence)
            omega = abs(lc.imag)
            kind = "flutter" if omega > 1e-6 else "divergence"
            if kind == "divergence":
                mode = "static"
            else:
                mode = "aero" if sweep.origin[b] == "aero" else _label(fc)
            out.append(Crossing(
                u=float(uc), omega=float(omega), frequency=float(omega / (2 * math.pi)),
                direction="unstable" if l1.real > l0.real else "stable", kind=kind, mode=mode,
                plunge_fraction=float(fc), branch=int(b), dre_du=float(dre),
                alpha_bar_deg=math.degrees(rp.theta0 + x_eq[plant.X_PHI]),
                phi_bar_deg=math.degrees(x_eq[plant.X_PHI]), h_bar=float(x_eq[plant.X_H]),
                branch_origin=sweep.origin[b]))
    # a divergence root may be found by two real branches around a pair splitting: keep one
    out.sort(key=lambda c: c.u)
    uniq: list[Crossing] = []
    for c in out:
        if uniq and abs(uniq[-1].u - c.u) < 1e-6 and uniq[-1].kind == c.kind == "divergence":
            continue
        uniq.append(c)
    return uniq


@dataclass
class Theta0Sweep:
    """Flutter speed against theta0 (seed Fig. 9) for one aerodynamic model."""

    aero_model: str
    theta0_deg: np.ndarray
    crossings: list          # per theta0: list of Crossing (all, lowest speed first)

    def first_unstable(self) -> np.ndarray:
        """Lowest speed of loss of stability per theta0 (NaN if none in the speed range)."""
        out = np.full(len(self.theta0_deg), np.nan)
        for i, cs in enumerate(self.crossings):
            for c in cs:
                if c.direction == "unstable":
                    out[i] = c.u
                    break
        return out


def _theta0_task(rp: RigParams, theta0_deg: float, speeds: ArrayLike) -> list:
    sw = eigen_sweep(rp.with_(theta0=math.radians(theta0_deg)), speeds)
    return sw.crossings


def flutter_vs_theta0(rp: RigParams, theta0_deg: ArrayLike, speeds: ArrayLike, executor: Any = None,
                      progress: Callable[..., None] | None = None) -> Theta0Sweep:
    """Crossings for each theta0 in ``theta0_deg`` (deg) over ``speeds`` (m/s).

    ``executor`` (a :class:`concurrent.futures.Executor`-like object with ``map``) spreads the
    theta0 values over processes; ``progress`` is called with 1 after each value.
    """
    rp = coupled(rp)
    th = np.asarray(theta0_deg, dtype=float)
    if executor is None:
        res = []
        for t in th:
            res.append(_theta0_task(rp, float(t), speeds))
            if progress:
                progress(1)
    else:
        res = []
        for r in executor.map(_theta0_task, [rp] * len(th), [float(t) for t in th],
                              [speeds] * len(th)):
            res.append(r)
            if progress:
                progress(1)
    return Theta0Sweep(rp.aero_model, th, res)


# -- figures ----------------------------------------------------------------------------

def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


_COLORS = {"plunge": "tab:blue", "pitch": "tab:red", "aero": "tab:gray"}


def plot_vg_vf(sweeps: list, path: str, title: str = "") -> None:
    """Real part, damping g = 2 Re/|Im| and frequency of each structural branch against u.

    ``sweeps`` is a list of :class:`EigenSweep` (e.g. unsteady and quasi-steady); one
    column each.  Crossings are marked.  Seed Fig. 8a/b style.
    """
    plt = _plt()
    fig, axes = plt.subplots(3, len(sweeps), figsize=(5.2 * len(sweeps), 9), sharex="col",
                             squeeze=False)
    for j, sw in enumerate(sweeps):
        ax_re, ax_g, ax_f = axes[:, j]
        for b in sw.upper_branches():
            col = sw.lam[:, b]
            lab = sw.origin[b]
            if lab == "aero" and np.nanmax(col.real) < -1.0:
                style = dict(color=_COLORS["aero"], lw=0.8, alpha=0.6)
            else:
                style = dict(color=_COLORS.get(lab, "k"), lw=1.6)
            ax_re.plot(sw.speeds, col.real, **style)
            osc = np.abs(col.imag) > 1e-6
            g = np.where(osc, 2 * col.real / np.where(osc, np.abs(col.imag), 1.0), np.nan)
            ax_g.plot(sw.speeds, g, **style)
            ax_f.plot(sw.speeds, np.where(osc, np.abs(col.imag) / (2 * math.pi), np.nan), **style)
        for c in sw.crossings:
            mk = "o" if c.direction == "unstable" else "s"
            ax_re.plot(c.u, 0.0, mk, color="k", mfc="none")
            ax_re.annotate(f"{c.u:.2f} m/s\n{c.omega:.2f} rad/s\n{c.mode}", (c.u, 0.0),
                           textcoords="offset points", xytext=(4, 6), fontsize=7)
            ax_f.plot(c.u, c.frequency, mk, color="k", mfc="none")
        ax_re.axhline(0.0, color="k", lw=0.6)
        ax_g.axhline(0.0, color="k", lw=0.6)
        lo = np.nanmin(sw.lam.real[:, [b for b in sw.upper_branches() if sw.origin[b] != "aero"]])
        ax_re.set_ylim(max(lo * 1.1, -6.0), 2.0)
        ax_g.set_ylim(-0.6, 0.3)
        ax_f.set_ylim(0, 3.0)
        ax_re.set_ylabel("Re(lambda), 1/s")
        ax_g.set_ylabel("g = 2 Re/|Im|")
        ax_f.set_ylabel("frequency |Im|/2pi, Hz")
        ax_f.set_xlabel("airspeed u, m/s")
        ax_re.set_title(f"{sw.aero_model}, theta0 = {sw.theta0_deg:g} deg")
        for ax in (ax_re, ax_g, ax_f):
            ax.grid(alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, label=k + " branch") for k, c in _COLORS.items()]
    axes[0, 0].legend(handles=handles, fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_root_locus(sweeps: list, path: str, title: str = "") -> None:
    """Root locus (Im against Re of lambda) of the structural branches; arrows: u increasing.

    Seed Fig. 8c/d style; the aerodynamic branches of the unsteady model are drawn faint.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(sweeps), figsize=(5.2 * len(sweeps), 4.6), squeeze=False)
    for j, sw in enumerate(sweeps):
        ax = axes[0, j]
        for b in sw.upper_branches():
            col = sw.lam[:, b]
            ok = np.isfinite(col)
            lab = sw.origin[b]
            color = _COLORS.get(lab, "k")
            if lab == "aero":
                ax.plot(col[ok].real, col[ok].imag, color=color, lw=0.6, alpha=0.5)
                continue
            ax.plot(col[ok].real, col[ok].imag, color=color, lw=1.5, label=f"{lab} branch")
            pts = np.where(ok)[0]
            for k in pts[:: max(1, len(pts) // 6)][1:]:
                if not ok[k - 1]:
                    continue        # the point before has no equilibrium: an arrow from NaN fails in matplotlib
                ax.annotate("", xy=(col[k].real, col[k].imag),
                            xytext=(col[k - 1].real, col[k - 1].imag),
                            arrowprops=dict(arrowstyle="->", color=color, lw=1.2))
        for c in sw.crossings:
            ax.plot(0.0, c.omega, "o" if c.direction == "unstable" else "s", color="k", mfc="none")
            ax.annotate(f" {c.u:.2f} m/s", (0.0, c.omega), fontsize=7)
        ax.axvline(0.0, color="k", lw=0.6)
        ax.set_xlim(-4.0, 1.5)
        ax.set_ylim(0.0, 16.0)
        ax.set_xlabel("Re(lambda), 1/s")
        ax.set_ylabel("Im(lambda), rad/s")
        ax.set_title(f"{sw.aero_model}, theta0 = {sw.theta0_deg:g} deg")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_flutter_theta0(results: list, path: str, title: str = "") -> None:
    """Flutter speed against theta0 (seed Fig. 9) for each :class:`Theta0Sweep` given.

    Every loss-of-stability crossing is drawn, marker by mode (circle plunge, triangle
    pitch, x divergence); the lowest one per theta0 is joined by a line.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    colors = {"unsteady": "tab:blue", "quasi_steady": "tab:orange"}
    for r in results:
        color = colors.get(r.aero_model, "k")
        ax.plot(r.theta0_deg, r.first_unstable(), "-", color=color, lw=1.2,
                label=f"{r.aero_model}: lowest loss of stability")
        for t, cs in zip(r.theta0_deg, r.crossings):
            for c in cs:
                if c.direction != "unstable":
                    continue
                mk = "x" if c.kind == "divergence" else ("o" if c.mode == "plunge" else "^")
                ax.plot(t, c.u, mk, color=color, mfc="none", ms=5)
    ax.plot([], [], "ko", mfc="none", label="plunge-dominated flutter")
    ax.plot([], [], "k^", mfc="none", label="pitch-dominated flutter")
    ax.plot([], [], "kx", label="static divergence")
    ax.set_xlabel("theta0, deg")
    ax.set_ylabel("critical airspeed, m/s")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

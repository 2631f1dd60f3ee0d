"""Step 2: where the residual lives.

Given a model's residual on a recording (output error, nuisance removed) this module says

- **which channel / equation**: per-channel whitened chi^2 excess; a DOF whose
  displacement and acceleration channels both carry the excess points to its equation, a
  single channel to its sensor;
- **which frequencies**: chi^2 of the whitened residual in bands around the excitation lines
  (each gust frequency and its harmonics), the structural modes of the linearised model, and
  broadband bands in between, each against its chi^2 distribution (Bonferroni over bands);
- **which time windows**: chi^2 of the whitened residual per window;
- **which region of state space**: the missing generalized force estimated as a function of
  the measured displacement and velocity (additive binned curves and a binned restoring-force
  surface), obtained by regressing the output residual on the responses of the linearised
  plant to force patterns localized in state space; plus the equation-error residual of
  Eqs. (1)-(2) from the measured signals (accelerations against the model's at the measured
  state), against displacement and velocity.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import signal, stats

from ..model import plant as PL
from . import model as M
from . import signals
from .recording import PITCH_CHANNELS_ALL, PLUNGE_CHANNELS_ALL

if TYPE_CHECKING:
    from collections.abc import Callable

    from .fit import Evaluation, Problem, Segment

    #: a force history on one DOF -> the whitened response it would cause
    Signature = Callable[[np.ndarray], np.ndarray]

ALPHA = 1e-3            # family-wise false-alarm probability of each location test
SMOOTH_HZ = 30.0        # zero-phase smoothing of the RVDTs for the measured state
N_BINS = 8


@dataclass
class Band:
    kind: str          # "excitation", "harmonic", "mode", "broadband"
    label: str
    f_lo: float
    f_hi: float
    chi2: float
    dof: int
    p: float
    significant: bool = False

    @property
    def excess(self) -> float:
        return self.chi2 - self.dof


@dataclass
class ForceCurve:
    """Missing generalized force of one equation against one measured state variable."""

    equation: str
    variable: str        # "displacement" or "velocity"
    unit_x: str
    unit_f: str
    centers: np.ndarray
    force: np.ndarray
    stderr: np.ndarray


@dataclass
class Location:
    channel_chi2: dict                  # channel -> (chi2, dof)
    channel_excess_sigma: dict          # channel -> excess in standard deviations
    equations: list                     # equations / sensors with significant excess
    bands: list
    windows: list                       # (t0, t1, chi2, dof, p, significant)
    curves: list                        # ForceCurve
    surface: dict                       # equation -> (x_edges, v_edges, force grid, stderr grid)
    patterns: dict                      # equation -> {pattern: t statistic}
    ee: dict                            # equation -> dict of equation-error statistics
    significant: bool = False
    notes: list = field(default_factory=list)
    peaks: list = field(default_factory=list)      # (frequency Hz, whitened power) of narrow lines

    def significant_bands(self) -> list:
        return [b for b in self.bands if b.significant]

    def summary_lines(self) -> list[str]:
        out = []
        if not self.significant:
            out.append("residual consistent with the noise model (no significant band, window or channel)")
        for c, s in self.channel_excess_sigma.items():
            if s > 5:
                out.append(f"channel {c}: chi2 excess {s:.1f} sigma")
        for b in sorted(self.significant_bands(), key=lambda b: -b.excess)[:6]:
            out.append(f"{b.kind} band {b.label} ({b.f_lo:.2f}-{b.f_hi:.2f} Hz): chi2 {b.chi2:.0f} on {b.dof} dof")
        sig_w = [w for w in self.windows if w[5]]
        if sig_w:
            out.append("time windows with excess: " + ", ".join(f"{w[0]:.0f}-{w[1]:.0f} s" for w in sig_w[:8]))
        for eq, pats in self.patterns.items():
            best = sorted(pats.items(), key=lambda kv: -abs(kv[1]))[:3]
            out.append(f"{eq} equation: missing force correlates with " +
                       ", ".join(f"{k} (t = {v:.1f})" for k, v in best))
        return out


# -- excitation lines -------------------------------------------------------------------------

def excitation_lines(alpha: np.ndarray, dt: float, fmin: float = 0.3, fmax: float = 40.0,
                     rel: float = 0.05) -> list[float]:
    """Frequencies (Hz) of the gust's spectral lines: peaks above ``rel`` of the largest,
    found on a Welch spectrum of the measured gust angle (steps of a sweep give one each)."""
    fs = 1.0 / dt
    nper = min(len(alpha), int(8 * fs))
    f, p = signal.welch(alpha - np.mean(alpha), fs=fs, nperseg=nper)
    sel = (f >= fmin) & (f <= fmax)
    if not np.any(sel):
        return []
    pk, _ = signal.find_peaks(p * sel, height=rel * np.max(p[sel]), distance=max(1, int(0.2 / (f[1] - f[0]))))
    lines = sorted(float(f[k]) for k in pk)
    # keep fundamentals: drop lines that are integer multiples (2..5) of a stronger line
    strength = {float(f[k]): float(p[k]) for k in pk}
    fund: list[float] = []
    for fl in sorted(lines, key=lambda x: -strength[x]):
        if any(abs(fl / g - round(fl / g)) < 0.02 and round(fl / g) >= 2 for g in fund):
            continue
        fund.append(fl)
    return sorted(fund)


# -- the locator ------------------------------------------------------------------------------------

def _band_list(lines: list[float], mode_list: list[tuple[float, float]], f_res: float, f_max: float,
               df: float) -> list[tuple]:
    half = max(2.5 * df, 0.08)
    bands = []
    taken = []
    for fl in lines:
        bands.append(("excitation", f"{fl:.2f} Hz", fl - half, fl + half))
        taken.append((fl - half, fl + half))
        for n in range(2, 6):
            fn = n * fl
            if fn < f_max:
                bands.append(("harmonic", f"{n} x {fl:.2f} Hz", fn - half, fn + half))
                taken.append((fn - half, fn + half))
    for fm, zeta in mode_list:
        if 0.2 < fm < f_max:
            w = max(3 * zeta * fm, half)
            bands.append(("mode", f"mode {fm:.2f} Hz", fm - w, fm + w))
            taken.append((fm - w, fm + w))
    edges = [0.2, 0.5, 1, 2, 3, 4, 5, 6, 8, 10, 13, 16, 20, 25, 32, 40, 50, 65, 80, 100, 130, 160, 200, 250, 320, f_max]
    edges = [e for e in edges if e <= f_max]
    for lo, hi in zip(edges[:-1], edges[1:]):
        bands.append(("broadband", f"{lo:g}-{hi:g} Hz", lo, hi))
    return bands


def locate(problem: Problem, ev: Evaluation, segment: str = "all", spec: M.ModelSpec | None = None,
           detail: bool = True) -> Location:
    """Where the residual of evaluation ``ev`` (on ``segment``) lives.  Without ``detail``
    only the channel, band and window tests are made (the adequacy check of a candidate)."""
    seg = problem.segments[segment]
    wh = seg.whitener
    chans = problem.channels
    X = wh.spectra(ev.resid)                                 # (n_f, C)
    Sdiag = np.real(np.einsum("kcc->kc", wh.S))
    zd = np.abs(X) ** 2 / Sdiag * 2.0                        # per channel, chi2 with 2 dof per bin
    zf = np.abs(wh.whiten_spectra(X)) ** 2 * 2.0             # fully whitened, channels independent
    f = wh.f
    df = f[1] - f[0]
    n_ch = len(chans)

    # channels
    ch_chi2, ch_sig = {}, {}
    for i, c in enumerate(chans):
        chi = float(zd[:, i].sum())
        dof = 2 * len(f)
        ch_chi2[c] = (chi, dof)
        ch_sig[c] = (chi - dof) / math.sqrt(2 * dof)

    # bands (fully whitened, summed over channels)
    lines = excitation_lines(problem.drive.alpha_g[seg.k0:seg.k1], problem.dt)
    mode_list = M.modes(problem.lin)
    raw = _band_list(lines, mode_list, df, 0.45 / problem.dt, df)
    bands = []
    for kind, label, lo, hi in raw:
        sel = (f >= lo) & (f < hi)
        if not np.any(sel):
            continue
        chi = float(zf[sel].sum())
        dof = int(2 * sel.sum() * n_ch)
        bands.append(Band(kind, label, max(lo, 0.0), hi, chi, dof, float(stats.chi2.sf(chi, dof))))
    thr = ALPHA / max(len(bands), 1)
    for b in bands:
        b.significant = b.p < thr

    # time windows: the fully whitened residual back in time (independent components)
    windows = _windows(problem, seg, wh.whiten_spectra(X), np.ones_like(Sdiag))

    if detail:
        curves, surface, patterns = _state_location(problem, ev, seg)
        ee = _equation_error(problem, spec or problem.spec0, ev, seg)
    else:
        curves, surface, patterns, ee = [], {}, {}, {}

    eqs = []
    sig_ch = {c for c, s in ch_sig.items() if s > 5}
    for name, group in (("plunge", PLUNGE_CHANNELS_ALL), ("pitch", PITCH_CHANNELS_ALL)):
        g = [c for c in group if c in chans]
        hit = [c for c in g if c in sig_ch]
        if len(hit) == len(g) and g:
            eqs.append(name)
        elif hit:
            eqs += [f"sensor:{c}" for c in hit]
    significant = bool(sig_ch) or any(b.significant for b in bands) or any(w[5] for w in windows)
    # narrow lines: bins whose whitened power stands far above the chi^2 tail
    tot = zf.sum(axis=1)
    thr_line = stats.chi2.isf(ALPHA / len(f), 2 * n_ch)
    peaks: list[tuple[float, float]] = []
    for k in np.argsort(tot)[::-1][:5]:
        if tot[k] > thr_line and not any(abs(f[k] - p) < 3 * df for p, _ in peaks):
            peaks.append((float(f[k]), float(tot[k])))
    loc = Location(ch_chi2, ch_sig, eqs, bands, windows, curves, surface, patterns, ee, significant)
    loc.peaks = peaks
    return loc


def _windows(problem: Problem, seg: Segment, X: np.ndarray, Sdiag: np.ndarray, width: float = 1.0) -> list:
    n = seg.k1 - seg.k0
    out = []
    zt: Any = []                # per component, then as one array
    for i in range(X.shape[1]):
        full = np.zeros(n // 2 + 1, dtype=complex)
        full[seg.whitener.bins] = X[:, i] / np.sqrt(Sdiag[:, i])
        zt.append(np.fft.irfft(full, n) * math.sqrt(n))       # ~unit variance, white
    zt = np.array(zt)
    k = max(1, int(round(width / problem.dt)))
    w = seg.window
    starts = list(range(0, n - k + 1, k))
    for s0 in starts:
        sl = slice(s0, s0 + k)
        if np.min(w[sl]) < 0.5:
            continue
        chi = float(np.sum(zt[:, sl] ** 2))
        dof = zt.shape[0] * k
        p = float(stats.chi2.sf(chi, dof))
        t0 = problem.rec.t0 + (seg.k0 + s0) * problem.dt
        out.append([t0, t0 + k * problem.dt, chi, dof, p, False])
    thr = ALPHA / max(len(out), 1)
    for row in out:
        row[5] = row[4] < thr
    return [tuple(r) for r in out]


def measured_state(problem: Problem, seg: Segment | None = None) -> dict:
    """Displacements (relative to the nominal equilibrium), velocities and accelerations
    from the recording: RVDTs smoothed (zero phase, SMOOTH_HZ) and differentiated."""
    dt = problem.dt
    x_eq = problem.lin.x_eq
    out = {}
    for eq, c_x, i_eq, _c_a in (("plunge", "rvdt_plunge", PL.X_H, "accel_plunge"),
                               ("pitch", "rvdt_pitch", PL.X_PHI, "accel_pitch")):
        if c_x not in problem.channels:
            continue
        xs = signals.lowpass_zero_phase(problem.y[c_x], dt, SMOOTH_HZ)
        out[eq] = {"x": xs - x_eq[i_eq], "v": signals.derivative(xs, dt),
                   "a": signals.derivative(signals.derivative(xs, dt), dt), "x_total": xs}
    return out


def _response_to_force(problem: Problem, seg: Segment, series: np.ndarray, dof: int) -> dict:
    """Channel responses of the linearised plant to a generalized force series (zero-padded
    FFT convolution, so the response is causal and starts at rest)."""
    n = len(series)
    nfft = 2 * n
    f = np.fft.rfftfreq(nfft, problem.dt)
    key = ("G_F", nfft, dof)
    cache = problem.__dict__.setdefault("_gf_cache", {})
    if key not in cache:
        cache[key] = M.force_transfer(problem.spec0, problem.lin, f, problem.dt, problem.channels, dof)
    G = cache[key]
    Fs = np.fft.rfft(series, nfft)
    return {c: np.fft.irfft(G[c] * Fs, nfft)[:n] for c in problem.channels}


def _state_location(problem: Problem, ev: Evaluation, seg: Segment) -> tuple[list[ForceCurve], dict, dict]:
    """Binned missing-force curves, binned restoring-force surface and pattern t-statistics."""
    st = measured_state(problem)
    curves, surface, patterns = [], {}, {}
    z_res = seg.whitener(ev.resid)
    for eq, dof in (("plunge", 0), ("pitch", 1)):
        if eq not in st:
            continue
        x = st[eq]["x"][seg.k0:seg.k1]
        v = st[eq]["v"][seg.k0:seg.k1]
        a = st[eq]["a"][seg.k0:seg.k1]
        sig = _signature(problem, seg, dof)
        curves.extend(_binned_curves(eq, x, v, sig, z_res))
        surface[eq] = _restoring_surface(x, v, sig, z_res)
        patterns[eq] = _pattern_tstats(eq, x, v, a, sig, z_res)
    return curves, surface, patterns


def _signature(problem: Problem, seg: Segment, dof: int) -> Signature:
    """series (a force history on DOF ``dof``) -> the whitened response it would cause."""
    def sig(series: np.ndarray) -> np.ndarray:
        return seg.whitener(_response_to_force(problem, seg, series, dof))
    return sig


def _binned_curves(eq: str, x: np.ndarray, v: np.ndarray, sig: Signature, z_res: np.ndarray) -> list[ForceCurve]:
    """Additive binned curves F(v) + F(x) of the missing force of equation ``eq``; a constant
    force is a static offset: one bin of each family is dropped (curves are defined up to a
    constant)."""
    ux, uf = ("m", "N") if eq == "plunge" else ("rad", "N m")
    cols = []
    edges_v = np.quantile(v, np.linspace(0, 1, N_BINS + 1))
    edges_x = np.quantile(x, np.linspace(0, 1, N_BINS + 1))
    iv = np.clip(np.searchsorted(edges_v, v, side="right") - 1, 0, N_BINS - 1)
    ix = np.clip(np.searchsorted(edges_x, x, side="right") - 1, 0, N_BINS - 1)
    for b in range(N_BINS):
        cols.append(sig((iv == b).astype(float)))
    for b in range(1, N_BINS):
        cols.append(sig((ix == b).astype(float)))
    A = np.stack(cols, axis=1)
    coef, cov = _lsq(A, z_res)
    fv = coef[:N_BINS]
    ev_ = np.sqrt(np.diag(cov))[:N_BINS]
    fx = np.concatenate(([0.0], coef[N_BINS:]))
    ex = np.concatenate(([0.0], np.sqrt(np.diag(cov))[N_BINS:]))
    cv = np.array([np.median(v[iv == b]) if np.any(iv == b) else np.nan for b in range(N_BINS)])
    cx = np.array([np.median(x[ix == b]) if np.any(ix == b) else np.nan for b in range(N_BINS)])
    return [ForceCurve(eq, "velocity", ux + "/s", uf, cv, fv - np.mean(fv), ev_),
            ForceCurve(eq, "displacement", ux, uf, cx, fx - np.mean(fx), ex)]


def _restoring_surface(x: np.ndarray, v: np.ndarray, sig: Signature, z_res: np.ndarray, ng: int = 5) -> tuple:
    """Restoring-force surface on a coarse ``ng`` x ``ng`` grid of (x, v) quantiles: (x edges,
    v edges, cell forces about their mean, their standard errors); cells of 20 samples or
    fewer are NaN."""
    ex_g = np.quantile(x, np.linspace(0, 1, ng + 1))
    ev_g = np.quantile(v, np.linspace(0, 1, ng + 1))
    gx = np.clip(np.searchsorted(ex_g, x, side="right") - 1, 0, ng - 1)
    gv = np.clip(np.searchsorted(ev_g, v, side="right") - 1, 0, ng - 1)
    scol, cells = [], []
    for i in range(ng):
        for j in range(ng):
            m = (gx == i) & (gv == j)
            if m.sum() > 20:
                scol.append(sig(m.astype(float)))
                cells.append((i, j))
    grid = np.full((ng, ng), np.nan)
    gerr = np.full((ng, ng), np.nan)
    if scol:
        cS, covS = _lsq(np.stack(scol, axis=1), z_res)
        eS = np.sqrt(np.diag(covS))
        for (i, j), c_, e_ in zip(cells, cS, eS):
            grid[i, j] = c_
            gerr[i, j] = e_
        grid -= np.nanmean(grid)
    return ex_g, ev_g, grid, gerr


def _pattern_tstats(eq: str, x: np.ndarray, v: np.ndarray, a: np.ndarray, sig: Signature,
                    z_res: np.ndarray) -> dict:
    """One-at-a-time pattern statistics (which shape the missing force has): t of each
    candidate shape's whitened response against the whitened residual."""
    xr, vr = max(np.std(x), 1e-30), max(np.std(v), 1e-30)
    pats = {
        f"sign({'h' if eq == 'plunge' else 'phi'}')": np.tanh(v / (0.05 * vr)),
        "velocity": v / vr,
        "velocity*|velocity|": v * np.abs(v) / vr ** 2,
        "displacement": x / xr,
        "displacement^3": (x / xr) ** 3,
        "sign(displacement)": np.tanh(x / (0.02 * xr)),
        "large |displacement|": np.clip(np.abs(x) - 1.2 * xr, 0, None) * np.sign(x) / xr,
        "acceleration": a / max(np.std(a), 1e-30),
    }
    tstat = {}
    for name, s in pats.items():
        col = sig(s)
        nn = float(col @ col)
        if nn <= 0:
            continue
        tstat[name] = float(col @ z_res) / math.sqrt(nn)
    return tstat


def _lsq(A: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    AtA = A.T @ A
    cov = np.linalg.pinv(AtA)
    coef = cov @ (A.T @ z)
    return coef, cov


def _equation_error(problem: Problem, spec: M.ModelSpec, ev: Evaluation, seg: Segment) -> dict:
    """Equation-error residual of Eqs. (1)-(2): measured acceleration minus the model's at the
    measured state (aerodynamic states from the simulation), through the accelerometer's
    conditioning, times the inertia: a generalized force (N or N m) per sample."""
    st = measured_state(problem)
    rows = M.simulate_states(spec, problem.drive, problem.x0)
    p = spec.rp.vector()
    n = problem.n
    x = np.zeros(PL.N_STATE)
    xdot = np.empty(PL.N_STATE)
    aux = np.empty(6)
    hdd = np.zeros(n)
    pdd = np.zeros(n)
    ag, agd = M.gust_at_model(spec, problem.drive)
    xeq = problem.lin.x_eq
    hx = st["plunge"]["x_total"] if "plunge" in st else np.full(n, xeq[PL.X_H])
    hv = st["plunge"]["v"] if "plunge" in st else np.zeros(n)
    px = st["pitch"]["x_total"] if "pitch" in st else np.full(n, xeq[PL.X_PHI])
    pv = st["pitch"]["v"] if "pitch" in st else np.zeros(n)
    aero = rows[:, 9:15]
    for k in range(n):
        x[0], x[1], x[2], x[3] = hx[k], hv[k], px[k], pv[k]
        x[4:10] = aero[k]
        PL.derivs(x, ag[k], agd[k], problem.drive.u[k], p, xdot, aux)
        hdd[k] = aux[0]
        pdd[k] = aux[1]
    out = {}
    for eq, c_a, model_a, inertia in (("plunge", "accel_plunge", hdd, spec.rp.m),
                                     ("pitch", "accel_pitch", pdd, spec.rp.J_e)):
        if c_a not in problem.channels:
            continue
        pred = M.sensor_output(spec.sensors[c_a], model_a, problem.dt)
        r = (problem.y[c_a] - pred)[seg.k0:seg.k1]
        r = r - np.mean(r)
        r = signals.lowpass_zero_phase(r, problem.dt, SMOOTH_HZ)
        force = inertia * r
        noise = inertia * problem.levels.sigma[c_a] * math.sqrt(2 * SMOOTH_HZ * problem.dt)
        out[eq] = {"force": force, "rms": float(np.std(force)), "noise_rms": float(noise),
                   "x": st[eq]["x"][seg.k0:seg.k1], "v": st[eq]["v"][seg.k0:seg.k1],
                   "unit": "N" if eq == "plunge" else "N m"}
    return out

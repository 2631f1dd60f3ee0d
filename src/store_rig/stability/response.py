"""Nonlinear aeroelastic response without gust (seed 000 Sec. IV.B, V.B): LCO, jumps, chaos.

The time histories come from the plant itself (:class:`store_rig.model.plant.Plant`, Eqs. 1-2 with
7-9 or the static curves), integrated block by block so that transients of thousands of
seconds (seed: about 2600 s at 25.4 m/s) need memory only for a decimated history and the
final analysis window.  A point starts from the static equilibrium plus a perturbation or,
in a continuation sweep, from the previous point's final state (so jumps and hysteresis show
when the airspeed is stepped up and down).

Each point is summarised from its final ``window`` seconds of pitch angle phi:

* :func:`measure_window` -- mean, half peak-to-peak ("amplitude (peak)"), rms about the mean,
  dominant frequency (Welch PSD), envelope growth rate (1/s) from the successive peaks;
* the LCO classification by the same detector code as the live node,
  :func:`store_rig.monitor.lco.classify_record` (fields classification, amplitude_peak, ...);
* Poincare section points (phi, phi') at upward zero crossings of h - h_bar (seed Fig. 13b)
  or of phi' (Fig. 15b).

Units: s, m/s, rad inside; ``*_deg`` fields in degrees; frequencies Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..model import plant
from ..model.params import RigParams

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

#: a pitch excursion about the equilibrium beyond this is reported as divergent (and stops)
#: (the seed's static curves cover theta0 = -25..25 deg, Fig. 3; beyond them the model is
#: extrapolated, so a larger excursion is not an LCO of the model but its divergence)
DIVERGE_DEG = 30.0
#: columns of :data:`store_rig.model.plant.OUTPUT_FIELDS` that hold the state vector, in X_* order
_ROW_STATE = [plant.OUTPUT_FIELDS.index(n) for n in
              ("h", "h_dot", "phi", "phi_dot", "c_l1", "c_l2", "c_l2_dot", "c_m1", "c_m2", "c_m2_dot")]


@dataclass
class ResponseSettings:
    """How one response point is simulated and analysed.

    duration: s simulated; dt: output period s (800 Hz as the DAQ); substeps: RK4 steps per
    sample; window: s at the end analysed (clipped to duration/2); record_rate: Hz of the
    decimated full history kept (0 keeps none); perturb_phi_deg / perturb_h: added to the
    static equilibrium for a fresh start; diverge_deg: stop limit on |phi - phi_bar|;
    block: samples per integration block.
    """

    duration: float = 600.0
    dt: float = 1.0 / 800.0
    substeps: int = 1
    window: float = 60.0
    record_rate: float = 0.0
    perturb_phi_deg: float = 1.0
    perturb_h: float = 0.0
    diverge_deg: float = DIVERGE_DEG
    block: int = 40000
    classify: bool = True
    classify_kw: dict = field(default_factory=dict)


@dataclass
class ResponsePoint:
    """Result of one airspeed point (picklable; compared bit for bit between executors)."""

    u: float
    aero_model: str
    theta0_deg: float
    phi_bar_deg: float
    h_bar: float
    start: str                      # "equilibrium" or "continued"
    simulated: float                # s actually simulated (less if divergent)
    diverged: bool
    no_equilibrium: bool
    x_final: np.ndarray
    metrics: dict
    classification: str | None
    report: dict | None
    poincare_h: np.ndarray          # (n, 2): phi_deg, phi_dot_deg_s at h - h_bar = 0 upward
    poincare_phidot: np.ndarray     # (n, 2): phi_deg, h_mm at phi' = 0 (maxima of phi)
    window_t: np.ndarray            # s, final window (full rate)
    window_phi_deg: np.ndarray
    window_h: np.ndarray            # m
    history_t: np.ndarray           # s, decimated
    history_phi_deg: np.ndarray
    history_h: np.ndarray


def measure_window(phi_deg: np.ndarray, dt: float) -> dict:
    """Window statistics of a pitch record (deg, period ``dt`` s).

    Returns mean_deg, max_deg, min_deg, amplitude_peak_deg = (max - min)/2, amplitude_rms_deg
    (about the mean), frequency_hz (Welch PSD peak, parabolic interpolation; NaN if the
    record is flat), growth_rate (1/s, slope of log peak height against time; NaN with
    fewer than 3 cycles; the envelope is half the rise from each trough to the next peak).
    """
    from scipy.signal import find_peaks, welch

    x = np.asarray(phi_deg, dtype=float)
    mean = float(np.mean(x))
    xc = x - mean
    out = dict(mean_deg=mean, max_deg=float(x.max()), min_deg=float(x.min()),
               amplitude_peak_deg=float((x.max() - x.min()) / 2), amplitude_rms_deg=float(np.std(x)),
               frequency_hz=math.nan, growth_rate=math.nan)
    if np.ptp(x) <= 1e-12 or len(x) < 64:
        return out
    nper = min(len(x), int(round(40.0 / dt)))   # 40 s segments: 0.025 Hz bins
    f, pxx = welch(xc, fs=1.0 / dt, nperseg=nper, detrend="constant")
    k = int(np.argmax(pxx[1:]) + 1)
    if 1 <= k < len(f) - 1:
        a, b, c = np.log(pxx[k - 1:k + 2] + 1e-300)
        den = a - 2 * b + c
        shift = 0.5 * (a - c) / den if den != 0 else 0.0
        out["frequency_hz"] = float(f[k] + shift * (f[1] - f[0]))
    else:
        out["frequency_hz"] = float(f[k])
    # envelope from half the rise of each trough-to-peak pair: independent of the window mean
    pk, _ = find_peaks(x)
    tr, _ = find_peaks(-x)
    pairs = []
    for p in pk:
        before = tr[tr < p]
        if len(before):
            q = before[-1]
            a = 0.5 * (x[p] - x[q])
            if a > 0:
                pairs.append((0.5 * (p + q) * dt, a))
    if len(pairs) >= 3:
        tt, aa = np.array(pairs).T
        out["growth_rate"] = float(np.polyfit(tt, np.log(aa), 1)[0])
    return out


def poincare_points(t: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Values of (b, c) where ``a`` crosses zero upward, by linear interpolation in time."""
    a = np.asarray(a)
    idx = np.where((a[:-1] < 0) & (a[1:] >= 0))[0]
    if len(idx) == 0:
        return np.zeros((0, 2))
    w = -a[idx] / (a[idx + 1] - a[idx])
    bb = b[idx] + w * (b[idx + 1] - b[idx])
    cc = c[idx] + w * (c[idx + 1] - c[idx])
    return np.column_stack([bb, cc])


def detector_kw(s: "ResponseSettings", u: float, rp: RigParams | None = None) -> dict:
    """Keyword arguments of :func:`store_rig.monitor.lco.classify_record` for a sweep point.

    The emulated model has no amplitude stops unless configured, so the detector's stop
    amplitude is the sweep's divergence limit ``s.diverge_deg`` (the live node keeps the
    rig's +-10 deg of seed 003).  The model is the plant here, so the detector is given its
    linearised envelope rate at ``u`` (``linear_rate``, :func:`store_rig.stability.flutter.least_damped_rate`
    of ``rp``): the equivalence bound of a limit cycle follows the damping near the flutter
    speed.  ``s.classify_kw`` overrides.
    """
    from .flutter import least_damped_rate

    lim = math.radians(s.diverge_deg)
    kw = {"stop_amplitude": lim, "divergence_bound": 2.0 * lim, "airspeed": float(u)}
    if rp is not None:
        kw["linear_rate"] = least_damped_rate(rp, u)
    return {**kw, **s.classify_kw}


def _classify(phi_rel_deg: np.ndarray, dt: float, kw: dict) -> tuple[str | None, dict | None]:
    """Classification by the live detector, :func:`store_rig.monitor.lco.classify_record`.

    Returns (classification, report as a dict) or (None, None) if the detector module is
    not installed.
    """
    try:
        from ..monitor.lco import detector as lco
    except ImportError:
        return None, None
    import dataclasses

    rep = lco.classify_record(np.radians(phi_rel_deg), dt, **kw)
    if dataclasses.is_dataclass(rep):
        raw = dataclasses.asdict(rep)
    elif hasattr(rep, "_asdict"):
        raw = rep._asdict()
    else:
        raw = dict(vars(rep))
    d = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in raw.items()}
    return str(rep.classification), d


def simulate_point(rp: RigParams, u: float, s: ResponseSettings, x0: np.ndarray | None = None) -> ResponsePoint:
    """Simulate the response at constant airspeed ``u`` (m/s), gust off.

    Starts from ``x0`` (a continuation) or from the static equilibrium plus
    ``s.perturb_phi_deg``/``s.perturb_h``.  Integration stops early when
    |phi - phi_bar| > ``s.diverge_deg`` or the state is not finite (``diverged``).
    """
    rp = rp if rp.dof_mode == "coupled" else rp.with_(dof_mode="coupled")
    theta0_deg = math.degrees(rp.theta0)
    try:
        x_eq = plant.static_equilibrium(rp, u)
    except (RuntimeError, ZeroDivisionError):
        return _empty_point(rp, u, theta0_deg, s)
    phi_bar, h_bar = float(x_eq[plant.X_PHI]), float(x_eq[plant.X_H])
    x, start = _start_state(x_eq, x0, s)
    dt = s.dt
    window = min(s.window, 0.5 * s.duration)
    pl = plant.Plant(rp, dt, s.substeps, x0=x)
    run = _integrate(pl, float(u), s, phi_bar, window)
    win, done, diverged = run.win, run.done, run.diverged
    simulated = max(done - 1, 0) * dt
    if win:
        wt = np.concatenate([w[0] for w in win])
        wr = np.concatenate([w[1] for w in win])
    else:
        wt, wr = np.zeros(0), np.zeros((0, 3))
    if diverged:
        keep = wt >= wt[-1] - window if len(wt) else slice(None)
        wt, wr = wt[keep], wr[keep]
    w_phi = np.degrees(wr[:, 1])
    w_h = wr[:, 0]
    metrics = measure_window(w_phi, dt) if len(w_phi) else {}
    if metrics:
        metrics["offset_deg"] = metrics["mean_deg"] - math.degrees(phi_bar)
    cls, rep = (None, None)
    if s.classify and len(w_phi) > 16 and not diverged:
        cls, rep = _classify(w_phi - math.degrees(phi_bar), dt, detector_kw(s, u, rp))
    if diverged:
        cls = "diverged"
    ph = poincare_points(wt, w_h - h_bar, w_phi, np.degrees(wr[:, 2])) if len(wt) > 2 else np.zeros((0, 2))
    pp = poincare_points(wt, -wr[:, 2], w_phi, w_h * 1e3) if len(wt) > 2 else np.zeros((0, 2))
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
    assert pl.x is not None         # the plant was given its start state x
    x_final = pl.x.copy()
    if diverged:
        # the block ran on past the limit: keep the last state inside it (rows hold all states)
        x_final = run.last_state if run.last_state is not None else np.full(plant.N_STATE, np.nan)
    return ResponsePoint(
        u=float(u), aero_model=rp.aero_model, theta0_deg=theta0_deg,
        phi_bar_deg=math.degrees(phi_bar), h_bar=h_bar, start=start, simulated=float(simulated),
        diverged=diverged, no_equilibrium=False, x_final=x_final, metrics=metrics,
        classification=cls, report=rep, poincare_h=ph, poincare_phidot=pp,
        window_t=wt, window_phi_deg=w_phi, window_h=w_h,
        history_t=cat(run.hist_t), history_phi_deg=cat(run.hist_phi), history_h=cat(run.hist_h))


def _start_state(x_eq: np.ndarray, x0: np.ndarray | None, s: ResponseSettings) -> tuple[np.ndarray, str]:
    """The initial state: ``x0`` (a continuation, if finite) or the static equilibrium plus
    ``s.perturb_phi_deg`` (deg) / ``s.perturb_h`` (m)."""
    if x0 is None or not np.all(np.isfinite(x0)):
        x = x_eq.copy()
        x[plant.X_PHI] += math.radians(s.perturb_phi_deg)
        x[plant.X_H] += s.perturb_h
        return x, "equilibrium"
    return np.array(x0, dtype=float), "continued"


@dataclass
class _Integration:
    """The decimated history (s, deg, m), the blocks of the last ``window`` (t, [h, phi,
    phi']), the last state before a divergence, the samples done, whether it diverged."""

    hist_t: list = field(default_factory=list)
    hist_phi: list = field(default_factory=list)
    hist_h: list = field(default_factory=list)
    win: list = field(default_factory=list)
    last_state: np.ndarray | None = None
    done: int = 0
    diverged: bool = False


def _integrate(pl: plant.Plant, u: float, s: ResponseSettings, phi_bar: float, window: float) -> _Integration:
    """Step ``pl`` at airspeed ``u`` (m/s) for ``s.duration`` s in blocks of ``s.block``,
    stopping at the first sample with a non-finite state or |phi - phi_bar| > ``s.diverge_deg``."""
    dt = s.dt
    n_total = int(round(s.duration / dt)) + 1
    n_win = int(round(window / dt)) + 1
    dec = int(round(1.0 / (s.record_rate * dt))) if s.record_rate > 0 else 0
    lim = math.radians(s.diverge_deg)
    r = _Integration()
    while r.done < n_total:
        done = r.done
        n = min(s.block, n_total - done)
        zeros = np.zeros(n)
        rows = pl.step_block(zeros, zeros, np.full(n, u))
        phi = rows[:, 3]
        bad = ~np.isfinite(rows).all(axis=1) | (np.abs(phi - phi_bar) > lim)
        if bad.any():
            k = int(np.argmax(bad))
            rows = rows[:k]
            r.diverged = True
        if len(rows):
            r.last_state = rows[-1, _ROW_STATE]
        t = (done + np.arange(len(rows))) * dt
        if dec:
            sel = ((done + np.arange(len(rows))) % dec) == 0
            r.hist_t.append(t[sel])
            r.hist_phi.append(np.degrees(rows[sel, 3]))
            r.hist_h.append(rows[sel, 0])
        if r.diverged:
            r.win.append((t, rows[:, [0, 3, 4]]))
        elif done + n > n_total - n_win:
            lo = max(0, n_total - n_win - done)
            r.win.append((t[lo:], rows[lo:, [0, 3, 4]]))
        r.done += len(rows)
        if r.diverged:
            break
    return r


def _empty_point(rp: RigParams, u: float, theta0_deg: float, s: ResponseSettings) -> ResponsePoint:
    z = np.zeros(0)
    return ResponsePoint(u=float(u), aero_model=rp.aero_model, theta0_deg=theta0_deg,
                         phi_bar_deg=math.nan, h_bar=math.nan, start="none", simulated=0.0,
                         diverged=True, no_equilibrium=True, x_final=np.full(plant.N_STATE, np.nan),
                         metrics={}, classification="no_equilibrium", report=None,
                         poincare_h=np.zeros((0, 2)), poincare_phidot=np.zeros((0, 2)),
                         window_t=z, window_phi_deg=z, window_h=z, history_t=z,
                         history_phi_deg=z, history_h=z)


def continuation(rp: RigParams, speeds: Iterable[float], s: ResponseSettings, x0: np.ndarray | None = None,
                 progress: Callable[..., None] | None = None) -> list[ResponsePoint]:
    """Points at ``speeds`` in the given order, each starting from the previous final state.

    The first point starts from ``x0`` or the perturbed equilibrium; after a divergent point
    the next starts afresh from its perturbed equilibrium.  ``progress`` is called with 1
    after each point.
    """
    out = []
    x = x0
    for u in speeds:
        r = simulate_point(rp, float(u), s, x)
        out.append(r)
        x = None if r.diverged else r.x_final
        if progress:
            progress(1)
    return out


# -- figures ----------------------------------------------------------------------------

def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_time_history(r: ResponsePoint, path: str, title: str = "") -> None:
    """Pitch time history (decimated full run and the final window), seed Figs. 11, 13a, 15a."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.6))
    if len(r.history_t):
        axes[0].plot(r.history_t, r.history_phi_deg, lw=0.5)
    axes[0].axhline(r.phi_bar_deg, color="k", lw=0.6, ls="--", label="static equilibrium")
    axes[0].set_xlabel("t, s")
    axes[0].set_ylabel("phi, deg")
    axes[0].legend(fontsize=7, loc="upper right")
    axes[1].plot(r.window_t, r.window_phi_deg, lw=0.8)
    axes[1].set_xlim(r.window_t[-1] - min(10.0, np.ptp(r.window_t)) if len(r.window_t) else 0,
                     r.window_t[-1] if len(r.window_t) else 1)
    axes[1].set_xlabel("t, s (end of the run)")
    axes[1].set_ylabel("phi, deg")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"{r.aero_model}, theta0 = {r.theta0_deg:g} deg, u = {r.u:g} m/s: "
                 f"{r.classification}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_psd_poincare(r: ResponsePoint, path: str, section: str = "h", title: str = "") -> None:
    """PSD of the final window and a Poincare map (seed Figs. 13b, 15b, 16).

    ``section`` "h": points (phi, phi') where h - h_bar crosses 0 upward;
    "phidot": points (phi, h) where phi' = 0 (phi at its maxima).
    """
    from scipy.signal import welch

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    dt = r.window_t[1] - r.window_t[0]
    x = r.window_phi_deg - np.mean(r.window_phi_deg)
    f, pxx = welch(x, fs=1.0 / dt, nperseg=min(len(x), int(40 / dt)))
    axes[0].semilogy(f, pxx + 1e-16)
    axes[0].set_xlim(0, 8)
    axes[0].set_xlabel("frequency, Hz")
    axes[0].set_ylabel("PSD of phi, deg^2/Hz")
    if section == "h":
        pts = r.poincare_h
        axes[1].set_xlabel("phi, deg")
        axes[1].set_ylabel("phi', deg/s")
        axes[1].set_title("Poincare section h - h_bar = 0 (upward)", fontsize=9)
    else:
        pts = r.poincare_phidot
        axes[1].set_xlabel("phi, deg")
        axes[1].set_ylabel("h, mm")
        axes[1].set_title("Poincare section phi' = 0 (maxima)", fontsize=9)
    axes[1].plot(pts[:, 0], pts[:, 1], ".", ms=3)
    axes[1].ticklabel_format(useOffset=False)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"{r.aero_model}, theta0 = {r.theta0_deg:g} deg, u = {r.u:g} m/s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

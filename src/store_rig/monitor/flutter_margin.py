"""Flutter speed predicted from sub-critical airspeed steps (ROS-free).

While the tunnel steps the airspeed below the flutter speed (seed 003's procedure), the
response of the model to the tunnel turbulence is recorded at every step.  Per step:

1. Two coupled modes are identified from the output-only response (pitch and plunge RVDT):
   NExT-ERA.  The channels are scaled to unit rms and block-averaged to about
   ``fs_target``; their correlation functions R_k = E[y_{t+k} y_t^T] (the free-decay
   response of the system under broadband excitation, James et al. 1995) are estimated per
   segment and averaged; the Eigensystem Realization Algorithm (Juang & Pappa 1985) fits a
   discrete state matrix of order ``order`` to the block Hankel matrices of R_k:
   H0 = U S V^T (truncated), A = S^-1/2 U^T H1 V S^-1/2, eigenvalues z -> s = ln(z)/h.
   The two physical modes are the poles inside ``f_band`` with damping ratio below
   ``zeta_max`` that carry the largest part of the correlation (modal amplitude norm),
   ordered by frequency.  Each mode: s = -beta + i omega (beta 1/s, omega rad/s).
2. The uncertainty of each step comes from a bootstrap over the correlation segments
   (segments drawn with replacement, ERA repeated, ``n_boot`` times).
3. Zimmerman-Weissenburger flutter margin (Zimmerman & Weissenburger 1964) of the
   binary system with roots -beta_1 +- i omega_1, -beta_2 +- i omega_2::

       F = [ (w2^2 - w1^2)/2 + (b2^2 - b1^2)/2 ]^2 + 4 b1 b2 [ (w2^2 + w1^2)/2 + 2 ((b2 + b1)/2)^2 ]
           - [ (b2 - b1)/(b2 + b1) (w2^2 - w1^2)/2 + 2 ((b2 + b1)/2)^2 ]^2

   (the Routh-Hurwitz discriminant of the quartic divided by its cubic coefficient
   squared; F > 0 stable, F = 0 at flutter).  For a binary system in quasi-steady flow F is
   a quadratic in the dynamic pressure q = rho u^2 / 2 and in practice close to linear near
   flutter: a polynomial of degree ``zw_degree`` (default 1) is fitted to (q_i, F_i),
   weighted by the bootstrap spread of F_i, and its root beyond the last step gives q_f,
   u_f = sqrt(2 q_f / rho).
4. Beside it the simpler damping extrapolation: the decay rate beta of the least-damped
   mode against u, fitted by a polynomial (degree ``damping_degree``), extrapolated to
   beta = 0.
Uncertainties of both predictions: Monte Carlo over the per-step bootstrap (every draw takes
one bootstrap replicate of every step, refits and finds the root); the reported value is the
estimate from the point estimates, the spread the standard deviation and the 5-95 %
percentiles of the draws that found a root (the fraction that did is reported too).

Units: s, Hz, rad/s, 1/s, m/s, Pa.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray


# -- identification ---------------------------------------------------------------------------
@dataclass
class Mode:
    """One identified mode s = -beta + i omega."""

    frequency: float        # Hz, omega / 2 pi (damped)
    damping_ratio: float    # 1, beta / |s|
    beta: float             # 1/s, decay rate (positive: stable)
    omega: float            # rad/s, damped circular frequency
    weight: float = 0.0     # share of the correlation carried by the mode


def _block_mean(y: np.ndarray, r: int) -> np.ndarray:
    m = y.shape[0] // r
    return y[: m * r].reshape(m, r, y.shape[1]).mean(axis=1)


def correlations(y: np.ndarray, n_lags: int) -> np.ndarray:
    """Unbiased correlation functions R[k] = mean_t y[t+k] y[t]^T, k = 0..n_lags-1 (FFT)."""
    n, m = y.shape
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    Y = np.fft.rfft(y, nfft, axis=0)
    R = np.empty((n_lags, m, m))
    for i in range(m):
        for j in range(m):
            c = np.fft.irfft(Y[:, i] * np.conj(Y[:, j]), nfft)[:n_lags]
            R[:, i, j] = c / (n - np.arange(n_lags))
    return R


def era_modes(R: np.ndarray, h: float, order: int, rows: int, cols: int, start: int = 1) -> list[Mode]:
    """Poles of the ERA fit to the correlation sequence ``R`` (lags spaced ``h`` s).

    Block Hankel H0[i, j] = R[start + i + j], H1 the same shifted by one lag; ``order`` is
    the state dimension kept.  Returns the modes with omega > 0 and their weights (norm of
    the modal output-controllability product, normalised to sum 1).
    """
    m = R.shape[1]
    need = start + rows + cols
    if R.shape[0] < need:
        raise ValueError(f"ERA needs {need} correlation lags, got {R.shape[0]}")
    H0 = np.empty((rows * m, cols * m))
    H1 = np.empty_like(H0)
    for i in range(rows):
        for j in range(cols):
            H0[i * m:(i + 1) * m, j * m:(j + 1) * m] = R[start + i + j]
            H1[i * m:(i + 1) * m, j * m:(j + 1) * m] = R[start + i + j + 1]
    U, S, Vt = np.linalg.svd(H0, full_matrices=False)
    n = min(order, int(np.sum(S > S[0] * 1e-12)))
    U, S, Vt = U[:, :n], S[:n], Vt[:n]
    si = 1.0 / np.sqrt(S)
    A = (si[:, None] * (U.T @ H1 @ Vt.T)) * si[None, :]
    C = U[:m] * np.sqrt(S)[None, :]
    Bm = (np.sqrt(S)[:, None] * Vt)[:, :m]
    z, W = np.linalg.eig(A)
    Winv = np.linalg.inv(W)
    modes = []
    wts = []
    for k in range(z.size):
        if z[k].imag <= 0 or abs(z[k]) <= 0:
            continue
        s = np.log(z[k]) / h
        wt = float(np.linalg.norm(C @ W[:, k]) * np.linalg.norm(Winv[k] @ Bm))
        modes.append(Mode(frequency=float(s.imag / (2 * math.pi)), damping_ratio=float(-s.real / abs(s)),
                          beta=float(-s.real), omega=float(s.imag)))
        wts.append(wt)
    tot = sum(wts) or 1.0
    for md, wt in zip(modes, wts):
        md.weight = wt / tot
    return modes


@dataclass
class IdentSettings:
    """How modes are identified from one airspeed step (see the module docstring).

    f_band: Hz, where the two structural modes are sought; zeta_max: largest damping ratio
    of a physical mode; fs_target: Hz after block averaging; segment: s, length of the
    correlation segments; lag_window: s of correlation used by ERA (rows = cols = half);
    order: ERA state dimension; n_boot: bootstrap replicates; seed: of the bootstrap.
    """

    f_band: tuple = (0.9, 3.0)
    zeta_max: float = 0.4
    fs_target: float = 25.0
    segment: float = 60.0
    lag_window: float = 8.0
    order: int = 12
    n_boot: int = 40
    seed: int = 0


@dataclass
class StepModes:
    """The two modes identified at one airspeed step, with their bootstrap replicates."""

    airspeed: float                 # m/s
    q: float                        # Pa
    modes: list                     # [Mode, Mode] by frequency (point estimate)
    boot: np.ndarray                # (n_ok, 4): beta1, omega1, beta2, omega2 per replicate
    duration: float                 # s of data used
    zw_F: float = math.nan          # (rad/s)^4, F of the point estimate

    @property
    def beta_std(self) -> np.ndarray:
        return np.std(self.boot[:, [0, 2]], axis=0, ddof=1) if len(self.boot) > 1 else np.full(2, math.nan)

    @property
    def least_damped(self) -> Mode:
        return min(self.modes, key=lambda md: md.beta)


def _pick_two(modes: list[Mode], s: IdentSettings) -> list[Mode] | None:
    cand = [md for md in modes if s.f_band[0] <= md.frequency <= s.f_band[1] and md.damping_ratio < s.zeta_max]
    if len(cand) < 2:
        return None
    cand.sort(key=lambda md: -md.weight)
    two = cand[:2]
    two.sort(key=lambda md: md.frequency)
    return two


def identify_step(y: np.ndarray, dt: float, airspeed: float, rho: float,
                  settings: IdentSettings | None = None) -> StepModes:
    """Two coupled modes from the response ``y`` (n samples x channels) at one airspeed.

    Raises ``ValueError`` with the reason when the record is too short or the fit finds
    fewer than two modes in the band (e.g. no excitation).
    """
    s = settings or IdentSettings()
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if not np.all(np.isfinite(y)):
        raise ValueError("response contains non-finite samples")
    r = max(1, int(round(1.0 / (dt * s.fs_target))))
    h = r * dt
    z = _block_mean(y - y.mean(axis=0), r)
    z = z - z.mean(axis=0)
    sd = z.std(axis=0)
    if np.any(sd <= 0):
        raise ValueError("a channel is constant: no response to identify from")
    z = z / sd
    nseg = int(s.segment / h)
    n_lags = int(round(s.lag_window / h)) + 3
    if nseg < 2 * n_lags:
        raise ValueError(f"segment {s.segment} s is too short for lag window {s.lag_window} s")
    k = z.shape[0] // nseg
    if k < 2:
        raise ValueError(f"{z.shape[0] * h:.1f} s of data: at least {2 * s.segment:g} s needed")
    segs = np.stack([correlations(z[i * nseg:(i + 1) * nseg], n_lags) for i in range(k)])
    rows = cols = (n_lags - 3) // 2

    def fit(R: NDArray[np.float64]):
        return _pick_two(era_modes(R, h, s.order, rows, cols), s)

    two = fit(correlations(z, n_lags))
    if two is None:
        raise ValueError(f"fewer than two modes found in {s.f_band[0]:g}-{s.f_band[1]:g} Hz "
                         f"with damping ratio < {s.zeta_max:g}")
    rng = np.random.default_rng(s.seed)
    boot = []
    for _ in range(s.n_boot):
        pick = rng.integers(0, k, size=k)
        b = fit(segs[pick].mean(axis=0))
        if b is not None:
            boot.append([b[0].beta, b[0].omega, b[1].beta, b[1].omega])
    q = 0.5 * rho * airspeed ** 2
    st = StepModes(airspeed=float(airspeed), q=q, modes=two, boot=np.array(boot).reshape(-1, 4),
                   duration=float(y.shape[0] * dt))
    st.zw_F = float(zw_margin(two[0].beta, two[0].omega, two[1].beta, two[1].omega))
    return st


# -- flutter margin -------------------------------------------------------------------------
def zw_margin(b1: npt.ArrayLike, w1: npt.ArrayLike, b2: npt.ArrayLike,
              w2: npt.ArrayLike) -> float | NDArray[np.float64]:
    """Zimmerman-Weissenburger flutter margin F of two modes (see module docstring), (rad/s)^4.

    Arguments may be arrays (broadcast).
    """
    b1, w1, b2, w2 = (np.asarray(v, dtype=float) for v in (b1, w1, b2, w2))
    bs = b1 + b2
    with np.errstate(divide="ignore", invalid="ignore"):
        f = (((w2 ** 2 - w1 ** 2) / 2 + (b2 ** 2 - b1 ** 2) / 2) ** 2
             + 4 * b1 * b2 * ((w2 ** 2 + w1 ** 2) / 2 + 2 * (bs / 2) ** 2)
             - ((b2 - b1) / bs * ((w2 ** 2 - w1 ** 2) / 2) + 2 * (bs / 2) ** 2) ** 2)
    return f if f.ndim else float(f)


def _root_beyond(x: np.ndarray, yv: np.ndarray, degree: int, x_last: float,
                 w: NDArray[np.float64] | None = None) -> float:
    """Smallest root > x_last of the (weighted) least-squares polynomial; NaN if none."""
    deg = min(degree, x.size - 1)
    if deg < 1:
        return math.nan
    c = np.polyfit(x, yv, deg, w=w)
    roots = np.roots(c)
    real = [float(r.real) for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r.real)) and r.real > x_last]
    return min(real) if real else math.nan


@dataclass
class FlutterPrediction:
    """Predicted flutter speed from the sub-critical steps so far (NaN when not possible).

    u_zw / u_damping: m/s, point estimates (ZW margin, damping extrapolation);
    *_std: m/s, standard deviation of the Monte Carlo roots; *_p05, *_p95: percentiles;
    *_found: fraction of Monte Carlo draws with a root; n_steps: steps used;
    q_zw: Pa, dynamic pressure of the ZW root.
    """

    u_zw: float = math.nan
    u_zw_std: float = math.nan
    u_zw_p05: float = math.nan
    u_zw_p95: float = math.nan
    u_zw_found: float = 0.0
    q_zw: float = math.nan
    u_damping: float = math.nan
    u_damping_std: float = math.nan
    u_damping_p05: float = math.nan
    u_damping_p95: float = math.nan
    u_damping_found: float = 0.0
    n_steps: int = 0
    steps: list = field(default_factory=list)   # per step: airspeed, F, beta1, beta2, f1, f2

    def to_dict(self) -> dict:
        from dataclasses import asdict
        return asdict(self)


class FlutterMarginTracker:
    """Collects identified steps and predicts the flutter speed (ZW and damping).

    Parameters
    ----------
    rho : float
        Air density, kg/m^3.
    zw_degree, damping_degree : int
        Polynomial degrees of the extrapolations (reduced when fewer steps exist).  The
        fits are weighted by the inverse bootstrap variance of each step's F or beta.
    last_steps : int
        Only the last this many steps enter the fits (the trend near flutter matters).
    n_mc : int
        Monte Carlo draws of the uncertainty.
    """

    def __init__(self, rho: float = 1.225, zw_degree: int = 1, damping_degree: int = 1,
                 last_steps: int = 5, n_mc: int = 400, seed: int = 0,
                 settings: IdentSettings | None = None):
        self.rho = float(rho)
        self.zw_degree = int(zw_degree)
        self.damping_degree = int(damping_degree)
        self.last_steps = int(last_steps)
        self.n_mc = int(n_mc)
        self.seed = int(seed)
        self.settings = settings or IdentSettings()
        self.steps: list[StepModes] = []
        self.rejected: list[tuple[float, str]] = []

    def add_step(self, y: np.ndarray, dt: float, airspeed: float) -> StepModes | None:
        """Identify one step (``y``: samples x channels) and keep it; None if it failed."""
        try:
            st = identify_step(y, dt, airspeed, self.rho, self.settings)
        except ValueError as exc:
            self.rejected.append((float(airspeed), str(exc)))
            return None
        self.steps.append(st)
        return st

    def add(self, st: StepModes) -> None:
        self.steps.append(st)

    def predict(self) -> FlutterPrediction:
        out = FlutterPrediction()
        steps = sorted(self.steps, key=lambda s: s.airspeed)[-self.last_steps:]
        out.n_steps = len(steps)
        out.steps = [dict(airspeed=s.airspeed, F=s.zw_F, beta1=s.modes[0].beta, beta2=s.modes[1].beta,
                          f1=s.modes[0].frequency, f2=s.modes[1].frequency) for s in steps]
        if len(steps) < 2:
            return out
        u = np.array([s.airspeed for s in steps])
        q = np.array([s.q for s in steps])
        F = np.array([s.zw_F for s in steps])
        beta_min = np.array([s.least_damped.beta for s in steps])
        wF = wb = None
        if all(len(s.boot) >= 2 for s in steps):
            sF = np.array([np.std(zw_margin(s.boot[:, 0], s.boot[:, 1], s.boot[:, 2], s.boot[:, 3]), ddof=1)
                           for s in steps])
            sb = np.array([np.std(np.min(s.boot[:, [0, 2]], axis=1), ddof=1) for s in steps])
            if np.all(sF > 0) and np.all(np.isfinite(sF)):
                wF = 1.0 / sF     # numpy's polyfit weights multiply the residuals
            if np.all(sb > 0) and np.all(np.isfinite(sb)):
                wb = 1.0 / sb
        q_f = _root_beyond(q, F, self.zw_degree, q[-1], wF)
        out.q_zw = q_f
        out.u_zw = math.sqrt(2 * q_f / self.rho) if math.isfinite(q_f) and q_f > 0 else math.nan
        out.u_damping = _root_beyond(u, beta_min, self.damping_degree, u[-1], wb)
        # Monte Carlo over the bootstrap replicates
        rng = np.random.default_rng(self.seed)
        if all(len(s.boot) >= 2 for s in steps):
            uz, ud = [], []
            for _ in range(self.n_mc):
                Fi, bi = [], []
                for s in steps:
                    b = s.boot[rng.integers(0, len(s.boot))]
                    Fi.append(float(zw_margin(b[0], b[1], b[2], b[3])))
                    bi.append(min(b[0], b[2]))
                qf = _root_beyond(q, np.array(Fi), self.zw_degree, q[-1], wF)
                uz.append(math.sqrt(2 * qf / self.rho) if math.isfinite(qf) and qf > 0 else math.nan)
                ud.append(_root_beyond(u, np.array(bi), self.damping_degree, u[-1], wb))
            for name, arr in (("zw", np.array(uz)), ("damping", np.array(ud))):
                ok = arr[np.isfinite(arr)]
                setattr(out, f"u_{name}_found", float(ok.size / max(arr.size, 1)))
                if ok.size >= 2:
                    setattr(out, f"u_{name}_std", float(np.std(ok, ddof=1)))
                    setattr(out, f"u_{name}_p05", float(np.percentile(ok, 5)))
                    setattr(out, f"u_{name}_p95", float(np.percentile(ok, 95)))
        return out


# -- steps from a stream ----------------------------------------------------------------------
class MarginMonitor:
    """Cuts a streamed response into constant-airspeed steps and predicts the flutter speed.

    Samples arrive block by block with the airspeed of every sample (m/s).  A step is a run
    of samples whose airspeed stays within ``u_tol`` of its first value; the first
    ``settle`` s of a step (the transient after the airspeed change) are skipped, at most
    ``max_duration`` s are kept, and a step with at least ``min_duration`` s kept is
    identified (:func:`identify_step`) when the airspeed leaves it or when ``max_duration``
    is reached.  Steps below ``u_min`` (tunnel off) are ignored.  Identification failures
    are kept with their reason in ``tracker.rejected``.

    The same object serves the live ``lco_detector`` node and offline analysis, so both
    predict the same flutter speed from the same samples.
    """

    def __init__(self, dt: float, rho: float = 1.225, settle: float = 30.0, min_duration: float = 120.0,
                 max_duration: float = 600.0, u_tol: float = 1e-6, u_min: float = 1.0,
                 tracker: FlutterMarginTracker | None = None):
        self.dt = float(dt)
        self.settle = float(settle)
        self.min_n = int(round(min_duration / dt))
        self.max_n = int(round(max_duration / dt))
        self.settle_n = int(round(settle / dt))
        self.u_tol = float(u_tol)
        self.u_min = float(u_min)
        self.tracker = tracker or FlutterMarginTracker(rho=rho)
        seg = self.tracker.settings.segment
        if min_duration < 2 * seg:
            raise ValueError(f"min_duration {min_duration:g} s is shorter than two correlation segments "
                             f"(2 x {seg:g} s)")
        if max_duration < min_duration:
            raise ValueError(f"max_duration {max_duration:g} s is below min_duration {min_duration:g} s")
        self._u: float | None = None
        self._u_last = math.nan
        self._seen = 0
        self._buf: list = []
        self._kept = 0
        self._done = False
        self.prediction = FlutterPrediction()

    def update(self, channels: np.ndarray, airspeed: float | np.ndarray) -> StepModes | None:
        """Feed samples (n x channels) and their airspeeds (m/s; NaN while the airspeed is
        changing or unknown); returns a step when one is identified."""
        y = np.asarray(channels, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        u = np.broadcast_to(np.asarray(airspeed, dtype=float), (y.shape[0],))
        out = None
        i = 0
        n = y.shape[0]
        while i < n:
            if not math.isfinite(u[i]):
                # airspeed unknown or changing: no step here
                out = self._finish() or out
                self._u = None
                bad = ~np.isfinite(u[i:])
                i += int(np.argmin(bad)) if not bad.all() else n - i
                continue
            if self._u is None or not abs(u[i] - self._u) <= self.u_tol:
                out = self._finish() or out
                self._u = float(u[i])
                self._seen = 0
            # run of samples at this airspeed
            same = np.abs(u[i:] - self._u) <= self.u_tol
            j = i + (int(np.argmin(same)) if not same.all() else n - i)
            self._u_last = float(u[j - 1])
            seg = y[i:j]
            lo = max(0, self.settle_n - self._seen)
            self._seen += seg.shape[0]
            if not self._done and self._u >= self.u_min and lo < seg.shape[0]:
                take = seg[lo:][: self.max_n - self._kept]
                if take.size and np.all(np.isfinite(take)):
                    self._buf.append(take.copy())
                    self._kept += take.shape[0]
                elif take.size:
                    self._buf, self._kept = [], 0       # a non-finite sample spoils the step
                if self._kept >= self.max_n:
                    out = self._finish(keep_u=True) or out
            i = j
        return out

    def flush(self) -> StepModes | None:
        """End of the run: identify the step in progress (if long enough)."""
        return self._finish()

    def _finish(self, keep_u: bool = False) -> StepModes | None:
        st = None
        if self._kept >= self.min_n and not self._done:
            y = np.concatenate(self._buf)
            st = self.tracker.add_step(y, self.dt, self._u_last)
            self.prediction = self.tracker.predict()
        self._buf, self._kept = [], 0
        self._done = keep_u
        return st

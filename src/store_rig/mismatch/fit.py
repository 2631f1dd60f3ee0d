"""Output-error estimation of candidate terms (step 4) and the machinery the ranking uses.

A :class:`Problem` holds one recording, its measured gust drive, the nominal model, the
noise model and two segments: ``fit`` (the first part of the record, where parameters are
estimated) and ``held`` (the rest, where they are judged).  The cost of a model on a
segment is the whitened frequency-domain chi^2 of :mod:`.spectra`::

    chi2 = sum_k |L_k^-1 R_k|^2 * 2,   R_k = DFT(window * (y - y_hat - nuisance))

Nuisance terms -- a constant offset per channel and the initial state (the model is started
from the measured state; the small correction is estimated) -- enter linearly and are
projected out (variable projection); on ``held`` the offsets keep the values fitted on
``fit`` and the state at the start of ``held`` is the segment's own nuisance (free responses
projected out), so the held-out part judges the dynamics and not an initial-state estimate.
Parameters are estimated by Levenberg-Marquardt / trust-region least squares on the
whitened residual (scipy.optimize.least_squares), their covariance is (J^T J)^-1 scaled by
max(1, chi2/dof).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np
from scipy import optimize

from . import model as M
from . import signals
from .effects import Context
from .recording import DOF_CHANNELS, Recording
from .spectra import NoiseLevels, NoiseModel, Whitener, estimate_levels

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from .effects import Effect

#: share of the record used for fitting; the rest is held out for judging
FIT_SHARE = 0.6
TAPER_S = 0.25       # s, half-cosine ramps of the segment window

#: synthetic probe-noise draws for the errors-in-variables bias of a term
NOISE_DRAWS = 2

#: perturbation sizes for the initial-state sensitivities (dh, dh', dphi, dphi')
_X0_STEPS = (1e-5, 1e-4, 1e-4, 1e-3)


@dataclass
class Segment:
    name: str
    k0: int
    k1: int
    window: np.ndarray
    # the fields below are set by Problem._prepare before any use
    whitener: Whitener = None    # type: ignore[assignment]
    Q: np.ndarray = None         # type: ignore[assignment]  # orthonormal whitened nuisance basis
    R: np.ndarray = None         # type: ignore[assignment]  # N_w = Q R
    state_series: list = None    # type: ignore[assignment]  # free responses from the state at the segment start
    Qs: np.ndarray | None = None
    Rs: np.ndarray | None = None


@dataclass
class Evaluation:
    """Cost of one model on one segment."""

    chi2: float
    dof: int
    z: np.ndarray                    # whitened (projected on 'fit') residual vector
    beta: np.ndarray                 # nuisance coefficients
    pred: dict                       # full-length channel predictions (nuisance included)
    resid: dict                      # segment residual series per channel

    @property
    def reduced(self) -> float:
        return self.chi2 / max(self.dof, 1)


@dataclass
class FitResult:
    effects: tuple                   # Effect instances
    values: np.ndarray               # concatenated parameter values (value units)
    cov: np.ndarray
    spec: M.ModelSpec
    fit: Evaluation
    held: Evaluation
    n_params: int
    success: bool = True
    message: str = ""
    s_w: float = 0.0                 # turbulence PSD used in the covariance (rad^2/Hz)

    def params_of(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        o = sum(len(e.params) for e in self.effects[:i])
        n = len(self.effects[i].params)
        return self.values[o:o + n], self.cov[o:o + n, o:o + n]


class Problem:
    """A recording set up for output-error fitting against a nominal model."""

    def __init__(self, rec: Recording, spec: M.ModelSpec, fit_share: float = FIT_SHARE,
                 levels: NoiseLevels | None = None, probe_shift: float = 0.0):
        self.rec = rec
        self.spec0 = spec
        self.dof_mode = spec.dof_mode
        self.channels = tuple(c for c in DOF_CHANNELS[self.dof_mode] if c in rec.channels)
        rec.require([c for c in DOF_CHANNELS[self.dof_mode] if c.startswith("rvdt")])
        self.dt = rec.dt
        self.n = rec.n
        self.probe_shift = probe_shift
        self.drive = M.make_drive(rec, spec, probe_shift=probe_shift)
        self.u0 = float(self.drive.u[0])
        self.levels = levels or estimate_levels(rec, spec, self.channels)
        self.lin = M.linearisation(spec, float(np.median(self.drive.u)))
        self.noise = NoiseModel(spec, self.lin, self.channels, self.levels, self.dt)
        self.y = {c: rec.channels[c] for c in self.channels}
        ramp = max(8, int(round(TAPER_S / self.dt)))
        ks = int(round(fit_share * self.n))
        self.segments: dict[str, Segment] = {}
        for name, k0, k1 in (("fit", 0, ks), ("held", ks, self.n), ("all", 0, self.n)):
            self.segments[name] = Segment(name, k0, k1, signals.tukey(k1 - k0, ramp))
        self.x0 = M.initial_state(spec, self.u0)
        self.fit_share = fit_share
        self._nuisance_series = self._nuisance()
        self.s_w = 0.0
        self._prepare(0.0)
        self.context = self._context()
        self._noise_drives: list[M.Drive] | None = None
        self._noise_cache: dict[int, tuple[M.ModelSpec, dict[str, float]]] = {}

    # -- set-up --------------------------------------------------------------------------------
    def _nuisance(self) -> list[dict]:
        """Nuisance regressors as full-length series per channel: offsets, initial state."""
        cols = []
        for c in self.channels:
            cols.append({d: (np.ones(self.n) if d == c else np.zeros(self.n)) for d in self.channels})
        base = M.predict(self.spec0, self.drive, self.x0, self.channels)
        active = {"plunge_only": (0, 1), "pitch_only": (2, 3), "coupled": (0, 1, 2, 3)}[self.dof_mode]
        for j in active:
            dx = np.zeros(4)
            dx[j] = _X0_STEPS[j]
            x0 = M.initial_state(self.spec0, self.u0, dx)
            p = M.predict(self.spec0, self.drive, x0, self.channels)
            cols.append({c: (p[c] - base[c]) / _X0_STEPS[j] for c in self.channels})
        return cols

    def _prepare(self, s_w: float) -> None:
        self.s_w = s_w
        for seg in self.segments.values():
            n = seg.k1 - seg.k0
            seg.whitener = self.noise.whitener(n, seg.window, s_w)
            Nw = np.stack([seg.whitener({c: col[c][seg.k0:seg.k1] for c in self.channels})
                           for col in self._nuisance_series], axis=1)
            seg.Q, seg.R = np.linalg.qr(Nw)
            # the state at the start of a judged segment is a nuisance of that segment: the
            # free responses from it (the initial-state columns, shifted) are projected out
            # there, so the held-out part judges the dynamics, not the fit part's estimate of
            # the initial state (with a 12 s plunge decay that estimate reaches far)
            C = len(self.channels)
            shifted = []
            for col in self._nuisance_series[C:]:
                shifted.append({c: np.concatenate((np.zeros(seg.k0), col[c][:self.n - seg.k0]))
                                for c in self.channels})
            seg.state_series = shifted
            if shifted:
                Sw = np.stack([seg.whitener({c: col[c][seg.k0:seg.k1] for c in self.channels})
                               for col in shifted], axis=1)
                seg.Qs, seg.Rs = np.linalg.qr(Sw)
            else:
                seg.Qs, seg.Rs = None, None

    def set_turbulence(self, s_w: float) -> None:
        """Use an unmeasured-gust PSD (rad^2/Hz) in the residual covariance from now on."""
        if s_w != self.s_w:
            self._prepare(s_w)

    def _context(self) -> Context:
        x_eq = self.lin.x_eq
        ctx = Context()
        if "rvdt_pitch" in self.channels:
            phi = self.y["rvdt_pitch"]
            ctx.phi_amp = float(np.max(np.abs(signals.lowpass_zero_phase(phi, self.dt, 30.0) - x_eq[2])))
            ctx.phi_rate_rms = float(np.std(signals.derivative(signals.lowpass_zero_phase(phi, self.dt, 30.0), self.dt)))
        if "rvdt_plunge" in self.channels:
            h = self.y["rvdt_plunge"]
            ctx.h_amp = float(np.max(np.abs(signals.lowpass_zero_phase(h, self.dt, 30.0) - x_eq[0])))
            ctx.h_rate_rms = float(np.std(signals.derivative(signals.lowpass_zero_phase(h, self.dt, 30.0), self.dt)))
        return ctx

    # -- evaluation ------------------------------------------------------------------------------
    def predict(self, spec: M.ModelSpec, upto: int | None = None) -> dict:
        if upto is not None and upto < self.n:
            d = self.drive
            sub = M.Drive(d.dt, d.alpha_g[:upto], d.alpha_g_dot[:upto], d.u[:upto], d.z1[:upto], d.f_gust)
            return M.predict(spec, sub, self.x0, self.channels)
        return M.predict(spec, self.drive, self.x0, self.channels)

    def evaluate(self, spec: M.ModelSpec, segment: str = "fit", beta: np.ndarray | None = None,
                 pred: dict | None = None) -> Evaluation:
        """Cost of ``spec`` on a segment.  Nuisance is projected out unless ``beta`` is given."""
        seg = self.segments[segment]
        if pred is None:
            pred = self.predict(spec, upto=seg.k1)
        raw = {c: self.y[c][seg.k0:seg.k1] - pred[c][seg.k0:seg.k1] for c in self.channels}
        z = seg.whitener(raw)
        if beta is None:
            qz = seg.Q.T @ z
            beta = np.linalg.solve(seg.R, qz)
            z = z - seg.Q @ qz
            dof = seg.whitener.dof - seg.Q.shape[1]
        else:
            # offsets frozen from the fit part; the initial state is replaced by the state at
            # the segment's start, projected out on the segment
            C = len(self.channels)
            off = {c: sum(b * col[c][seg.k0:seg.k1] for b, col in zip(beta[:C], self._nuisance_series[:C]))
                   for c in self.channels}
            z = z - seg.whitener(off)
            raw = {c: raw[c] - off[c] for c in self.channels}
            dof = seg.whitener.dof
            gamma = np.zeros(0)
            if seg.Qs is not None:
                assert seg.Rs is not None    # set together with Qs
                qz = seg.Qs.T @ z
                gamma = np.linalg.solve(seg.Rs, qz)
                z = z - seg.Qs @ qz
                dof -= seg.Qs.shape[1]
            resid = {c: raw[c] - sum(g * col[c][seg.k0:seg.k1] for g, col in zip(gamma, seg.state_series))
                     for c in self.channels}
            full = {c: pred[c] + sum(b * col[c][:len(pred[c])] for b, col in zip(beta[:C], self._nuisance_series[:C]))
                    + sum(g * col[c][:len(pred[c])] for g, col in zip(gamma, seg.state_series)) * 0.0
                    for c in self.channels}
            return Evaluation(float(z @ z), dof, z, beta, full, resid)
        resid = {c: raw[c] - sum(b * col[c][seg.k0:seg.k1] for b, col in zip(beta, self._nuisance_series))
                 for c in self.channels}
        full = {c: pred[c] + sum(b * col[c][:len(pred[c])] for b, col in zip(beta, self._nuisance_series))
                for c in self.channels}
        return Evaluation(float(z @ z), dof, z, beta, full, resid)

    def evaluate_pair(self, spec: M.ModelSpec) -> tuple[Evaluation, Evaluation]:
        """(fit, held) evaluations; held-out uses the nuisance fitted on the fit segment."""
        pred = self.predict(spec)
        ef = self.evaluate(spec, "fit", pred=pred)
        eh = self.evaluate(spec, "held", beta=ef.beta, pred=pred)
        return ef, eh

    def nrmse(self, ev: Evaluation, segment: str) -> dict:
        """Per channel rms(residual) / rms(measured - mean) on a segment."""
        seg = self.segments[segment]
        out = {}
        for c in self.channels:
            y = self.y[c][seg.k0:seg.k1]
            out[c] = float(np.sqrt(np.mean(ev.resid[c] ** 2)) / max(np.std(y), 1e-300))
        return out

    def noise_nrmse(self, segment: str) -> dict:
        """The NRMSE a perfect model would reach: noise std / signal std, per channel."""
        seg = self.segments[segment]
        return {c: self.levels.sigma[c] / max(float(np.std(self.y[c][seg.k0:seg.k1])), 1e-300)
                for c in self.channels}

    # -- fitting ------------------------------------------------------------------------------------
    def build(self, effects: Iterable[Effect], values: NDArray[np.float64],
              base: M.ModelSpec | None = None) -> M.ModelSpec:
        spec = base or self.spec0
        o = 0
        for e in effects:
            k = len(e.params)
            spec = e.apply(spec, np.asarray(values[o:o + k], dtype=float))
            o += k
        return spec

    def fit(self, effects: Iterable[Effect], starts: Sequence[np.ndarray] | None = None,
            base: M.ModelSpec | None = None, max_nfev: int = 60) -> FitResult:
        """Least-squares estimate of the parameters of ``effects`` (jointly) on ``fit``."""
        effects = tuple(effects)
        params = [p for e in effects for p in e.params]
        scale = np.array([p.scale for p in params])
        lo = np.array([p.lower for p in params]) / scale
        hi = np.array([p.upper for p in params]) / scale
        def fun(xi: NDArray[np.float64]) -> NDArray[np.float64]:
            spec = self.build(effects, xi * scale, base)
            return self.evaluate(spec, "fit").z

        if starts is None:
            starts = _start_grid(effects, self.context)
        best, best_cost = None, math.inf
        for s in starts:
            xi = np.clip(np.asarray(s, dtype=float) / scale, lo, hi)
            try:
                c = float(np.sum(fun(xi) ** 2))
            except (FloatingPointError, ValueError, np.linalg.LinAlgError):
                continue
            if math.isfinite(c) and c < best_cost:
                best, best_cost = xi, c
        if best is None:
            best = np.clip(np.zeros(len(params)), lo, hi)
        bounded = bool(np.any(np.isfinite(lo)) or np.any(np.isfinite(hi)))
        x_init = np.clip(best, np.where(np.isfinite(lo), lo + 1e-9, lo), np.where(np.isfinite(hi), hi - 1e-9, hi))
        try:
            sol = optimize.least_squares(fun, x_init, method="trf" if bounded else "lm",
                                         bounds=(lo, hi) if bounded else (-np.inf, np.inf),
                                         diff_step=1e-3, x_scale=1.0, max_nfev=max_nfev * (len(params) + 1))
            xi, J, ok, msg = sol.x, sol.jac, bool(sol.success), str(sol.message)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError) as exc:
            xi, J, ok, msg = best, None, False, str(exc)
        values = xi * scale
        spec = self.build(effects, values, base)
        ef, eh = self.evaluate_pair(spec)
        cov = _covariance(J, ef, scale)
        return FitResult(effects, values, cov, spec, ef, eh, len(params), ok, msg, self.s_w)

    # -- the errors-in-variables bias of a term ------------------------------------------------
    def _synthetic_noise_drives(self, draws: int = NOISE_DRAWS) -> list[M.Drive]:
        """Gust drives with an extra synthetic probe noise of the recording's level, passed
        through the same gust reconstruction (zero-phase low-pass, lag inversion)."""
        from ..model.noise import rng_for

        out = []
        lv = self.levels
        for i in range(draws):
            w = lv.sigma_alpha * rng_for(i, "mismatch.synthetic_probe_noise").standard_normal(self.n)
            y = signals.lowpass_zero_phase(w, self.dt, lv.cutoff)
            a = y + lv.probe_lag * signals.derivative(y, self.dt)
            d = self.drive
            out.append(M.Drive(d.dt, d.alpha_g + a, d.alpha_g_dot + signals.derivative(a, self.dt), d.u, d.z1, d.f_gust))
        return out

    def noise_propagation(self, spec: M.ModelSpec) -> dict:
        """Whitened size (chi^2 units, per segment) of the probe noise a model passes to its
        outputs, averaged over synthetic noise draws.  The residual of every model holds the
        probe noise seen through that model; a term that makes the model respond less to its
        gust input (more damping, less gain) lowers that part of chi^2 without explaining
        anything -- the difference to the nominal model is this bias (measured below 0.3 in
        chi^2 for the suite's terms, against drops of hundreds; see rank.py)."""
        if self._noise_drives is None:
            self._noise_drives = self._synthetic_noise_drives()
        key = id(spec)
        if key in self._noise_cache:
            return self._noise_cache[key][1]
        base = M.predict(spec, self.drive, self.x0, self.channels)
        acc = {name: 0.0 for name in ("fit", "held")}
        for drv in self._noise_drives:
            p = M.predict(spec, drv, self.x0, self.channels)
            for name in acc:
                seg = self.segments[name]
                z = seg.whitener({c: (p[c] - base[c])[seg.k0:seg.k1] for c in self.channels})
                qz = seg.Q.T @ z if name == "fit" else 0.0
                acc[name] += float(z @ z - (qz @ qz if name == "fit" else 0.0))  # type: ignore[operator]
        out = {k: v / len(self._noise_drives) for k, v in acc.items()}
        self._noise_cache[key] = (spec, out)
        return out

    def nominal(self, base: M.ModelSpec | None = None) -> FitResult:
        spec = base or self.spec0
        ef, eh = self.evaluate_pair(spec)
        return FitResult((), np.zeros(0), np.zeros((0, 0)), spec, ef, eh, 0, True, "nominal", self.s_w)


def _covariance(J: NDArray[np.float64], ev: Evaluation, scale: np.ndarray) -> np.ndarray:
    if J is None or J.size == 0:
        return np.full((len(scale), len(scale)), np.nan)
    JtJ = J.T @ J
    try:
        c = np.linalg.pinv(JtJ)
    except np.linalg.LinAlgError:
        return np.full((len(scale), len(scale)), np.nan)
    c *= max(1.0, ev.reduced)
    return c * np.outer(scale, scale)


def _start_grid(effects: Iterable[Effect], ctx: Context) -> list:
    """Cartesian product of each effect's starting values (one effect: its own list)."""
    grids = []
    for e in effects:
        s = e.starts(ctx) if e.starts is not None else [np.zeros(len(e.params))]
        grids.append(s)
    out = [np.zeros(0)]
    for g in grids:
        out = [np.concatenate([a, np.asarray(b, dtype=float)]) for a in out for b in g]
    return out


# -- step 4: the chosen terms with a re-fit of the nominal parameters where fair -------------------

#: a nominal re-fit is "fair" only while its parameters stay this distinguishable from the terms
MAX_CORRELATION = 0.95


@dataclass
class FinalModel:
    result: FitResult                # the model reported (terms, with the nominal re-fit if fair)
    terms_only: FitResult            # the terms alone on the nominal parameters
    refit: FitResult | None          # terms + nominal re-fit (whether adopted or not)
    refit_effects: tuple             # the nominal re-fit terms tried
    fair: bool
    note: str


def nominal_refit_terms(problem: Problem, effects: Iterable[Effect]) -> tuple:
    """Stiffness and damping of the equations the model moves, unless already chosen."""
    from . import effects as E

    chosen = {e.key for e in effects}
    eqs = {"plunge_only": ("plunge",), "pitch_only": ("pitch",), "coupled": ("plunge", "pitch")}[problem.dof_mode]
    out = []
    for eq in eqs:
        for name in ("stiffness_error", "damping_error"):
            key = f"{name}@{eq}"
            if key not in chosen:
                out.append(E.by_key(key))
    return tuple(out)


def final_fit(problem: Problem, effects: Sequence[Effect], values: NDArray[np.float64]) -> FinalModel:
    """Joint estimate of the chosen terms, then with the nominal stiffness and damping
    re-fitted too; the re-fit is adopted when the data ask for it (its chi^2 gain on the fit
    part exceeds the BIC penalty k ln N of the re-fitted parameters), it is well conditioned
    (no correlation above :data:`MAX_CORRELATION` with a term) and it does not worsen the
    held-out fit.  When only the first condition fails, the terms' values are those fitted on
    the nominal parameters and their covariance is the joint fit's block."""
    effects = tuple(e for e in effects if not e.stochastic)
    if not effects:
        nom = problem.nominal()
        return FinalModel(nom, nom, None, (), False, "no deterministic term")
    terms = problem.fit(effects, starts=[np.asarray(values, dtype=float)])
    extra = nominal_refit_terms(problem, effects)
    if not extra:
        return FinalModel(terms, terms, None, (), False, "nothing to re-fit")
    start = np.concatenate([terms.values, np.zeros(sum(len(e.params) for e in extra))])
    joint = problem.fit(effects + extra, starts=[start])
    k = len(terms.values)
    cov = joint.cov
    sd = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
    corr = cov / np.outer(sd, sd)
    cross = np.abs(corr[:k, k:]) if cov.size else np.zeros((0, 0))
    worst = float(np.nanmax(cross)) if cross.size else 0.0
    conditioned = bool(np.isfinite(worst) and worst < MAX_CORRELATION)
    gain = terms.fit.chi2 - joint.fit.chi2
    penalty = (len(joint.values) - k) * math.log(problem.segments["fit"].whitener.dof)
    fair = bool(conditioned and joint.success and gain > penalty
                and joint.held.chi2 <= terms.held.chi2 + 2 * len(extra))
    if fair:
        note = (f"nominal {', '.join(e.key for e in extra)} re-fitted jointly "
                f"(chi2 gain {gain:.0f} > BIC penalty {penalty:.0f}; largest correlation with a term {worst:.2f})")
        return FinalModel(joint, terms, joint, extra, True, note)
    if conditioned and joint.success and gain <= penalty:
        # the nominal values stand, but they are not exact: the terms' uncertainty is the
        # joint fit's, which includes what the nominal stiffness and damping leave open
        reported = replace(terms, cov=joint.cov[:k, :k].copy())
        return FinalModel(reported, terms, joint, extra, False,
                          f"nominal parameters kept: the data do not ask for a re-fit of "
                          f"{', '.join(e.key for e in extra)} (chi2 gain {gain:.0f} below the BIC penalty "
                          f"{penalty:.0f}); the standard errors are the joint fit's, so they include the "
                          f"nominal parameters' uncertainty")
    why = (f"correlation {worst:.2f} with a term" if not conditioned else "held-out fit not better")
    return FinalModel(terms, terms, joint, extra, False,
                      f"nominal parameters kept: a joint re-fit of {', '.join(e.key for e in extra)} is not "
                      f"fair here ({why})")

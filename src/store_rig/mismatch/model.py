"""The model the tool compares with a recording: plant + sensor chain + gust at the model.

A :class:`ModelSpec` is the nominal configuration (or the nominal one with candidate terms
added by :mod:`.effects`): the plant parameters (:class:`~store_rig.model.params.RigParams`, so
every equation is the one of :mod:`store_rig.model.plant`), the sensor conditioning of each
channel (gain, analog low-pass, lag, delay; noise is not modelled here) and the part of the
gust at the model that the probe does not see.

:func:`predict` integrates the plant with the measured gust (:class:`Drive`) and passes the
true quantities through the sensor model, returning noise-free channel predictions.
:func:`linearisation` and :func:`gust_transfer` give the small-perturbation transfer
functions used by the noise model and the locator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np
from scipy import interpolate, signal

from ..model import params as P
from ..model.airspeed import AirspeedSchedule
from ..model.params import RigParams, rig_params
from ..model.plant import N_STATE, X_H, X_HD, X_PD, X_PHI, derivs, simulate, static_equilibrium
from ..model.sensors import CHANNELS
from . import signals
from .recording import PROBE, Recording

if TYPE_CHECKING:
    from numpy.typing import NDArray

#: true quantity of each response channel -> column of plant.OUTPUT_FIELDS
_QUANTITY_COL = {"h": 0, "h_ddot": 2, "phi": 3, "phi_ddot": 5}


@dataclass(frozen=True)
class SensorModel:
    """Conditioning of one channel: y = gain * F(x(t - delay)) (+ offset, a fit nuisance)."""

    gain: float = 1.0
    lowpass_hz: float = 0.0
    lowpass_order: int = 4
    lag: float = 0.0
    delay: float = 0.0      # s, may be fractional of a sample

    @classmethod
    def from_cfg(cls, c: dict) -> "SensorModel":
        return cls(gain=c["gain"], lowpass_hz=c["lowpass_hz"], lowpass_order=c["lowpass_order"],
                   lag=c["lag"], delay=c["delay"])


@dataclass(frozen=True)
class ModelSpec:
    """Everything the tool simulates.

    Attributes
    ----------
    rp : RigParams
        Plant parameters (stop centre at the nominal equilibrium).
    sensors : dict
        ``{channel: SensorModel}``.
    substeps : int
        RK4 steps per sample.
    gust_h2 : complex
        Unmeasured 2-omega gust at the model relative to the measured fundamental:
        alpha_model = alpha_measured + Im(gust_h2 * A e^{2 i psi}), A e^{i psi} the analytic
        fundamental of the measured gust.
    cfg : dict
        The validated nominal configuration (not changed by candidate terms).
    release : Release or None
        Set when the recording starts from a release (a held deflection let go): every model
        then starts from the measured displacement instead of its equilibrium.
    """

    rp: RigParams
    sensors: dict
    substeps: int
    cfg: dict
    gust_h2: complex = 0.0
    notes: tuple = field(default_factory=tuple)
    release: "Release | None" = None

    def with_(self, **kw) -> "ModelSpec":
        return replace(self, **kw)

    def with_sensor(self, channel: str, **kw) -> "ModelSpec":
        s = dict(self.sensors)
        s[channel] = replace(s[channel], **kw)
        return replace(self, sensors=s)

    @property
    def dof_mode(self) -> str:
        return self.rp.dof_mode


def nominal_spec(cfg: dict) -> ModelSpec:
    """The nominal model of a validated run configuration (what ``--model`` names)."""
    rp = rig_params(cfg)
    x_eq = static_equilibrium(rp, cfg["run"]["airspeed"])
    rp = rp.with_(phi_stop_center=float(x_eq[X_PHI]))
    sens = {n: SensorModel.from_cfg(cfg["sensors"][n]) for n in CHANNELS}
    return ModelSpec(rp=rp, sensors=sens, substeps=cfg["plant"]["substeps"], cfg=cfg)


#: mechanical states [h, h', phi, phi'] in the plant's state vector
_MECH = (X_H, X_HD, X_PHI, X_PD)
#: a measured start farther than this from the nominal equilibrium (m, rad) is a release, far
#: beyond the range where the initial-state nuisance (steps of 1e-5 m, 1e-4 rad, linear
#: sensitivities) describes a start correction
RELEASE_MIN = (1.0e-3, math.radians(1.0))
#: s at the record's start over which the released displacement is fitted
_RELEASE_FIT = 0.05


@dataclass(frozen=True)
class Release:
    """A run that starts from a held deflection: the measured mechanical state at sample 0
    (m, m/s, rad, rad/s) and the nominal model's equilibrium of the same states."""

    start: tuple
    nominal_eq: tuple


def measured_release(rec: Recording, spec: ModelSpec, u0: float) -> "Release | None":
    """The recording's start as a :class:`Release` when its displacement departs from the
    nominal equilibrium by more than :data:`RELEASE_MIN` (a run let go from a held
    deflection, e.g. to reach a limit cycle in seconds instead of minutes), else None (the
    start is the equilibrium, corrected by the initial-state nuisance).  A release is from
    rest: the displacement at t = 0 is x0 of the fit x0 + c2 t^2 + c3 t^3 (zero initial rate)
    to the first :data:`_RELEASE_FIT` s; the rates start at zero (the nuisance corrects both)."""
    x_eq = static_equilibrium(spec.rp, u0)
    start = [float(x_eq[i]) for i in _MECH]
    k = max(8, int(round(_RELEASE_FIT / rec.dt)))
    t = np.arange(k) * rec.dt
    basis = np.stack([np.ones(k), t ** 2, t ** 3], axis=1)
    far = False
    for j, ch in ((0, "rvdt_plunge"), (2, "rvdt_pitch")):
        locked = spec.dof_mode == ("pitch_only" if j == 0 else "plunge_only")
        if ch not in rec.channels or locked:
            continue
        y = rec.channels[ch][:k] / spec.sensors[ch].gain
        start[j], start[j + 1] = float(np.linalg.lstsq(basis, y, rcond=None)[0][0]), 0.0
        far |= abs(start[j] - x_eq[_MECH[j]]) > RELEASE_MIN[j // 2]
    if not far:
        return None
    return Release(tuple(start), tuple(float(x_eq[i]) for i in _MECH))


@dataclass
class Drive:
    """Inputs of a simulation, from the recording: gust (measured), airspeed (the recording's
    when it varies, else the model's conditions), the analytic fundamental of the gust, sample period."""

    dt: float
    alpha_g: np.ndarray
    alpha_g_dot: np.ndarray
    u: np.ndarray
    z1: np.ndarray           # analytic signal of the gust fundamental
    f_gust: float            # Hz, gust fundamental

    @property
    def n(self) -> int:
        return len(self.alpha_g)


def airspeed_series(cfg: dict, n: int, dt: float) -> np.ndarray:
    """Airspeed u (m/s) per sample from the configuration's initial value and schedule."""
    return AirspeedSchedule(cfg["run"]["airspeed"], dt, cfg["run"]["airspeed_schedule"]).block(n)


def make_drive(rec: Recording, spec: ModelSpec, cutoff: float = signals.GUST_CUTOFF,
               probe_shift: float = 0.0) -> Drive:
    """The measured gust (probe inverted through the nominal probe model) and airspeed: the
    airspeed the recording carries when it changes during the run (the conditions topic's
    steps and ramps, :attr:`.recording.Recording.airspeed`), else the model's conditions.

    ``probe_shift`` (s) moves the probe record later in time (an alignment correction)."""
    rec.require([PROBE])
    u = rec.airspeed if rec.airspeed is not None else airspeed_series(spec.cfg, rec.n, rec.dt)
    pm = spec.sensors[PROBE]
    dp = rec.channels[PROBE] / pm.gain
    if pm.delay > 0 or probe_shift:
        dp = shift(dp, probe_shift - pm.delay, rec.dt)
    ag, agd = signals.gust_from_probe(dp, rec.dt, u, spec.rp.probe_gain, spec.rp.rho, pm.lag, cutoff)
    f0 = signals.dominant_frequency(ag, rec.dt, 0.3, 40.0)
    if not math.isfinite(f0) or f0 <= 0:
        f0 = spec.cfg["gust"]["frequency"]
    z1 = signals.fundamental_analytic(ag, rec.dt, f0)
    return Drive(rec.dt, ag, agd, u, z1, f0)


def shift(x: np.ndarray, delay: float, dt: float) -> np.ndarray:
    """x(t - delay) by cubic interpolation (delay in s, any sign); ends held."""
    if delay == 0.0:
        return np.asarray(x, dtype=float)
    n = len(x)
    k = np.arange(n)
    s = delay / dt
    spl = interpolate.CubicSpline(k, x, bc_type="natural", extrapolate=False)
    y = spl(np.clip(k - s, 0, n - 1))
    return y


def gust_at_model(spec: ModelSpec, drive: Drive) -> tuple[np.ndarray, np.ndarray]:
    """alpha_G and its rate at the model: measured + the unmeasured 2-omega part."""
    if spec.gust_h2 == 0:
        return drive.alpha_g, drive.alpha_g_dot
    z = 1j * drive.z1            # A e^{i psi}: the fundamental is Im(z) = A sin(psi)
    a = np.abs(z)
    z2 = np.where(a > 1e-12, z * z / np.maximum(a, 1e-12), 0.0)
    extra = np.imag(spec.gust_h2 * z2)
    return drive.alpha_g + extra, drive.alpha_g_dot + signals.derivative(extra, drive.dt)


def initial_state(spec: ModelSpec, u0: float, dx0: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
    """Static equilibrium of the model at u0 plus a perturbation [dh, dh', dphi, dphi']."""
    x = static_equilibrium(spec.rp, u0)
    if dx0 is not None:
        if spec.rp.dof_mode != "pitch_only":
            x[X_H] += dx0[0]
            x[X_HD] += dx0[1]
        if spec.rp.dof_mode != "plunge_only":
            x[X_PHI] += dx0[2]
            x[X_PD] += dx0[3]
    if spec.rp.dof_mode == "plunge_only":     # locked DOF stays at its equilibrium
        x[X_PD] = 0.0
    if spec.rp.dof_mode == "pitch_only":
        x[X_HD] = 0.0
    return x


def sensor_output(sm: SensorModel, x: np.ndarray, dt: float) -> np.ndarray:
    """Noise-free sensor model applied to the true quantity ``x`` (as store_rig.model.sensors does,
    with a fractional delay and without noise, quantisation or offset)."""
    y = shift(x, sm.delay, dt) if sm.delay else np.asarray(x, dtype=float)
    fs = 1.0 / dt
    if sm.lowpass_hz > 0:
        sos = signal.butter(sm.lowpass_order, sm.lowpass_hz, fs=fs, output="sos")
        y, _ = signal.sosfilt(sos, y, zi=signal.sosfilt_zi(sos) * y[0])
    if sm.lag > 0:
        b, a = signal.bilinear([1.0], [sm.lag, 1.0], fs=fs)
        y, _ = signal.lfilter(b, a, y, zi=signal.lfilter_zi(b, a) * y[0])
    return sm.gain * y


def simulate_states(spec: ModelSpec, drive: Drive, x0: np.ndarray) -> np.ndarray:
    """Plant output rows (:data:`store_rig.model.plant.OUTPUT_FIELDS`) for the whole drive.

    After a release (``spec.release``) the model starts from the measured displacement plus
    the nuisance correction ``x0 - nominal equilibrium``, its aerodynamic states at its own
    equilibrium (as the rig's run starts: :func:`store_rig.model.pipeline.initial_state`; a model
    without a static equilibrium keeps the nominal one's)."""
    ag, agd = gust_at_model(spec, drive)
    if spec.release is not None:
        try:
            x = static_equilibrium(spec.rp, float(drive.u[0]))
        except RuntimeError:        # a candidate without an equilibrium: the nominal's aero states
            x = np.array(x0, dtype=float)
        for i, s0, e0 in zip(_MECH, spec.release.start, spec.release.nominal_eq):
            x[i] = s0 + (x0[i] - e0)
        x0 = x
    return simulate(spec.rp, ag, agd, drive.u, drive.dt, spec.substeps, x0)


def predict(spec: ModelSpec, drive: Drive, x0: np.ndarray, channels: Iterable[str]) -> dict:
    """Noise-free predictions ``{channel: samples}`` of the response channels."""
    rows = simulate_states(spec, drive, x0)
    return predict_from_rows(spec, rows, drive.dt, channels)


def predict_from_rows(spec: ModelSpec, rows: np.ndarray, dt: float, channels: Iterable[str]) -> dict:
    out = {}
    for c in channels:
        qty = CHANNELS[c][0]
        out[c] = sensor_output(spec.sensors[c], rows[:, _QUANTITY_COL[qty]], dt)
    return out


# -- small-perturbation transfer functions ---------------------------------------------------

@dataclass
class Linear:
    """x' = A x + B_ag alpha_G + B_agd alpha_G' + B_F [F_h, M_phi] about the equilibrium."""

    A: np.ndarray
    B_ag: np.ndarray
    B_agd: np.ndarray
    B_F: np.ndarray          # (N_STATE, 2): unit plunge force (N), unit pitch moment (N m)
    x_eq: np.ndarray
    u: float


def linearisation(spec: ModelSpec, u: float) -> Linear:
    """Central-difference linearisation of :func:`store_rig.model.plant.derivs` at the equilibrium.

    The generalized-force columns are found by switching on a saturated Coulomb term of the
    plant (a constant force of known size in Eq. 1 or moment in Eq. 2), so no equation is
    written twice.
    """
    rp = spec.rp
    x_eq = static_equilibrium(rp, u)
    p = rp.vector()
    aux = np.empty(6)

    def f(x: NDArray[np.float64], ag: float, agd: float, pv: NDArray[np.float64] = p) -> NDArray[np.float64]:
        out = np.empty(N_STATE)
        derivs(x, ag, agd, u, pv, out, aux)
        return out

    A = np.zeros((N_STATE, N_STATE))
    for k in range(N_STATE):
        e = 1e-7 * max(1.0, abs(x_eq[k]))
        xp, xm = x_eq.copy(), x_eq.copy()
        xp[k] += e
        xm[k] -= e
        A[:, k] = (f(xp, 0.0, 0.0) - f(xm, 0.0, 0.0)) / (2 * e)
    e = 1e-7
    B_ag = (f(x_eq, e, 0.0) - f(x_eq, -e, 0.0)) / (2 * e)
    B_agd = (f(x_eq, 0.0, e) - f(x_eq, 0.0, -e)) / (2 * e)
    B_F = np.zeros((N_STATE, 2))
    for j, (i_fric, i_vel) in enumerate(((P.P_FRIC_H, X_HD), (P.P_FRIC_PHI, X_PD))):
        size = 1e-6
        pv = p.copy()
        pv[P.P_FRIC_H] = 0.0
        pv[P.P_FRIC_PHI] = 0.0
        pv[P.P_FRIC_V] = 1e-30
        xs = x_eq.copy()
        xs[i_vel] = -1e-15       # tanh(-1e15) = -1: a force +size
        base = f(xs, 0.0, 0.0, pv)
        pv[i_fric] = size
        B_F[:, j] = (f(xs, 0.0, 0.0, pv) - base) / size
    return Linear(A, B_ag, B_agd, B_F, x_eq, u)


def _sensor_response(sm: SensorModel, f: np.ndarray, dt: float) -> np.ndarray:
    h = np.full(f.shape, sm.gain, dtype=complex)
    fs = 1.0 / dt
    if sm.lowpass_hz > 0:
        sos = signal.butter(sm.lowpass_order, sm.lowpass_hz, fs=fs, output="sos")
        h *= signal.sosfreqz(sos, worN=f, fs=fs)[1]
    if sm.lag > 0:
        b, a = signal.bilinear([1.0], [sm.lag, 1.0], fs=fs)
        h *= signal.freqz(b, a, worN=f, fs=fs)[1]
    if sm.delay:
        h *= np.exp(-2j * math.pi * f * sm.delay)
    return h


def _outputs(lin: Linear, f: np.ndarray, B: np.ndarray, D_extra: np.ndarray | None = None) -> dict:
    """Responses of h, h'', phi, phi'' per unit input with input vector B(f) (n_f, N_STATE)."""
    s = 2j * math.pi * f
    eye = np.eye(N_STATE)
    Ms = s[:, None, None] * eye[None] - lin.A[None]
    Ms[s == 0] += 1e-12 * eye
    X = np.linalg.solve(Ms, B[:, :, None])[:, :, 0]
    Xd = X @ lin.A.T + B
    return {"h": X[:, X_H], "phi": X[:, X_PHI], "h_ddot": Xd[:, X_HD], "phi_ddot": Xd[:, X_PD]}


def gust_transfer(spec: ModelSpec, lin: Linear, f: np.ndarray, dt: float, channels: Iterable[str]) -> dict:
    """G_c(f): channel c per unit gust angle at the model (unit/rad), sensor model included."""
    s = 2j * math.pi * f
    B = lin.B_ag[None, :] + s[:, None] * lin.B_agd[None, :]
    out = _outputs(lin, f, B)
    return {c: out[CHANNELS[c][0]] * _sensor_response(spec.sensors[c], f, dt) for c in channels}


def force_transfer(spec: ModelSpec, lin: Linear, f: np.ndarray, dt: float, channels: Iterable[str], dof: int) -> dict:
    """Channel c per unit generalized force in Eq. (1) (dof 0, N) or Eq. (2) (dof 1, N m)."""
    B = np.repeat(lin.B_F[None, :, dof], len(f), axis=0).astype(complex)
    out = _outputs(lin, f, B)
    return {c: out[CHANNELS[c][0]] * _sensor_response(spec.sensors[c], f, dt) for c in channels}


def modes(lin: Linear) -> list[tuple[float, float]]:
    """Structural/aeroelastic modes of the linearisation: (frequency Hz, damping ratio),
    oscillatory eigenvalues only, sorted by frequency."""
    lam = np.linalg.eigvals(lin.A)
    out = []
    for l in lam:
        if l.imag > 1e-6:
            wn = abs(l)
            out.append((l.imag / (2 * math.pi), -l.real / wn))
    return sorted(out)

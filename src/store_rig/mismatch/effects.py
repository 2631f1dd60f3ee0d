"""The library of candidate physical terms the nominal model may be missing.

Each :class:`Effect` has a library name, the equation it enters (``"pitch"`` = Eq. 2,
``"plunge"`` = Eq. 1, ``"sensor:<channel>"``, ``"gust"``), its parameters with SI units, and
``apply(spec, values) -> spec``: the nominal :class:`~.model.ModelSpec` with the term added.
Every physical term is one the plant already integrates (:mod:`store_rig.model.plant`,
:class:`store_rig.model.params.ExtraPhysics`) or a re-parametrisation of its published
parameters, so the equations exist once.

=========================== ========== =================================================
name                        equation   term (added to the nominal model)
=========================== ========== =================================================
pitch_coulomb_friction      pitch      -M_c tanh(phi'/v0) in Eq. (2) (bearing dry friction)
plunge_coulomb_friction     plunge     -F_c tanh(h'/v0) in Eq. (1)
pitch_freeplay              pitch      K_phi phi -> K_phi (phi -+ delta) outside |phi| <= delta
pitch_cubic_stiffness       pitch      + K3 phi^3 in Eq. (2) (spring non-linearity)
plunge_cubic_stiffness      plunge     + K3 h^3 in Eq. (1)
pitch_quadratic_damping     pitch      + c2 phi' |phi'| in Eq. (2)
amplitude_stops             pitch      stiff contact beyond |phi - phi_bar| > phi_s (seed 003)
stiffness_error             pitch/plunge  K -> K (1 + e), inertia and C unchanged
damping_error               pitch/plunge  C -> C (1 + e)
aero_added_mass             pitch/plunge  apparent-mass coefficient of Eq. (7): s_z -> s_z + ds,
                                       i.e. C_z += ds t_tau alpha' (added mass with its
                                       gust-rate force, seed 001 Eq. 1-3)
aero_lag_state              pitch/plunge  quasi-steady C_z = C_z0(alpha) -> first-order lag
                                       tau C_z' + C_z = C_z0(alpha) (Eq. 8, delta = s = 0)
lift_stall                  plunge     stall of Eq. (10), Delta C_L = k (|alpha| - alpha_s)^2 sign(alpha)
                                       beyond alpha_s (params.StallCurve), k and alpha_s
                                       changed by dk, da (nominal without stall: k = 0); it
                                       drives the Eq. (9) C_L2 lag (w, d, e nominal)
moment_stall                pitch      the same for the moment, Delta C_M
sensor_delay                sensor:<c>  channel c reads x(t - d)
sensor_gain                 sensor:<c>  channel c reads (1 + g) x
gust_harmonic               gust       unmeasured 2-omega gust at the model,
                                       r A sin(2 psi + phi_2) (seed 000 Sec. III.D)
turbulence                  gust       unmeasured broadband gust at the model (turbulent
                                       wake), one-sided PSD S_w over the structural band
=========================== ========== =================================================

v0 is the nominal configuration's ``friction_velocity``; the stop contact stiffness is its
``stop_stiffness``.  ``turbulence`` is stochastic: it changes the residual's covariance
(:mod:`.spectra`), not the deterministic prediction.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from .model import ModelSpec

if TYPE_CHECKING:
    from numpy.typing import NDArray

RESPONSE_CHANNELS = ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch")
PITCH_CHANNELS = ("rvdt_pitch", "accel_pitch")
PLUNGE_CHANNELS = ("rvdt_plunge", "accel_plunge")


@dataclass(frozen=True)
class Param:
    """One parameter of a term: name, SI unit, typical size (the fit works in value/scale)."""

    name: str
    unit: str
    scale: float
    lower: float = -math.inf
    upper: float = math.inf


@dataclass(frozen=True)
class Effect:
    """A candidate term.  ``apply(spec, values)`` returns the model with the term added;
    ``starts(ctx)`` gives starting values (value units) for the fit; ``report(values, cov)``
    turns fitted values into the reported parameters ``{name: (value, stderr, unit)}``."""

    name: str
    equation: str
    params: tuple
    doc: str
    apply: Callable
    starts: Callable | None = None
    report: Callable | None = None
    stochastic: bool = False
    dofs: tuple = ("plunge_only", "pitch_only", "coupled")
    needs: Callable | None = None   # spec -> bool (extra applicability test)

    @property
    def key(self) -> str:
        return f"{self.name}@{self.equation}"

    def applicable(self, spec: ModelSpec) -> bool:
        if spec.dof_mode not in self.dofs:
            return False
        return True if self.needs is None else bool(self.needs(spec))

    def reported(self, values: NDArray[np.float64], cov: NDArray[np.float64]) -> dict:
        if self.report is not None:
            return self.report(np.asarray(values), np.asarray(cov))
        err = np.sqrt(np.clip(np.diag(cov), 0, None)) if np.size(cov) else np.zeros(len(values))
        return {p.name: (float(v), float(e), p.unit) for p, v, e in zip(self.params, values, err)}


@dataclass
class Context:
    """What starting-value rules may look at: measured amplitudes and the nominal model."""

    phi_amp: float = 0.0          # rad, peak |phi - phi_bar| measured
    h_amp: float = 0.0            # m
    phi_rate_rms: float = 0.0     # rad/s
    h_rate_rms: float = 0.0       # m/s
    extra: dict = field(default_factory=dict)


# -- helpers ----------------------------------------------------------------------------------

def _extra(**kw):
    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        vals = {k: (f(v) if callable(f) else float(v[f])) for k, f in kw.items()}
        return spec.with_(rp=spec.rp.with_extra(**vals))
    return apply


def _stiffness(dof: str):
    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        e = float(v[0])
        if e <= -0.9:
            e = -0.9
        rp = spec.rp
        r = math.sqrt(1.0 + e)
        if dof == "pitch":
            rp = rp.with_(f_phi=rp.f_phi * r, zeta_phi=rp.zeta_phi / r)
        else:
            rp = rp.with_(f_h=rp.f_h * r, zeta_h=rp.zeta_h / r)
        return spec.with_(rp=rp)
    return apply


def _damping(dof: str):
    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        e = max(float(v[0]), -0.99)
        rp = spec.rp
        if dof == "pitch":
            rp = rp.with_(zeta_phi=rp.zeta_phi * (1 + e))
        else:
            rp = rp.with_(zeta_h=rp.zeta_h * (1 + e))
        return spec.with_(rp=rp)
    return apply


def _apparent_mass(dof: str):
    """Apparent-mass coefficient of Eq. (7) larger by ds: C_z += ds t_tau alpha'.  With
    alpha' = phi' + h''/u + alpha_G' this is an added mass (1/2) rho S0 l ds on h'' in Eq. (1)
    together with the matching gust-rate force, or for the moment the non-circulatory
    pitch-rate and gust-rate terms (seed 001 Eq. 1-3 "added mass", C1/C3 of Eq. 11)."""
    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        ds = float(v[0])
        rp = spec.rp
        rp = rp.with_(s_L=rp.s_L + ds) if dof == "plunge" else rp.with_(s_M=rp.s_M + ds)
        return spec.with_(rp=rp)
    return apply


def _has_unsteady(spec: ModelSpec) -> bool:
    return spec.rp.aero_model == "unsteady"


TAU_QS = 2.0e-5   # s: below this a lag state is the quasi-steady model


def _aero_lag(spec: ModelSpec, v: NDArray[np.float64]):
    """Quasi-steady model -> ONERA Eq. (8) with delta_z = s_z = 0: t_tau C' + lambda C =
    lambda a alpha, i.e. a first-order lag tau = t_tau / lambda of the static curve, for
    lift and moment alike (one wake lag)."""
    tau = float(v[0])
    if tau <= TAU_QS:
        return spec
    u = float(spec.cfg["run"]["airspeed"])
    lam = spec.rp.l / max(u, 1e-3) / tau
    dt = 1.0 / spec.cfg["run"]["sample_rate"]
    sub = max(spec.substeps, int(math.ceil(2.0 * dt / tau)))   # RK4: |lambda| h <= 2
    rp = spec.rp.with_(aero_model="unsteady", lambda_L=lam, lambda_M=lam, delta_L=0.0,
                       delta_M=0.0, s_L=0.0, s_M=0.0)
    return spec.with_(rp=rp, substeps=sub)


def _sensor(channel: str, what: str):
    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        sm = spec.sensors[channel]
        if what == "gain":
            return spec.with_sensor(channel, gain=sm.gain * (1.0 + float(v[0])))
        return spec.with_sensor(channel, delay=sm.delay + float(v[0]))
    return apply


def _gust_h2(spec: ModelSpec, v: NDArray[np.float64]):
    return spec.with_(gust_h2=complex(float(v[0]), float(v[1])))


def _gust_report(v: NDArray[np.float64], cov: NDArray[np.float64]):
    c = complex(v[0], v[1])
    r = abs(c)
    ph = cmath.phase(c)
    if r > 0:
        jr = np.array([v[0] / r, v[1] / r])
        jp = np.array([-v[1] / r ** 2, v[0] / r ** 2])
    else:
        jr = jp = np.zeros(2)
    er = math.sqrt(max(jr @ cov @ jr, 0.0))
    ep = math.sqrt(max(jp @ cov @ jp, 0.0))
    return {"ratio": (r, er, "1"), "phase": (math.degrees(ph) % 360.0, math.degrees(ep), "deg")}


def _grid(values: Iterable[object]):
    return lambda ctx: [np.atleast_1d(np.asarray(x, dtype=float)) for x in values]


def _stop_starts(ctx: Context):
    a = ctx.phi_amp
    return [np.array([a * f]) for f in (0.7, 0.8, 0.88, 0.94, 0.97, 0.98, 0.985, 0.99, 0.993,
                                        0.996, 0.998, 1.0, 1.003)]


def _stops(spec: ModelSpec, v: NDArray[np.float64]):
    """Stops at phi_bar +- phi_s; the contact (stop_stiffness K_phi) is stiff, so the model
    integrates it with 4 RK4 steps per sample."""
    return spec.with_(rp=spec.rp.with_extra(amplitude_stops=float(v[0])), substeps=max(spec.substeps, 4))


def _freeplay_starts(ctx: Context):
    a = max(ctx.phi_amp, 1e-5)
    return [np.array([a * f]) for f in (1e-3, 3e-3, 1e-2, 3e-2, 0.1)]


def _friction_starts(kind: str):
    def starts(ctx: Context):
        return [np.array([x]) for x in ((1e-5, 3e-5, 1e-4, 3e-4, 1e-3) if kind == "pitch"
                                        else (1e-4, 3e-4, 1e-3, 3e-3, 1e-2))]
    return starts


def _cubic_starts(kind: str):
    def starts(ctx: Context):
        if kind == "pitch":
            a, k = max(ctx.phi_amp, 1e-4), 12.5
        else:
            a, k = max(ctx.h_amp, 1e-6), 1500.0
        base = k / a ** 2          # K3 a^2 = K: 100 % stiffening at the peak
        return [np.array([s * base]) for s in (-1e-2, -1e-3, 1e-3, 1e-2)]
    return starts


def _qd_starts(ctx: Context):
    v = max(ctx.phi_rate_rms, 1e-3)
    return [np.array([x / v]) for x in (1e-5, 1e-4, 1e-3)]


def _has_qs(spec: ModelSpec) -> bool:
    return spec.rp.aero_model == "quasi_steady"


#: rad: stall terms are candidates when the nominal equilibrium angle of attack theta0 + phi_bar
#: comes within this of the nominal alpha_s (a motion of a few degrees then reaches stall); at
#: theta0 = 0 (identification runs, alpha_s >= 5 deg) they are not
STALL_REACH = math.radians(5.0)


def _stall(coef: str):
    """Eq. (10) stall of C_L (``coef`` "L") or C_M ("M") with its slope k_stall (1/rad^2) and
    onset alpha_s (rad) changed by the parameters (zero: the nominal curve; a nominal without
    stall has k_stall = 0): the plant's own :class:`store_rig.model.params.StallCurve`, whose
    Delta C_z also drives the Eq. (9) C_z2 state (w, d, e of the nominal configuration)."""
    field_name = "stall_" + coef

    def apply(spec: ModelSpec, v: NDArray[np.float64]):
        st = getattr(spec.rp, field_name)
        st = replace(st, k_stall=max(st.k_stall + float(v[0]), 0.0), alpha_s=max(st.alpha_s + float(v[1]), 0.0))
        return spec.with_(rp=spec.rp.with_(**{field_name: st}))
    return apply


def _near_stall(coef: str):
    def needs(spec: ModelSpec) -> bool:
        alpha_bar = abs(spec.rp.theta0 + spec.rp.phi_stop_center)
        return spec.rp.aero_model == "unsteady" and \
            alpha_bar >= getattr(spec.rp, "stall_" + coef).alpha_s - STALL_REACH
    return needs


def _stall_starts(dks: Iterable[float]):
    def starts(ctx: Context):
        return [np.array([dk, math.radians(da)]) for dk in dks for da in (-1.5, 0.0, 1.5)]
    return starts


def _library() -> list[Effect]:
    lib = [
        Effect("pitch_coulomb_friction", "pitch",
               (Param("friction_torque", "N m", 1e-4, 0.0),),
               "dry friction torque M_c of the pitch bearings: -M_c tanh(phi'/v0) in Eq. (2)",
               _extra(pitch_coulomb_friction=0), _friction_starts("pitch"),
               dofs=("pitch_only", "coupled")),
        Effect("plunge_coulomb_friction", "plunge",
               (Param("friction_force", "N", 1e-3, 0.0),),
               "dry friction force F_c in plunge: -F_c tanh(h'/v0) in Eq. (1)",
               _extra(plunge_coulomb_friction=0), _friction_starts("plunge"),
               dofs=("plunge_only", "coupled")),
        Effect("pitch_freeplay", "pitch",
               (Param("half_width", "rad", 1e-4, 0.0),),
               "freeplay of half-width delta in the pitch spring: no restoring moment for |phi| <= delta",
               _extra(pitch_freeplay=0), _freeplay_starts, dofs=("pitch_only", "coupled")),
        Effect("pitch_cubic_stiffness", "pitch",
               (Param("k3", "N m/rad^3", 1e3),),
               "cubic spring K3 phi^3 added to the pitch restoring moment (Eq. 2)",
               _extra(pitch_cubic_stiffness=0), _cubic_starts("pitch"), dofs=("pitch_only", "coupled")),
        Effect("plunge_cubic_stiffness", "plunge",
               (Param("k3", "N/m^3", 1e6),),
               "cubic spring K3 h^3 added to the plunge restoring force (Eq. 1)",
               _extra(plunge_cubic_stiffness=0), _cubic_starts("plunge"), dofs=("plunge_only", "coupled")),
        Effect("pitch_quadratic_damping", "pitch",
               (Param("c2", "N m s^2/rad^2", 1e-3, 0.0),),
               "quadratic (velocity-squared) damping c2 phi'|phi'| in Eq. (2)",
               _extra(pitch_quadratic_damping=0), _qd_starts, dofs=("pitch_only", "coupled")),
        Effect("amplitude_stops", "pitch",
               (Param("stop_angle", "rad", 1e-3, 1e-6),),
               "mechanical stops at phi_bar +- phi_s (stiff damped contact, seed 003)",
               _stops, _stop_starts, dofs=("pitch_only", "coupled")),
        Effect("gust_harmonic", "gust",
               (Param("c_re", "1", 0.02), Param("c_im", "1", 0.02)),
               "2-omega gust at the model that the probe does not see, r A sin(2 psi + phi2)",
               _gust_h2, _grid([(0.0, 0.0)]), report=_gust_report),
        Effect("turbulence", "gust",
               (Param("psd", "rad^2/Hz", 1e-10, 0.0),),
               "unmeasured broadband gust at the model (turbulent wake): one-sided PSD of alpha",
               lambda spec, v: spec, stochastic=True),
    ]
    dofs: tuple[str, ...]
    for dof, dofs in (("plunge", ("plunge_only", "coupled")), ("pitch", ("pitch_only", "coupled"))):
        lib += [
            Effect("stiffness_error", dof, (Param("relative_error", "1", 1e-3),),
                   f"{dof} stiffness K -> K (1 + e) at fixed inertia and damping coefficient",
                   _stiffness(dof), _grid([0.0]), dofs=dofs),
            Effect("damping_error", dof, (Param("relative_error", "1", 1e-2),),
                   f"{dof} damping coefficient C -> C (1 + e)", _damping(dof), _grid([0.0]), dofs=dofs),
            Effect("aero_added_mass", dof, (Param("delta_s", "1", 0.1),),
                   f"apparent-mass coefficient s_{'L' if dof == 'plunge' else 'M'} of Eq. (7) larger by ds "
                   f"(added mass (1/2) rho S0 l ds{' on h' if dof == 'plunge' else ''} with its gust-rate force)",
                   _apparent_mass(dof), _grid([0.0]), dofs=dofs, needs=_has_unsteady),
        ]
    lib.append(Effect("aero_lag_state", "aero",
                      (Param("tau", "s", 1e-3, 0.0),),
                      "first-order lag state of the aerodynamic coefficients, tau C' + C = C_0(alpha), "
                      "where the nominal model is quasi-steady (Eq. 8 with delta = s = 0)",
                      _aero_lag, _grid([(5e-4,), (1e-3,), (2e-3,), (5e-3,)]), needs=_has_qs))
    for coef, eq, dks, what in (("L", "plunge", (-10.0, 0.0, 10.0, 25.0), "lift"),
                                ("M", "pitch", (-0.1, 0.0, 0.3, 1.0), "moment")):
        lib.append(Effect(f"{what}_stall", eq,
                          (Param("k_stall_change", "1/rad^2", 1.0 if coef == "L" else 0.1),
                           Param("alpha_s_change", "rad", 0.01)),
                          f"static {what} stall of Eq. (10), Delta C_{coef} = k_stall (|alpha| - alpha_s)^2 sign(alpha) "
                          f"beyond alpha_s, acting through C_{coef}0 and the Eq. (9) C_{coef}2 lag (dynamic stall): "
                          f"k_stall and alpha_s changed from the nominal curve's",
                          _stall(coef), _stall_starts(dks), needs=_near_stall(coef)))
    for c in RESPONSE_CHANNELS:
        dofs = tuple(d for d in ("plunge_only", "pitch_only", "coupled")
                     if not (d == "plunge_only" and c in PITCH_CHANNELS)
                     and not (d == "pitch_only" and c in PLUNGE_CHANNELS))
        lib += [
            Effect("sensor_delay", f"sensor:{c}", (Param("delay", "s", 1e-3),),
                   f"transport delay d of channel {c}: it reads x(t - d) (filter phase lag beyond the nominal)",
                   _sensor(c, "delay"), _grid([0.0]), dofs=dofs),
            Effect("sensor_gain", f"sensor:{c}", (Param("gain_error", "1", 1e-2),),
                   f"calibration gain error g of channel {c}: it reads (1 + g) x",
                   _sensor(c, "gain"), _grid([0.0]), dofs=dofs),
        ]
    return lib


LIBRARY: list[Effect] = _library()
NAMES = sorted({e.name for e in LIBRARY})


def candidates(spec: ModelSpec) -> list[Effect]:
    """Library terms that can act in this model's run (DOF mode, aerodynamic model)."""
    return [e for e in LIBRARY if e.applicable(spec)]


def by_key(key: str) -> Effect:
    for e in LIBRARY:
        if e.key == key:
            return e
    raise KeyError(key)

"""Physical parameters of the rig, derived from a validated configuration.

Symbols follow seed 000 (Nomenclature, Eqs. 1-10) and ``rig-model.md``; all SI, angles in
radians.  :class:`RigParams` is immutable; :meth:`RigParams.vector` packs it into the flat
float array the compiled integrator reads (index constants ``P_*``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import cast

import numpy as np

DOF_MODES = {"plunge_only": 0, "pitch_only": 1, "coupled": 2}
AERO_MODELS = {"unsteady": 0, "quasi_steady": 1}


@dataclass(frozen=True)
class StallCurve:
    """Static stall of one coefficient (Eq. 10) and the Eq. (9) coefficient curves.

    Delta C_z(alpha) = k_stall (|alpha| - alpha_s)^2 sign(alpha) for |alpha| > alpha_s, else 0;
    w_z, d_z, e_z = c0 + c2 Delta C_z^2 (ONERA-style dependence on the stall depth).
    """

    alpha_s: float          # rad
    k_stall: float          # 1/rad^2
    w: tuple[float, float]
    d: tuple[float, float]
    e: tuple[float, float]


@dataclass(frozen=True)
class ExtraPhysics:
    """Effects the seed model leaves out (all off at zero).  Units in the field comments."""

    pitch_coulomb_friction: float = 0.0    # N m
    plunge_coulomb_friction: float = 0.0   # N
    friction_velocity: float = 2.0e-3      # rad/s (pitch) or m/s (plunge) in tanh(v/v0)
    pitch_freeplay: float = 0.0            # rad, half-width
    pitch_cubic_stiffness: float = 0.0     # N m / rad^3
    plunge_cubic_stiffness: float = 0.0    # N / m^3
    pitch_quadratic_damping: float = 0.0   # N m s^2 / rad^2
    amplitude_stops: float = 0.0           # rad, 0 for none
    stop_stiffness: float = 50.0           # contact stiffness / K_phi


@dataclass(frozen=True)
class RigParams:
    """Structure, aerodynamics and run conditions of the store model (seed 000 Sec. II-III)."""

    # structure (seed 000 Sec. II)
    R0: float
    l: float
    m_m: float
    m_s: float
    J_e: float
    f_h: float
    f_phi: float
    zeta_h: float
    zeta_phi: float
    x_m: float
    # linear aerodynamics (Eqs. 7-8, identified values)
    a_L: float
    a_M: float
    lambda_L: float
    delta_L: float
    s_L: float
    lambda_M: float
    delta_M: float
    s_M: float
    stall_L: StallCurve
    stall_M: StallCurve
    # conditions
    rho: float = 1.225
    theta0: float = 0.0
    dof_mode: str = "coupled"
    aero_model: str = "unsteady"
    probe_gain: float = 2.0
    extra: ExtraPhysics = field(default_factory=ExtraPhysics)
    phi_stop_center: float = 0.0     # rad, centre of the amplitude stops

    # -- derived quantities -------------------------------------------------------------
    @property
    def m(self) -> float:
        """Total plunging mass m = m_m + m_s, kg."""
        return self.m_m + self.m_s

    @property
    def S0(self) -> float:
        """Reference area S0 = pi R0^2, m^2."""
        return math.pi * self.R0 ** 2

    @property
    def X_m(self) -> float:
        """Offset of the model's c.g. from the elastic axis, m (x_m l)."""
        return self.x_m * self.l

    @property
    def w_h(self) -> float:
        return 2 * math.pi * self.f_h

    @property
    def w_phi(self) -> float:
        return 2 * math.pi * self.f_phi

    @property
    def K_h(self) -> float:
        """Plunge stiffness K_h = m w_h^2, N/m."""
        return self.m * self.w_h ** 2

    @property
    def K_phi(self) -> float:
        """Pitch stiffness K_phi = J_e w_phi^2, N m/rad."""
        return self.J_e * self.w_phi ** 2

    @property
    def C_h(self) -> float:
        """Plunge damping C_h = 2 zeta_h w_h m, N s/m."""
        return 2 * self.zeta_h * self.w_h * self.m

    @property
    def C_phi(self) -> float:
        """Pitch damping C_phi = 2 zeta_phi w_phi J_e, N m s/rad."""
        return 2 * self.zeta_phi * self.w_phi * self.J_e

    def q(self, u: float) -> float:
        """Dynamic pressure q = rho u^2 / 2, Pa."""
        return 0.5 * self.rho * u * u

    def with_(self, **changes) -> "RigParams":
        """A copy with some fields replaced (``extra=...`` takes an ExtraPhysics)."""
        return replace(self, **changes)

    def with_extra(self, **changes) -> "RigParams":
        return replace(self, extra=replace(self.extra, **changes))

    def vector(self) -> np.ndarray:
        """Flat parameter vector for :mod:`store_rig.model.plant` (indices ``P_*``)."""
        p = np.zeros(P_SIZE)
        p[P_M] = self.m
        p[P_MM_XM] = self.m_m * self.X_m
        p[P_JE] = self.J_e
        p[P_CH] = self.C_h
        p[P_CPHI] = self.C_phi
        p[P_KH] = self.K_h
        p[P_KPHI] = self.K_phi
        p[P_S0] = self.S0
        p[P_L] = self.l
        p[P_RHO] = self.rho
        p[P_THETA0] = self.theta0
        p[P_DOF] = DOF_MODES[self.dof_mode]
        p[P_AERO] = AERO_MODELS[self.aero_model]
        for base, a, lam, dlt, s, st in (
            (P_L_BASE, self.a_L, self.lambda_L, self.delta_L, self.s_L, self.stall_L),
            (P_M_BASE, self.a_M, self.lambda_M, self.delta_M, self.s_M, self.stall_M),
        ):
            p[base + A_A] = a
            p[base + A_LAMBDA] = lam
            p[base + A_DELTA] = dlt
            p[base + A_S] = s
            p[base + A_ALPHA_S] = st.alpha_s
            p[base + A_K] = st.k_stall
            p[base + A_W0], p[base + A_W2] = st.w
            p[base + A_D0], p[base + A_D2] = st.d
            p[base + A_E0], p[base + A_E2] = st.e
        x = self.extra
        p[P_FRIC_PHI] = x.pitch_coulomb_friction
        p[P_FRIC_H] = x.plunge_coulomb_friction
        p[P_FRIC_V] = x.friction_velocity
        p[P_FREEPLAY] = x.pitch_freeplay
        p[P_K3_PHI] = x.pitch_cubic_stiffness
        p[P_K3_H] = x.plunge_cubic_stiffness
        p[P_C2_PHI] = x.pitch_quadratic_damping
        p[P_STOP] = x.amplitude_stops
        p[P_STOP_K] = x.stop_stiffness * self.K_phi
        p[P_STOP_C] = 2 * 0.05 * math.sqrt(max(x.stop_stiffness, 0.0) * self.K_phi * self.J_e)
        p[P_STOP_CENTER] = self.phi_stop_center
        return p


# Index layout of the parameter vector --------------------------------------------------
(P_M, P_MM_XM, P_JE, P_CH, P_CPHI, P_KH, P_KPHI, P_S0, P_L, P_RHO, P_THETA0, P_DOF, P_AERO,
 P_FRIC_PHI, P_FRIC_H, P_FRIC_V, P_FREEPLAY, P_K3_PHI, P_K3_H, P_C2_PHI, P_STOP, P_STOP_K,
 P_STOP_C, P_STOP_CENTER) = range(24)
# per-coefficient aerodynamic block, offset P_L_BASE (lift) or P_M_BASE (moment)
(A_A, A_LAMBDA, A_DELTA, A_S, A_ALPHA_S, A_K, A_W0, A_W2, A_D0, A_D2, A_E0, A_E2) = range(12)
P_L_BASE = 24
P_M_BASE = 36
P_SIZE = 48


def _stall_from(cfg: dict) -> StallCurve:
    return StallCurve(alpha_s=math.radians(cfg["alpha_s_deg"]), k_stall=cfg["k_stall"],
                      w=cast("tuple[float, float]", tuple(map(float, cfg["w"]))),
                      d=cast("tuple[float, float]", tuple(map(float, cfg["d"]))),
                      e=cast("tuple[float, float]", tuple(map(float, cfg["e"]))))


def rig_params(cfg: dict) -> RigParams:
    """Build :class:`RigParams` from a validated configuration tree (see :mod:`.config`)."""
    pub = cfg["rig"]["published"]
    st, ae = pub["structure"], pub["aero"]
    ch = cfg["rig"]["chosen"]
    xp = cfg["rig"]["extra_physics"]
    run = cfg["run"]
    x_m = st["x_m"] if st["x_m"] is not None else ch["x_m"]
    extra = ExtraPhysics(
        pitch_coulomb_friction=xp["pitch_coulomb_friction"],
        plunge_coulomb_friction=xp["plunge_coulomb_friction"],
        friction_velocity=xp["friction_velocity"],
        pitch_freeplay=math.radians(xp["pitch_freeplay_deg"]),
        pitch_cubic_stiffness=xp["pitch_cubic_stiffness"],
        plunge_cubic_stiffness=xp["plunge_cubic_stiffness"],
        pitch_quadratic_damping=xp["pitch_quadratic_damping"],
        amplitude_stops=math.radians(xp["amplitude_stops_deg"]),
        stop_stiffness=xp["stop_stiffness"],
    )
    return RigParams(
        R0=st["R0"], l=st["l"], m_m=st["m_m"], m_s=st["m_s"], J_e=st["J_e"],
        f_h=st["f_h"], f_phi=st["f_phi"], zeta_h=st["zeta_h"], zeta_phi=st["zeta_phi"], x_m=x_m,
        a_L=ae["a_L"], a_M=ae["a_M"], lambda_L=ae["lambda_L"], delta_L=ae["delta_L"], s_L=ae["s_L"],
        lambda_M=ae["lambda_M"], delta_M=ae["delta_M"], s_M=ae["s_M"],
        stall_L=_stall_from(ch["stall_lift"]), stall_M=_stall_from(ch["stall_moment"]),
        rho=ch["air_density"], theta0=math.radians(run["theta0_deg"]), dof_mode=run["dof_mode"],
        aero_model=run["aero_model"], probe_gain=ch["probe_gain"], extra=extra,
    )

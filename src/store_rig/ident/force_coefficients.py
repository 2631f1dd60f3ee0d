"""Force-coefficient time series from the measured response (seed 000 Eqs. 5-6).

With one DOF locked (seed 000 Sec. III.A: "in Eq. (5) phi' = 0 ... in Eq. (6) h' = 0"),
the dimensional Eqs. (1)-(2) of rig-model.md give, from the measured displacement z, its
three-point velocity z' and the (filtered) acceleration z'':

    lift,   plunge only:  C_L = -(m h'' + C_h h' + K_h h) / (q S0),
                          alpha = theta0 + h'/u + alpha_G
    moment, pitch only:   C_M = (J_e phi'' + C_phi phi' + K_phi phi) / (q S0 l),
                          alpha = theta0 + phi + alpha_G

with q = rho u^2 / 2 and alpha_G = Delta p / (probe_gain q) from the two-tube gust probe.
Displacements are total values (static equilibrium included), so C_z and alpha are total
values too, as Eqs. (7)-(10) use them.  Only the configured *structure* (m, C_h, K_h, J_e,
C_phi, K_phi), the probe calibration and the run conditions (u, theta0, rho) enter; never
the plant's state.  The derivatives of alpha follow from the same measurements:

    plunge: alpha' = h''/u + alpha_G',   pitch: alpha' = phi' + alpha_G'
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..model.params import RigParams
from .conditioning import d1

if TYPE_CHECKING:
    import numpy.typing as npt
    from numpy.typing import NDArray

#: channels each coefficient is identified from
CHANNELS = {
    "L": ("rvdt_plunge", "accel_plunge", "gust_probe"),
    "M": ("rvdt_pitch", "accel_pitch", "gust_probe"),
}
DOF_FOR = {"L": "plunge_only", "M": "pitch_only"}
COEFFICIENT_FOR_DOF = {"plunge_only": "L", "pitch_only": "M"}


@dataclass(frozen=True)
class DofModel:
    """Structure of the free DOF and the aerodynamic reference of its coefficient.

    ``inertia``, ``damping``, ``stiffness``: m, C_h, K_h (plunge) or J_e, C_phi, K_phi
    (pitch); ``sign`` = -1 for lift (h positive opposite to lift), +1 for moment;
    ``arm`` = 1 (lift) or l (moment); ``slope`` = a0 or b_m (1/rad), the static slope of
    Eq. (8).
    """

    coefficient: str
    inertia: float
    damping: float
    stiffness: float
    sign: float
    arm: float
    slope: float
    l: float
    S0: float
    probe_gain: float

    @classmethod
    def from_params(cls, rp: RigParams, coefficient: str) -> "DofModel":
        if coefficient == "L":
            return cls("L", rp.m, rp.C_h, rp.K_h, -1.0, 1.0, rp.a_L, rp.l, rp.S0, rp.probe_gain)
        if coefficient == "M":
            return cls("M", rp.J_e, rp.C_phi, rp.K_phi, 1.0, rp.l, rp.a_M, rp.l, rp.S0, rp.probe_gain)
        raise ValueError(f"coefficient must be 'L' or 'M', got {coefficient!r}")

    @property
    def natural_frequency(self) -> float:
        """Structural natural frequency of the free DOF, Hz."""
        return math.sqrt(self.stiffness / self.inertia) / (2 * math.pi)

    def scale(self, q: float) -> float:
        """Factor turning the structural force (N or N m) into C_z: sign / (q S0 arm)."""
        return self.sign / (q * self.S0 * self.arm)

    def force_coefficient(self, z: NDArray[np.float64], z_dot: NDArray[np.float64], z_ddot: NDArray[np.float64],
                          q: float) -> NDArray[np.float64]:
        """C_z of Eq. (5) or (6) from displacement, velocity and acceleration."""
        return self.scale(q) * (self.inertia * z_ddot + self.damping * z_dot + self.stiffness * z)

    def gust_angle(self, delta_p: npt.ArrayLike, q: float) -> NDArray[np.float64]:
        """alpha_G = Delta p / (probe_gain q), rad."""
        return np.asarray(delta_p) / (self.probe_gain * q)

    def angle_of_attack(self, z: NDArray[np.float64], z_dot: NDArray[np.float64], alpha_g: NDArray[np.float64],
                        u: float, theta0: float) -> NDArray[np.float64]:
        """alpha = theta0 + h'/u + alpha_G (plunge) or theta0 + phi + alpha_G (pitch)."""
        if self.coefficient == "L":
            return theta0 + np.asarray(z_dot) / u + alpha_g
        return theta0 + np.asarray(z) + alpha_g

    def alpha_rate(self, z_dot: NDArray[np.float64], z_ddot: NDArray[np.float64], alpha_g_dot: NDArray[np.float64],
                   u: float) -> NDArray[np.float64]:
        """alpha' = h''/u + alpha_G' (plunge) or phi' + alpha_G' (pitch), rad/s."""
        if self.coefficient == "L":
            return np.asarray(z_ddot) / u + alpha_g_dot
        return np.asarray(z_dot) + alpha_g_dot


def coefficient_series(model: DofModel, z: npt.ArrayLike, z_ddot: npt.ArrayLike, delta_p: npt.ArrayLike, u: float,
                       theta0: float, rho: float,
                       dt: float) -> dict:
    """Seed 000 Sec. III.C time series from one record of samples (no filtering here).

    ``z``: RVDT displacement (m or rad), ``z_ddot``: accelerometer (m/s^2 or rad/s^2),
    ``delta_p``: probe pressure difference (Pa).  Velocities by the three-point formula,
    the acceleration used directly.  Returns arrays ``c`` (C_z), ``alpha``, ``alpha_dot``,
    ``z_dot`` (NaN at the two end samples).
    """
    q = 0.5 * rho * u * u
    z = np.asarray(z, dtype=float)
    z_ddot = np.asarray(z_ddot, dtype=float)
    z_dot = d1(z, dt)
    ag = model.gust_angle(delta_p, q)
    c = model.force_coefficient(z, z_dot, z_ddot, q)
    alpha = model.angle_of_attack(z, z_dot, ag, u, theta0)
    alpha_dot = model.alpha_rate(z_dot, z_ddot, d1(ag, dt), u)
    return {"c": c, "alpha": alpha, "alpha_dot": alpha_dot, "z_dot": z_dot}

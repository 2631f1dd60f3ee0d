"""Tunnel airspeed: set-point and constant-rate ramps (seed 003's dynamic-pressure ramp).

u(t) follows a piecewise-linear path: at each scheduled time (or on a command) a ramp
towards ``target`` (m/s) at ``rate`` (m/s^2) begins; rate <= 0 steps at once.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

MAX_AIRSPEED = 80.0     # m/s, the largest airspeed target a command may set


class AirspeedSchedule:
    """Sample-by-sample airspeed u (m/s).

    Parameters
    ----------
    initial : float
        u at t = 0, m/s.
    dt : float
        Sample period, s.
    schedule : list of dict, optional
        ``{t, target, rate}`` entries, applied when the run time reaches ``t`` (s).
    """

    def __init__(self, initial: float, dt: float, schedule: Iterable[Mapping[str, float]] = ()):
        self.u = float(initial)
        self.target = float(initial)
        self.rate = 0.0
        self.dt = float(dt)
        self.k = 0
        self.pending = sorted(({"t": float(s.get("t", 0.0)), "target": float(s["target"]),
                                "rate": float(s.get("rate", 0.0))} for s in schedule), key=lambda s: s["t"])

    def command(self, target: float, rate: float = 0.0) -> None:
        """Start a ramp to ``target`` m/s at ``rate`` m/s^2 (<= 0: step) from the next sample."""
        if not 0.0 <= target <= MAX_AIRSPEED:
            raise ValueError(f"airspeed target must be within 0..{MAX_AIRSPEED:g} m/s, got {target}")
        self.target = float(target)
        self.rate = float(rate)
        if self.rate <= 0:
            self.u = self.target

    @property
    def steady(self) -> bool:
        return self.u == self.target

    def block(self, n: int) -> np.ndarray:
        """Airspeed at the next ``n`` samples, m/s."""
        out = np.empty(n)
        for i in range(n):
            t = (self.k + i) * self.dt
            while self.pending and self.pending[0]["t"] <= t + 1e-12:
                s = self.pending.pop(0)
                self.command(s["target"], s["rate"])
            if self.u != self.target:
                step = self.rate * self.dt
                if abs(self.target - self.u) <= step:
                    self.u = self.target
                else:
                    self.u += step if self.target > self.u else -step
            out[i] = self.u
        self.k += n
        return out


def ramp_airspeed(u_ref: float, k_ref: int, target: float, rate: float, dt: float, k0: int, n: int) -> np.ndarray:
    """Airspeed (m/s) at samples k0 .. k0 + n - 1 from a RunConditions message.

    The message gives ``u_ref`` at sample ``k_ref`` (its stamp) and, during a ramp, the
    ``target`` (m/s) and ``rate`` (m/s^2): u(k) = u_ref + rate dt (k - k_ref) towards the
    target, held there (the path of :class:`AirspeedSchedule`, to rounding).  Steady
    (rate <= 0 or u_ref == target): u_ref throughout.  Samples before k_ref get u_ref.
    """
    if not rate > 0 or u_ref == target:
        return np.full(n, float(u_ref))
    steps = np.maximum(np.arange(k0 - k_ref, k0 - k_ref + n, dtype=float), 0.0) * (rate * dt)
    if target > u_ref:
        return np.minimum(u_ref + steps, target)
    return np.maximum(u_ref - steps, target)


class ConditionsAirspeed:
    """Per-sample airspeed (m/s) for a receiver of RunConditions (the lco_detector node, and
    ``store-rig analyze`` replaying its bag).

    A ramp message gives the airspeed at its stamp and the ramp's target and rate
    (:func:`ramp_airspeed`).  The message that ends a ramp is stamped at the start of the
    block in which the target was reached, some samples before it was; when it announces the
    target of the ramp being followed, the ramp's own path (which reaches and holds that
    target) is kept, so the samples before the target was reached keep their ramp values.
    """

    def __init__(self, airspeed: float, fs: float):
        self.airspeed = float(airspeed)
        self.fs = float(fs)
        self.ramp: tuple[int, float, float] | None = None  # (stamp ns, target m/s, rate m/s^2) of the ramp followed

    def update(self, airspeed: float, stamp_ns: int, target: float, rate: float) -> None:
        """Take one RunConditions (airspeed, header stamp in ns, airspeed_target, airspeed_rate)."""
        if rate > 0 and airspeed != target:
            self.airspeed, self.ramp = float(airspeed), (int(stamp_ns), float(target), float(rate))
        elif not (self.ramp is not None and airspeed == self.ramp[1]):
            self.airspeed, self.ramp = float(airspeed), None

    def block(self, k0: int, n: int, base_ns: int | None) -> float | NDArray[np.float64]:
        """Airspeed at samples k0 .. k0 + n - 1 (a scalar when steady); ``base_ns`` the stamp of
        sample 0 (None while unknown: the latest airspeed)."""
        if self.ramp is None or base_ns is None:
            return self.airspeed
        stamp_ns, target, rate = self.ramp
        k_ref = int(round((stamp_ns - base_ns) * self.fs / 1e9))
        return ramp_airspeed(self.airspeed, k_ref, target, rate, 1.0 / self.fs, k0, n)

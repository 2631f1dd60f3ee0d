"""The vane-driven lateral gust (seed 000 Sec. II and III.D).

alpha_G(t) = A(t) (1 + a_w(t)) [sin(psi) + r2 sin(2 psi + phi2)] + alpha_turb(t),
psi(t) = integral of 2 pi f dt + p_w(t)

f is the commanded vane frequency (phase-continuous through set-point changes and the
stepped sweep), A the commanded amplitude reached by a linear fade over ``ramp_time``,
r2 and phi2 the 2-omega component the seed observes, a_w and p_w slow amplitude and phase
wander ("the gust is not a very steady single harmonic wave"), alpha_turb broadband
turbulence.  Wander and turbulence are :class:`~store_rig.model.noise.SmoothNoise`, so the
derivative alpha_G' the plant needs is exact.  Angles in rad, frequencies in Hz.
"""
from __future__ import annotations

import math

import numpy as np

from .noise import SmoothNoise, rng_for

MAX_FREQUENCY = 50.0    # Hz, vane drive limit: the largest gust frequency a command may set


class GustGenerator:
    """Block-wise gust signal; same numbers for any block size.

    Parameters
    ----------
    cfg : dict
        The validated ``gust`` section of a run configuration.
    dt : float
        Sample period, s.
    seed : int
        Run seed.
    """

    def __init__(self, cfg: dict, dt: float, seed: int):
        self.dt = float(dt)
        self.frequency = float(cfg["frequency"])
        self.amplitude_target = math.radians(cfg["amplitude_deg"]) if cfg["enabled"] else 0.0
        self.nominal_amplitude = math.radians(cfg["amplitude_deg"])
        self.r2 = float(cfg["harmonic2_ratio"])
        self.phi2 = math.radians(cfg["harmonic2_phase_deg"])
        self.start_time = float(cfg["start_time"])
        self.ramp_time = float(cfg["ramp_time"])
        self.sweep = [(float(s["frequency"]), float(s["duration"])) for s in cfg["sweep"]]
        self.amplitude = 0.0
        self.psi = 0.0
        self.enabled = bool(cfg["enabled"])
        self.k = 0
        self.wander_a = SmoothNoise(cfg["wander_amplitude"], cfg["wander_time"], dt, rng_for(seed, "gust.wander_a"))
        self.wander_p = SmoothNoise(math.radians(cfg["wander_phase_deg"]), cfg["wander_time"], dt,
                                    rng_for(seed, "gust.wander_p"))
        self.turb = SmoothNoise(math.radians(cfg["turbulence_deg"]), cfg["turbulence_time"], dt,
                                rng_for(seed, "gust.turbulence"))

    # -- set-points -----------------------------------------------------------------------
    def command(self, enabled: bool | None = None, frequency: float | None = None,
                amplitude: float | None = None) -> None:
        """Change set-points from the next sample on (frequency Hz, amplitude rad)."""
        if frequency is not None and math.isfinite(frequency):
            if frequency <= 0:
                raise ValueError(f"gust frequency must be > 0 Hz, got {frequency}")
            self.frequency = float(frequency)
            self.sweep = []
        if amplitude is not None and math.isfinite(amplitude):
            if not 0 <= amplitude <= math.radians(10):
                raise ValueError(f"gust amplitude must be within 0..10 deg, got {math.degrees(amplitude)} deg")
            self.nominal_amplitude = float(amplitude)
        if enabled is not None:
            self.enabled = bool(enabled)
        self.amplitude_target = self.nominal_amplitude if self.enabled else 0.0

    def frequency_at(self, t: np.ndarray) -> np.ndarray:
        """Commanded frequency (Hz) at times ``t`` (s): constant, or the stepped sweep."""
        if not self.sweep:
            return np.full(t.shape, self.frequency)
        edges = np.cumsum([d for _, d in self.sweep])
        idx = np.minimum(np.searchsorted(edges, t - self.start_time, side="right"), len(self.sweep) - 1)
        return np.array([f for f, _ in self.sweep])[idx]

    # -- signal ---------------------------------------------------------------------------
    def block(self, n: int) -> dict:
        """The next ``n`` samples: ``alpha_g`` (rad), ``alpha_g_dot`` (rad/s), ``t`` (s)."""
        k0 = self.k
        t = (k0 + np.arange(n)) * self.dt
        f = self.frequency_at(t)
        w = 2 * math.pi * f
        psi = self.psi + np.cumsum(np.concatenate(([0.0], w[:-1] * self.dt)))
        self.psi = float(psi[-1] + w[-1] * self.dt)
        # amplitude: linear slew towards the target, starting at start_time
        rate = self.nominal_amplitude / self.ramp_time if self.ramp_time > 0 else np.inf
        amp = np.empty(n)
        damp = np.zeros(n)
        a = self.amplitude
        for i in range(n):
            if t[i] >= self.start_time and a != self.amplitude_target:
                step = rate * self.dt
                if abs(self.amplitude_target - a) <= step:
                    a = self.amplitude_target
                else:
                    s = 1.0 if self.amplitude_target > a else -1.0
                    a += s * step
                    damp[i] = s * rate
            amp[i] = a
        self.amplitude = a
        wa, wad = self.wander_a.block(n)
        wp, wpd = self.wander_p.block(n)
        tu, tud = self.turb.block(n)
        ph = psi + wp
        phd = w + wpd
        shape = np.sin(ph) + self.r2 * np.sin(2 * ph + self.phi2)
        shape_d = (np.cos(ph) + 2 * self.r2 * np.cos(2 * ph + self.phi2)) * phd
        env = amp * (1.0 + wa)
        env_d = damp * (1.0 + wa) + amp * wad
        alpha_g = env * shape + tu
        alpha_g_dot = env_d * shape + env * shape_d + tud
        self.k += n
        return {"t": t, "alpha_g": alpha_g, "alpha_g_dot": alpha_g_dot,
                "frequency_cmd": float(f[-1]), "amplitude_cmd": float(self.amplitude_target)}

"""Transducer emulators: RVDTs, accelerometers, the two-tube differential-pressure gust probe.

Each channel maps a true quantity x to a DAQ sample (seed 000 Sec. II)::

    y = Q( gain * F(x(t - delay)) + offset + n ),   n ~ N(0, noise_std^2)

F is the analog conditioning: a Butterworth low-pass (accelerometers; the seed filters the
accelerations before use) and/or a first-order lag (pneumatic tubes of the probe); Q rounds
to the ADC step.  The probe's true quantity is the calibrated pressure difference
Delta p = probe_gain q alpha_G (Pa).  Filters are the bilinear transform of the analog
prototype, frequency-prewarped at the cutoff, so their phase at f << sample rate equals the
analog phase (:func:`analog_phase` gives the theory).
"""
from __future__ import annotations

import math
from typing import Any, Iterable, Mapping

import numpy as np
from scipy import signal

from .noise import rng_for

#: channel -> (true quantity, SI unit)
CHANNELS = {
    "rvdt_plunge": ("h", "m"),
    "rvdt_pitch": ("phi", "rad"),
    "accel_plunge": ("h_ddot", "m/s^2"),
    "accel_pitch": ("phi_ddot", "rad/s^2"),
    "gust_probe": ("delta_p", "Pa"),
}


def analog_phase(f: float, lowpass_hz: float, order: int, lag: float = 0.0, delay: float = 0.0) -> float:
    """Phase (rad, negative = lag) of the analog conditioning of a channel at ``f`` Hz."""
    ph = -2 * math.pi * f * delay
    if lowpass_hz > 0:
        b, a = signal.butter(order, 2 * math.pi * lowpass_hz, analog=True)
        _, hresp = signal.freqs(b, a, worN=[2 * math.pi * f])
        ph += float(np.angle(hresp[0]))
    if lag > 0:
        ph -= math.atan(2 * math.pi * f * lag)
    return ph


class SensorChannel:
    """One emulated transducer, fed block by block.

    Parameters
    ----------
    name : str
        Key of :data:`CHANNELS`.
    cfg : dict
        The channel's validated ``sensors.<name>`` section.
    dt : float
        Sample period, s.
    seed : int
        Run seed (the noise stream is named after the channel).
    """

    def __init__(self, name: str, cfg: dict, dt: float, seed: int):
        self.name = name
        self.quantity, self.unit = CHANNELS[name]
        self.cfg = dict(cfg)
        self.dt = dt
        self.rng = rng_for(seed, f"sensor.{name}")
        self.gain = cfg["gain"]
        self.offset = cfg["offset"]
        self.noise_std = cfg["noise_std"]
        self.q = cfg["quantization"]
        fs = 1.0 / dt
        self.sos = None
        self.zi = None
        if cfg["lowpass_hz"] > 0:
            if cfg["lowpass_hz"] >= fs / 2:
                raise ValueError(f"sensors.{name}.lowpass_hz must be below the Nyquist frequency {fs / 2} Hz")
            self.sos = signal.butter(cfg["lowpass_order"], cfg["lowpass_hz"], fs=fs, output="sos")
        self.lag_ba = None
        if cfg["lag"] > 0:
            # bilinear transform of 1 / (lag s + 1)
            self.lag_ba = signal.bilinear([1.0], [cfg["lag"], 1.0], fs=fs)
            self.lag_zi = None
        self.delay_n = int(round(cfg["delay"] / dt))
        self._delay_buf: np.ndarray | None = None

    def process(self, x: np.ndarray) -> np.ndarray:
        """Samples for the next block of true values ``x`` (unit of the channel)."""
        x = np.asarray(x, dtype=float)
        if self.delay_n:
            if self._delay_buf is None:
                self._delay_buf = np.full(self.delay_n, x[0] if x.size else 0.0)
            joined = np.concatenate((self._delay_buf, x))
            x, self._delay_buf = joined[:x.size], joined[x.size:]
        if self.sos is not None:
            if self.zi is None:   # start at rest at the first value (no start-up transient)
                self.zi = signal.sosfilt_zi(self.sos) * (x[0] if x.size else 0.0)
            x, self.zi = signal.sosfilt(self.sos, x, zi=self.zi)
        if self.lag_ba is not None:
            b, a = self.lag_ba
            if self.lag_zi is None:
                self.lag_zi = signal.lfilter_zi(b, a) * (x[0] if x.size else 0.0)
            x, self.lag_zi = signal.lfilter(b, a, x, zi=self.lag_zi)
        y = self.gain * x + self.offset
        if self.noise_std > 0:
            y = y + self.noise_std * self.rng.standard_normal(y.size)
        if self.q > 0:
            y = np.round(y / self.q) * self.q
        return y


class SensorBank:
    """All enabled channels; turns plant output blocks into DAQ samples.

    ``process(block)`` takes a mapping with arrays ``h, phi, h_ddot, phi_ddot, airspeed,
    alpha_g`` and returns ``{channel: samples}``.
    """

    def __init__(self, sensors_cfg: dict, dt: float, seed: int, probe_gain: float, rho: float,
                 channels: Iterable[str] | None = None):
        names = channels if channels is not None else [n for n in CHANNELS if sensors_cfg[n]["enabled"]]
        self.channels = {n: SensorChannel(n, sensors_cfg[n], dt, seed) for n in names}
        self.probe_gain = probe_gain
        self.rho = rho

    def true_values(self, block: Mapping[str, Any]) -> dict:
        """The true quantity of every channel for one block of plant outputs."""
        u = np.asarray(block["airspeed"])
        return {
            "h": block["h"], "phi": block["phi"], "h_ddot": block["h_ddot"], "phi_ddot": block["phi_ddot"],
            "delta_p": self.probe_gain * 0.5 * self.rho * u * u * np.asarray(block["alpha_g"]),
        }

    def process(self, block: Mapping[str, Any]) -> dict:
        true = self.true_values(block)
        return {n: ch.process(true[ch.quantity]) for n, ch in self.channels.items()}

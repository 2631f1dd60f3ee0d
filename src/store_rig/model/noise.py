"""Seeded random processes used by the gust generator and the sensor emulators.

Each process draws from its own ``numpy.random.Generator`` (PCG64) spawned from the run seed
and a fixed stream name, so its samples do not depend on how the run is cut into blocks:
the same seed gives the same numbers live, offline and at any block size.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
from scipy.signal import lfilter


def rng_for(seed: int, stream: str) -> np.random.Generator:
    """Independent generator for the named stream of a run seed."""
    key = int.from_bytes(hashlib.sha256(stream.encode()).digest()[:8], "little")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), key])))


class SmoothNoise:
    """Gaussian noise with a differentiable path: white noise through two first-order lags.

    x1 is an Ornstein-Uhlenbeck process with time constant ``tau``; x2 = lag(tau) x1 is the
    output, with standard deviation ``std`` (var x2 = var x1 / 2 for equal time constants)
    and derivative x2' = (x1 - x2) / tau.

    Parameters
    ----------
    std : float
        Standard deviation of the output, in the output's unit.
    tau : float
        Correlation time, s.
    dt : float
        Sample period, s.
    rng : numpy.random.Generator
    """

    def __init__(self, std: float, tau: float, dt: float, rng: np.random.Generator):
        self.std = float(std)
        self.a = math.exp(-dt / tau)
        self.tau = tau
        self.rng = rng
        s1 = self.std * math.sqrt(2.0)
        self.b1 = s1 * math.sqrt(1.0 - self.a ** 2)
        # start x1 in its stationary distribution, x2 at the same value
        x1_prev = rng.standard_normal() * s1
        self.z1 = [self.a * x1_prev]
        self.z2 = [self.a * x1_prev]

    def block(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Next ``n`` samples and their time derivatives."""
        if self.std == 0.0:
            return np.zeros(n), np.zeros(n)
        w = self.rng.standard_normal(n)
        x1, self.z1 = lfilter([self.b1], [1.0, -self.a], w, zi=self.z1)
        x2, self.z2 = lfilter([1.0 - self.a], [1.0, -self.a], x1, zi=self.z2)
        return x2, (x1 - x2) / self.tau

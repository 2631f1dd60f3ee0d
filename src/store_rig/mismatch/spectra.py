"""Noise model of the residual and the frequency-domain whitening the fits use.

The residual r_c = y_c - y_hat_c of a response channel c of a correct model is not white:
besides the channel's own white noise (variance sigma_c^2) it carries the probe noise, which
drives the simulation through the gust input and comes out shaped by the structure, and it
may carry an unmeasured broadband gust at the model (turbulence, one-sided PSD S_w).
Per DFT bin k of a tapered segment (window w) the residual vector R_k over the channels has
covariance::

    S_k = sum(w^2) [ diag(sigma_c^2) + (sigma_a^2 P_a(f_k) + S_w fs / 2) g_k g_k^H ]

g_k = G_c(f_k) is the gust-to-channel transfer function of the nominal model
(:func:`.model.gust_transfer`), sigma_a the white noise of the probe-derived gust angle and
P_a(f) the power response of the probe conditioning (:func:`.signals.gust_from_probe`).
The whitened residual z_k = L_k^-1 R_k (S_k = L_k L_k^H) has unit variance per real
component, so sum |z|^2 is chi^2 distributed with 2 dof per bin for a correct model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import model as M
from . import signals


@dataclass
class NoiseLevels:
    """White noise standard deviations per channel (channel unit) and of the gust angle (rad)."""

    sigma: dict
    sigma_alpha: float
    probe_lag: float
    cutoff: float


class NoiseModel:
    """Residual covariance per frequency for one model linearisation and set of channels."""

    def __init__(self, spec: M.ModelSpec, lin: M.Linear, channels, levels: NoiseLevels, dt: float):
        self.spec = spec
        self.lin = lin
        self.channels = tuple(channels)
        self.levels = levels
        self.dt = dt
        self._cache = {}

    def gust_gain(self, f: np.ndarray) -> np.ndarray:
        """(n_f, C) transfer g_c(f) from gust angle at the model to each channel."""
        g = M.gust_transfer(self.spec, self.lin, f, self.dt, self.channels)
        return np.stack([g[c] for c in self.channels], axis=1)

    def probe_noise_power(self, f: np.ndarray) -> np.ndarray:
        """sigma_a^2 P_a(f): per-sample variance density of the gust noise passed to the model."""
        lv = self.levels
        pa = signals.lowpass_power_response(f, self.dt, lv.cutoff) * (1 + (2 * math.pi * f * lv.probe_lag) ** 2)
        return lv.sigma_alpha ** 2 * pa

    def whitener(self, n: int, window: np.ndarray, s_w: float = 0.0) -> "Whitener":
        key = (n, float(window.sum()), float((window ** 2).sum()), s_w)
        if key in self._cache:
            return self._cache[key]
        f = np.fft.rfftfreq(n, self.dt)
        k = np.arange(1, (n - 1) // 2 + 1)        # exclude DC and Nyquist
        fk = f[k]
        g = self.gust_gain(fk)
        w2 = float(np.sum(window ** 2))
        sig = np.array([self.levels.sigma[c] for c in self.channels])
        common = self.probe_noise_power(fk) + s_w / (2 * self.dt)
        S = w2 * (np.einsum("kc,kd->kcd", g, np.conj(g)) * common[:, None, None]
                  + np.diag(sig ** 2)[None, :, :])
        L = np.linalg.cholesky(S)
        Linv = np.linalg.inv(L)
        wh = Whitener(n, window, k, fk, Linv, self.channels, g, S)
        self._cache[key] = wh
        return wh


@dataclass
class Whitener:
    """Maps residual time series (one per channel, one segment) to a whitened real vector."""

    n: int
    window: np.ndarray
    bins: np.ndarray
    f: np.ndarray
    Linv: np.ndarray          # (n_f, C, C)
    channels: tuple
    g: np.ndarray             # (n_f, C) gust transfer
    S: np.ndarray             # (n_f, C, C) covariance

    def spectra(self, series: dict) -> np.ndarray:
        """(n_f, C) DFT of the tapered series at the used bins."""
        X = np.stack([np.fft.rfft(self.window * series[c])[self.bins] for c in self.channels], axis=1)
        return X

    def whiten_spectra(self, X: np.ndarray) -> np.ndarray:
        return np.einsum("kcd,kd->kc", self.Linv, X)

    def __call__(self, series: dict) -> np.ndarray:
        z = self.whiten_spectra(self.spectra(series))
        return math.sqrt(2.0) * np.concatenate([z.real.ravel(), z.imag.ravel()])

    @property
    def dof(self) -> int:
        return 2 * len(self.bins) * len(self.channels)


def estimate_levels(rec, spec: M.ModelSpec, channels, cutoff: float = signals.GUST_CUTOFF) -> NoiseLevels:
    """White noise of each response channel and of the probe, read off the recording's
    high-frequency floor (nothing but noise lives there); the probe's in gust-angle units."""
    sig = {c: signals.white_noise_std(rec.channels[c], rec.dt) for c in channels}
    probe = M.PROBE
    sp = signals.white_noise_std(rec.channels[probe], rec.dt)
    pm = spec.sensors[probe]
    u = float(np.median(M.airspeed_series(spec.cfg, rec.n, rec.dt)))
    q = 0.5 * spec.rp.rho * u * u
    sigma_alpha = sp / (pm.gain * spec.rp.probe_gain * q) if q > 0 else 0.0
    return NoiseLevels(sig, sigma_alpha, pm.lag, cutoff)

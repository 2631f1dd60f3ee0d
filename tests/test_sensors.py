"""Sensor emulators (store_rig.model.sensors, as run by the sensor_emulator node): noise statistics,
quantization step, analog filter phase against :func:`store_rig.model.sensors.analog_phase`.

The channel model is y = Q(gain F(x(t - delay)) + offset + n), n ~ N(0, noise_std^2).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.model.config import load_run
from store_rig.model.sensors import CHANNELS, SensorBank, SensorChannel, analog_phase

FS = 800.0
DT = 1.0 / FS


def _channel_cfg(name: str, **changes) -> dict:
    cfg = load_run(str(CONFIG / "runs" / "identification_lift.yaml"))
    c = dict(cfg["sensors"][name])
    c.update(changes)
    return c


def _run(ch: SensorChannel, x: np.ndarray, block: int = 40) -> np.ndarray:
    return np.concatenate([ch.process(x[i:i + block]) for i in range(0, x.size, block)])


@pytest.mark.parametrize("name", list(CHANNELS))
def test_noise_statistics(name):
    cfg = _channel_cfg(name, quantization=0.0, gain=1.02, offset=0.0)
    sigma = cfg["noise_std"]
    assert sigma > 0
    n = 200_000
    level = 3.0 * sigma
    y = _run(SensorChannel(name, cfg, DT, seed=7), np.full(n, level))
    e = y - 1.02 * level
    assert abs(e.mean()) < 5 * sigma / math.sqrt(n)
    assert e.std(ddof=1) == pytest.approx(sigma, rel=0.01)          # sd of the estimate: 0.16 %
    r1 = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(r1) < 5 / math.sqrt(n), f"noise not white: lag-1 correlation {r1:.4f}"
    z = e / sigma
    assert abs(np.mean(z ** 3)) < 5 * math.sqrt(6 / n)               # skewness of a normal: 0
    assert abs(np.mean(z ** 4) - 3) < 5 * math.sqrt(24 / n)          # kurtosis of a normal: 3


def test_noise_seeded_and_independent_of_blocking():
    cfg = _channel_cfg("rvdt_pitch")
    x = np.linspace(0, 0.01, 4000)
    a = _run(SensorChannel("rvdt_pitch", cfg, DT, seed=3), x, block=40)
    b = _run(SensorChannel("rvdt_pitch", cfg, DT, seed=3), x, block=1000)
    c = _run(SensorChannel("rvdt_pitch", cfg, DT, seed=4), x, block=40)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # channels draw from separate streams: a subset of channels gives the same numbers
    full = load_run(str(CONFIG / "runs" / "identification_lift.yaml"))
    st = {"h": x * 0.1, "phi": x, "h_ddot": x * 3, "phi_ddot": x * 9, "airspeed": np.full(x.size, 25.7),
          "alpha_g": x}
    all_ch = SensorBank(full["sensors"], DT, 5, 2.0, 1.225).process(st)
    one = SensorBank(full["sensors"], DT, 5, 2.0, 1.225, channels=["accel_pitch"]).process(st)
    assert np.array_equal(all_ch["accel_pitch"], one["accel_pitch"])


@pytest.mark.parametrize("name", ["rvdt_plunge", "rvdt_pitch"])
def test_quantization_step(name):
    q = _channel_cfg(name)["quantization"]
    assert q > 0
    span = 400 * q
    x = np.linspace(-span, span, 80_000)
    # noise off: the error of rounding is within half a step and uniform (sd q / sqrt 12)
    y = _run(SensorChannel(name, _channel_cfg(name, noise_std=0.0), DT, seed=1), x)
    k = y / q
    assert np.max(np.abs(k - np.round(k))) < 1e-9, "samples are not on the ADC grid"
    err = y - x
    assert np.max(np.abs(err)) <= q / 2 * (1 + 1e-9)
    assert err.std() == pytest.approx(q / math.sqrt(12), rel=0.02)
    levels = np.unique(np.round(k).astype(np.int64))
    assert np.all(np.diff(levels) == 1), "a ramp must visit every level, one step apart"
    # with noise: still on the grid, smallest distance between distinct values is one step
    yn = _run(SensorChannel(name, _channel_cfg(name), DT, seed=1), x)
    kn = yn / q
    assert np.max(np.abs(kn - np.round(kn))) < 1e-9
    assert np.min(np.diff(np.unique(yn))) == pytest.approx(q, rel=1e-9)


def _phase_gain(y, t, f):
    """Phase (rad) and amplitude of the f-Hz component of y by least squares."""
    A = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    (s, c, _), *_ = np.linalg.lstsq(A, y, rcond=None)
    return math.atan2(c, s), math.hypot(s, c)


@pytest.mark.parametrize("name, changes, f", [
    ("accel_plunge", {}, 4.34),              # Butterworth 4th order, 50 Hz: at the plunge mode
    ("accel_pitch", {}, 12.4),               # the 2-omega part of the 6.2 Hz moment gust
    ("accel_plunge", {"lowpass_hz": 20.0, "lowpass_order": 2}, 15.0),
    ("gust_probe", {}, 4.29),                # pneumatic lag 2 ms, at the gust frequency
    ("gust_probe", {"lag": 0.01}, 12.0),
    ("rvdt_pitch", {"delay": 0.005, "quantization": 0.0}, 6.13),   # pure transport delay
])
def test_filter_phase_matches_analog_theory(name, changes, f):
    cfg = _channel_cfg(name, noise_std=0.0, **changes)
    t = np.arange(int(6 * FS)) * DT
    x = np.sin(2 * np.pi * f * t)
    y = _run(SensorChannel(name, cfg, DT, seed=0), x)
    keep = t >= 1.0                           # after the start-up transient
    ph, amp = _phase_gain(y[keep] - cfg["offset"], t[keep], f)
    theory = analog_phase(f, cfg["lowpass_hz"], cfg["lowpass_order"], cfg["lag"], cfg["delay"])
    err_deg = math.degrees(math.remainder(ph - theory, 2 * math.pi))
    assert abs(err_deg) < 1.0, f"phase {math.degrees(ph):.3f} deg vs theory {math.degrees(theory):.3f} deg"
    assert abs(theory) > math.radians(1.0), "test frequency gives too little phase to test"
    # magnitude of the analog prototype, for the record of the same fit
    from scipy import signal

    mag = cfg["gain"]
    if cfg["lowpass_hz"] > 0:
        b, a = signal.butter(cfg["lowpass_order"], 2 * np.pi * cfg["lowpass_hz"], analog=True)
        mag *= abs(signal.freqs(b, a, worN=[2 * np.pi * f])[1][0])
    if cfg["lag"] > 0:
        mag /= math.hypot(1.0, 2 * np.pi * f * cfg["lag"])
    assert amp == pytest.approx(mag, rel=0.01)


def test_gust_probe_calibration():
    full = load_run(str(CONFIG / "runs" / "identification_lift.yaml"))
    sc = {k: dict(v) for k, v in full["sensors"].items()}
    sc["gust_probe"].update(noise_std=0.0, lag=0.0, gain=1.0, offset=0.0)
    n = 400
    u = np.linspace(10.0, 30.0, n)
    ag = np.radians(1.0) * np.sin(np.linspace(0, 6, n))
    st = {"h": np.zeros(n), "phi": np.zeros(n), "h_ddot": np.zeros(n), "phi_ddot": np.zeros(n),
          "airspeed": u, "alpha_g": ag}
    out = SensorBank(sc, DT, 0, probe_gain=2.0, rho=1.225, channels=["gust_probe"]).process(st)
    np.testing.assert_allclose(out["gust_probe"], 2.0 * 0.5 * 1.225 * u ** 2 * ag, rtol=1e-12, atol=0)

"""LCO detector close to the flutter speed (issue 15): a slow decay is not a limit cycle.

Near the flutter speed the least-damped mode of the flutter configuration (theta0 = 10 deg,
unsteady) decays at 0.0015 1/s (27.0 m/s, 0.9975 u_f) to 0.016 1/s (0.97 u_f): steady within
the +-5 % band over the 8 cycles of the periodicity test.  A limit cycle needs the
equivalence test of the envelope rate against half the reference decay rate over up to
60 s of cycles (at least 30 s while no turbulence background is known), and a significant
decay over that window is reported as decaying with its rate.

* the sweep point at 27.0 m/s of the up-sweep from 26 m/s (the issue's measurement, with the
  sweep's shortest duration: twice the 60 s analysis window), classed by the sweep's own
  call of the detector;
* synthetic decaying envelopes at the linearised rates of 0.97 and 0.9975 u_f, with the
  pitch RVDT's noise, from a cold start;
* the ramp campaign started at u_f - 1 m/s (seed 13: backed off at 26.07 m/s on a
  limit_cycle report of a decaying 0.28 deg response before this rule);
* the turbulence-driven response of the lightly damped mode at 0.995 u_f (a narrow-band random
  process whose envelope wanders with correlation time 1 / |Re lambda| ~ 330 s, longer than
  the 90 s of evidence): a synthetic one (the linear mode released from 0.32 deg and driven
  from rest by white noise) and the plant's (bench/bench_lco.py part 4, 0.05 deg turbulence,
  seed 2: 8 limit_cycle reports from 195 s before the envelope's wander entered the
  equivalence test); and the statistics of that wander term (:func:`envelope_wander`).
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy import signal

from conftest import CONFIG
from store_rig.model.config import load_run
from store_rig.model.params import rig_params
from store_rig.model.pipeline import simulate_run
from store_rig.monitor.campaign import CampaignSettings, campaign_overrides, run_offline
from store_rig.monitor.lco.classes import ALARM_CLASSES, LcoThresholds
from store_rig.monitor.lco.detector import detect_record
from store_rig.monitor.lco.features import envelope_growth, envelope_wander, random_walk_slope_var
from store_rig.stability import flutter, response

RAMP = str(CONFIG / "runs/flutter_ramp_theta10.yaml")
DT = 1.0 / 800.0
NOISE = 2e-4          # rad, the pitch RVDT's noise


@functools.lru_cache(maxsize=None)
def _rig():
    rp = rig_params(load_run(RAMP))
    sw = flutter.eigen_sweep(rp, np.arange(15.0, 40.0, 0.5))
    uf = min(c.u for c in flutter.find_crossings(rp, sw) if c.direction == "unstable" and c.kind == "flutter")
    return rp, float(uf)


def _beta(rp, u: float) -> float:
    """Real part (1/s) of the least-damped oscillatory eigenvalue at u (flutter.eigen)."""
    lam = flutter.eigen(rp, u)[0]
    return float(lam[lam.imag > 0].real.max())


def test_sweep_point_just_below_flutter_is_decaying_not_a_limit_cycle():
    rp, uf = _rig()
    assert 26.9 < uf < 27.3, uf                  # 27.0 m/s lies just below it (0.9975 u_f on this model)
    s = response.ResponseSettings(duration=120.0)
    p = response.continuation(rp, [26.0, 27.0], s)[1]
    beta = _beta(rp, 27.0)
    assert -0.003 < beta < 0, beta
    assert p.classification == "decaying", (p.classification, p.report["reason"])
    # the reported rate is the envelope's over the evidence window: the linearised rate (the
    # sweep's record is noise-free and the amplitude is small, so the linear rate holds to a
    # few per cent; the interval is the detector's own)
    lo, hi = p.report["growth_rate_ci"]
    assert p.report["growth_rate"] == pytest.approx(beta, rel=0.1)
    assert lo < hi < 0
    # the same record with the model unknown (no linearised rate) gives the same class
    kw = response.detector_kw(s, 27.0)
    reps = detect_record(np.radians(p.window_phi_deg - p.phi_bar_deg), DT, **kw)
    assert reps[-1].classification == "decaying"
    assert not {r.classification for r in reps} & set(ALARM_CLASSES), {r.classification for r in reps}


@pytest.mark.parametrize("fraction", [0.97, 0.9975])
def test_synthetic_decay_near_flutter_raises_no_alarm_from_a_cold_start(fraction):
    rp, uf = _rig()
    beta = _beta(rp, fraction * uf)
    t = np.arange(0.0, 90.0, DT)
    a0 = math.radians(0.27)                   # the campaign's decaying response
    x = a0 * np.exp(beta * t) * np.sin(2 * math.pi * 1.52 * t)
    x += NOISE * np.random.default_rng(3).standard_normal(t.size)
    reps = detect_record(x, DT)
    classes = {r.classification for r in reps}
    assert not classes & set(ALARM_CLASSES), classes
    th = LcoThresholds()
    # while the evidence is shorter than the cold-start window, the status says why
    cold = [r for r in reps if "cold start" in r.reason]
    assert cold and all(r.t < th.init_seconds + th.equivalence_seconds_cold + 2.0 for r in cold)
    # afterwards the decay is reported, with the envelope's rate: within its interval or,
    # at the noise-biased small amplitudes (bias ~2 sigma_n / A flattens the envelope),
    # within the rate difference that bias makes over the window (A falls by under 40 %)
    late = [r for r in reps if r.t > 40.0 and r.classification == "decaying"]
    assert len(late) > 10
    g = np.median([r.growth_rate for r in late])
    assert g == pytest.approx(beta, rel=0.3, abs=3e-4), (g, beta)


def test_ramp_campaign_from_just_below_flutter_backs_off_on_growth_above_it():
    rp, uf = _rig()
    s = CampaignSettings(mode="ramp", theta0_deg=10.0, u_start=uf - 1.0, u_max=uf + 5.0, rate=0.02, start_hold=30.0,
                         backoff_to=uf - 7.0, backoff_rate=2.0, recover_hold=40.0, stops_deg=10.0)
    ov = campaign_overrides(s)
    ov["run"].update(duration=900.0, seed=13, initial_perturbation={"h": 0.002})
    res = run_offline(load_run(RAMP, ov), s)
    assert res.alarm is not None
    assert res.alarm.classification == "growing", (res.alarm.classification, res.alarm.reason)
    assert uf <= res.u_alarm <= uf + 3.0, (uf, res.u_alarm)
    # below the flutter speed (before the alarm, which is the first alarm report) the
    # response was seen decaying
    below = [r for r in res.reports if r.t < res.alarm.t and r.airspeed < uf]
    assert sum(r.classification == "decaying" for r in below) >= 10, {r.classification for r in below}


def _narrow_band(seconds: float, beta: float, f: float, a0: float, a_turb: float, seed: int) -> np.ndarray:
    """A lightly damped mode (envelope rate beta < 0, frequency f Hz) released from amplitude a0
    and driven from rest by white noise whose stationary response has E A^2 = a_turb^2 (the
    exact discrete second-order filter of the mode, 800 Hz), plus the RVDT noise; rad."""
    n = int(round(seconds / DT))
    t = np.arange(n) * DT
    w = 2 * math.pi * f
    rho = math.exp(beta * DT)
    p1, p2 = 2 * rho * math.cos(w * DT), -rho * rho
    rng = np.random.default_rng(seed)
    y = signal.lfilter([1.0], [1.0, -p1, -p2], rng.standard_normal(n))
    var = (1 - p2) / ((1 + p2) * ((1 - p2) ** 2 - p1 ** 2))     # stationary variance for unit input
    y *= a_turb / math.sqrt(2.0 * var)
    return a0 * np.exp(beta * t) * np.sin(w * t) + y + NOISE * rng.standard_normal(n)


def test_envelope_wander_is_measured_and_widens_the_trend_interval():
    """A random-walk envelope (ln A = W(t), Var W(t) = d t, no trend) with white scatter: the
    variogram estimate recovers d, and the slope interval that includes d's random-walk
    variance covers the true slope 0 near its nominal rate, where the residual-based interval
    of a window shorter than the envelope's correlation time does not."""
    t = np.arange(135) * 0.66                 # 90 s of 1.5 Hz cycles
    assert random_walk_slope_var(t) == pytest.approx(6.0 / (5.0 * (t[-1] - t[0])), rel=0.02)
    rng = np.random.default_rng(0)
    d = 3e-4                                  # 1/s, the plant's envelope at 0.995 u_f in 0.05 deg turbulence
    n = 200
    est, cover_w, cover_0 = [], 0, 0
    for _ in range(n):
        la = np.cumsum(np.r_[0.0, math.sqrt(d * 0.66) * rng.standard_normal(t.size - 1)])
        a = 0.004 * np.exp(la + 0.03 * rng.standard_normal(t.size))
        dh = envelope_wander(t, a)
        est.append(dh)
        _, _, lo, hi = envelope_growth(t, a, 0.9, 0.0, dh)
        cover_w += lo <= 0.0 <= hi
        _, _, lo, hi = envelope_growth(t, a, 0.9)
        cover_0 += lo <= 0.0 <= hi
    assert np.mean(est) == pytest.approx(d, rel=0.25)
    assert cover_w / n >= 0.7, cover_w / n            # nominal 0.9; d is a plug-in estimate
    assert cover_0 / n <= 0.4, cover_0 / n
    # white scatter alone (a limit cycle in noise) shows next to no wander
    white = [envelope_wander(t, 0.004 * np.exp(0.03 * rng.standard_normal(t.size))) for _ in range(50)]
    assert np.mean(white) < 0.05 * d


def test_turbulence_driven_response_near_flutter_is_not_a_limit_cycle():
    """The turbulence response of the least-damped mode at 0.995 u_f, still carrying the decay of
    its release from 0.32 deg: its envelope wanders (correlation time 1 / |beta| ~ 330 s) and can
    stay flat over the 90 s of evidence; no limit_cycle, growing or other alarm from a cold
    start.  (Seed 3 of these had 85 limit_cycle reports from 169 s before the wander term.)"""
    rp, uf = _rig()
    beta = _beta(rp, 0.995 * uf)
    assert -0.004 < beta < -0.002, beta
    for seed in range(6):
        x = _narrow_band(240.0, beta, 1.52, math.radians(0.32), math.radians(0.04), seed)
        reps = detect_record(x, DT)
        bad = [(round(r.t, 1), r.classification) for r in reps if r.classification in ALARM_CLASSES]
        assert not bad, (seed, bad[:5])
        assert sum(r.classification == "decaying" for r in reps) > 10, seed


def test_plant_turbulence_response_at_0995_uf_raises_no_alarm():
    """bench/bench_lco.py part 4's case: theta0 = 10 deg, unsteady, 0.995 u_f, 2 mm plunge
    perturbation, 0.05 deg turbulence, seed 2 (the true envelope decays over the run, from
    0.32 to 0.22 deg, flat over 100-195 s): no alarm from a cold start."""
    _, uf = _rig()
    u = round(0.995 * uf, 3)
    cfg = load_run(RAMP, {"run": {"airspeed": u, "duration": 240.0, "airspeed_schedule": [], "seed": 2,
                                  "initial_perturbation": {"h": 0.002}},
                          "gust": {"enabled": False, "turbulence_deg": 0.05}})
    r = simulate_run(cfg)
    reps = detect_record(r["sensors"]["rvdt_pitch"], DT, airspeed=u)
    bad = [(round(x.t, 1), x.classification) for x in reps if x.classification in ALARM_CLASSES]
    assert not bad, bad[:5]
    assert sum(x.classification == "decaying" for x in reps) > 50

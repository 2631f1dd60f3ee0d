"""LCO detector on recordings of the real plant (store_rig.model.pipeline.simulate_run).

The coupled flutter configuration (config/rig_flutter.yaml), the pitch RVDT with its
default noise (2e-4 rad rms) and quantization, gust vanes off unless stated.  The speeds are
placed relative to the linearised flutter speed of the configuration, computed here with
store_rig.stability.flutter (so a retuned stall curve moves them with it):

* decaying: theta0 = 10 deg, unsteady, 0.88 u_f, a 5 mm plunge perturbation;
* growing: theta0 = 10 deg, unsteady, u_f + 0.75 m/s, from a 2 mm plunge perturbation;
* limit cycle: quasi-steady aerodynamics, theta0 = -5 deg (seed 000 Fig. 10-11), 1 m/s above
  its flutter speed, amplitude well inside the stops;
* quasi-periodic: the same LCO with the gust generator at 2.2 Hz, 2 deg (a second,
  incommensurate frequency beside the LCO's; seed 000 Sec. V's 1.63 + 2.2 Hz motion);
* chaotic-like: theta0 = 10 deg, unsteady, u_f + 0.75 m/s, +-10 deg amplitude stops, gust
  1.1 Hz 3 deg: the LCO strikes the stops irregularly; the plant's sensitivity to the
  initial state is measured here (two runs 1e-9 m apart separate exponentially), and the
  detector is run with its stop check widened (else it reports the stops, as it must:
  see test_stops_are_divergence);
* diverged: theta0 = 10 deg, unsteady, above flutter, +-10 deg stops: growth into the stops.
"""
from __future__ import annotations

import collections
import functools
import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.model.config import load_run
from store_rig.model.params import rig_params
from store_rig.model.pipeline import simulate_run
from store_rig.monitor.lco.classes import ALARM_CLASSES
from store_rig.monitor.lco.detector import detect_record
from store_rig.stability import flutter

RIG = str(CONFIG / "rig_flutter.yaml")
DT = 1.0 / 800.0


def _cfg(tmp_path_factory, theta0, aero, u, duration, *, h=0.0, stops=0.0, gust=None, turbulence=0.0, seed=0,
         schedule=None):
    d = tmp_path_factory.mktemp("runs")
    path = d / "run.yaml"
    path.write_text(f"rig: {RIG}\nrun: {{name: lco_test}}\n")
    ov = {"run": {"duration": float(duration), "theta0_deg": float(theta0), "aero_model": aero, "airspeed": float(u),
                  "dof_mode": "coupled", "seed": seed, "initial_perturbation": {"h": float(h)},
                  "airspeed_schedule": schedule or []},
          "gust": {"enabled": gust is not None, "turbulence_deg": float(turbulence),
                   **({"frequency": gust[0], "amplitude_deg": gust[1]} if gust else {})},
          "rig": {"extra_physics": {"amplitude_stops_deg": float(stops)}}}
    return load_run(str(path), ov)


@functools.lru_cache(maxsize=None)
def flutter_speed(theta0: float, aero: str) -> float:
    cfg = load_run(str(CONFIG / "runs/flutter_ramp_theta10.yaml"),
                   {"run": {"theta0_deg": theta0, "aero_model": aero}})
    rp = rig_params(cfg)
    sw = flutter.eigen_sweep(rp, np.arange(15.0, 45.0, 0.5))
    up = [c.u for c in flutter.find_crossings(rp, sw) if c.direction == "unstable" and c.kind == "flutter"]
    assert up, f"no flutter crossing found for theta0 = {theta0}, {aero}"
    return float(min(up))


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    uf10 = flutter_speed(10.0, "unsteady")
    ufm5 = flutter_speed(-5.0, "quasi_steady")
    cases = {
        "decaying": dict(theta0=10, aero="unsteady", u=0.88 * uf10, duration=60, h=0.005),
        "growing": dict(theta0=10, aero="unsteady", u=uf10 + 0.75, duration=110, h=0.002),
        "lco": dict(theta0=-5, aero="quasi_steady", u=ufm5 + 1.0, duration=150, h=0.01),
        "qp": dict(theta0=-5, aero="quasi_steady", u=ufm5 + 1.0, duration=150, h=0.01, gust=(2.2, 2.0)),
        "chaotic": dict(theta0=10, aero="unsteady", u=uf10 - 1.25, duration=300, h=0.03, stops=10.0, gust=(1.1, 3.0),
                        schedule=[{"t": 0.0, "target": uf10 + 0.75, "rate": 0.0}]),
        "diverged": dict(theta0=10, aero="unsteady", u=uf10 + 2.75, duration=60, h=0.002, stops=10.0),
    }
    out = {}
    for name, c in cases.items():
        r = simulate_run(_cfg(tmp_path_factory, **c))
        out[name] = dict(x=r["sensors"]["rvdt_pitch"], phi=r["state"]["phi"], h=r["state"]["h"],
                         u=r["state"]["airspeed"], case=c, cfg_args=c)
    out["_tmp"] = tmp_path_factory
    out["uf10"], out["ufm5"] = uf10, ufm5
    return out


def _counts(reps, t0=0.0, t1=math.inf):
    return collections.Counter(r.classification for r in reps if t0 <= r.t <= t1)


def test_decaying_below_flutter(recordings):
    r = recordings["decaying"]
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    c = _counts(reps, 5.0)
    assert c["decaying"] >= 20, c
    assert not set(c) & set(ALARM_CLASSES), c
    dec = [x for x in reps if x.classification == "decaying" and x.t < 30]
    # the decay rate is the plunge-mode rate of the linearised system (flutter.eigen)
    rp = rig_params(load_run(str(CONFIG / "runs/flutter_ramp_theta10.yaml"), {"run": {"theta0_deg": 10.0}}))
    lam = flutter.eigen(rp, float(r["u"][0]))[0]
    lam = lam[(lam.imag > 2 * math.pi * 1.2) & (lam.imag < 2 * math.pi * 1.8)]
    beta = float(np.max(lam.real))
    g = np.median([x.growth_rate for x in dec])
    assert g == pytest.approx(beta, rel=0.35), (g, beta)


def test_growing_above_flutter(recordings):
    r = recordings["growing"]
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    grow = [x for x in reps if x.classification == "growing"]
    assert len(grow) >= 50
    first_alarm = next(x for x in reps if x.classification in ALARM_CLASSES and x.classification != "limit_cycle")
    assert first_alarm.classification == "growing"
    assert first_alarm.t < 40.0
    # the growth rate is the linearised flutter mode's real part (while the motion is small)
    rp = rig_params(load_run(str(CONFIG / "runs/flutter_ramp_theta10.yaml"), {"run": {"theta0_deg": 10.0}}))
    lam = flutter.eigen(rp, float(r["u"][0]))[0]
    beta = float(np.max(lam.real))
    assert beta > 0
    small = [x.growth_rate for x in grow if x.amplitude < math.radians(2.0)]
    assert np.median(small) == pytest.approx(beta, rel=0.3), (np.median(small), beta)
    assert not any(x.classification == "decaying" for x in reps if x.t > first_alarm.t)


def test_limit_cycle_quasi_steady(recordings):
    r = recordings["lco"]
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    c = _counts(reps, 60.0)
    assert c["limit_cycle"] >= 0.98 * sum(c.values()), c
    last = reps[-1]
    # amplitude and frequency of the true pitch motion (plant state, last 20 s)
    phi = r["phi"][-int(20 / DT):]
    amp_true = 0.5 * (phi.max() - phi.min())
    assert last.amplitude == pytest.approx(amp_true, rel=0.02)
    spec = np.abs(np.fft.rfft((phi - phi.mean()) * np.hanning(phi.size)))
    f_true = np.fft.rfftfreq(phi.size, DT)[np.argmax(spec)]
    assert last.frequencies[0] == pytest.approx(f_true, abs=0.06)
    assert 1.5 < last.frequencies[0] < 2.0          # between the plunge and pitch frequencies
    assert last.period_multiple == 1
    assert np.ptp(last.poincare[:, 0]) < 0.02 * last.amplitude     # one Poincare point


def test_quasi_periodic_forced_lco(recordings):
    r = recordings["qp"]
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    c = _counts(reps, 70.0)
    assert c["quasi_periodic"] >= 0.95 * sum(c.values()), c
    f = reps[-1].frequencies
    assert any(abs(v - 2.2) < 0.01 for v in f[:3])
    lco_f = detect_record(recordings["lco"]["x"], DT)[-1].frequencies[0]
    assert any(abs(v - lco_f) < 0.05 for v in f[:3])


def test_chaotic_like_motion_at_the_stops(recordings):
    r = recordings["chaotic"]
    # ground truth: the plant is sensitive to its initial state
    c = dict(r["case"])
    c["h"] = c["h"] + 1e-9
    twin = simulate_run(_cfg(recordings["_tmp"], **c))["state"]["phi"]
    d = np.abs(twin - r["phi"])
    t = np.arange(d.size) * DT
    early = d[(t > 20) & (t < 40)].max()
    late = d[t > 260].max()
    assert late > 1e3 * early, (early, late)
    reps = detect_record(r["x"], DT, airspeed=r["u"], stop_amplitude=math.radians(45.0))
    cnt = _counts(reps, 100.0)
    n = sum(cnt.values())
    assert cnt["chaotic"] >= 0.6 * n, cnt
    assert cnt["chaotic"] + cnt["quasi_periodic"] >= 0.95 * n, cnt
    lam = [x.lyapunov / x.frequencies[0] for x in reps if x.classification == "chaotic"]
    assert np.median(lam) > 0.05
    # with the stops the rig really has, the same record is divergence (the stops are struck)
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    assert _counts(reps, 100.0)["diverged"] == len([x for x in reps if x.t >= 100.0])


def test_stops_are_divergence(recordings):
    r = recordings["diverged"]
    reps = detect_record(r["x"], DT, airspeed=r["u"])
    div = [x for x in reps if x.classification == "diverged"]
    assert div, _counts(reps)
    # before the stops: growth; the stop strike is reported at the sample it happens
    assert any(x.classification == "growing" and x.t < div[0].t for x in reps)
    phi = r["phi"] - r["phi"][0]
    k_hit = int(np.argmax(np.abs(phi - np.mean(phi[: int(2 / DT)])) >= 0.95 * math.radians(10.0)))
    assert div[0].t == pytest.approx(k_hit * DT, abs=1.0)
    assert all(x.classification == "diverged" for x in reps if x.t > div[0].t + 5.0)


def test_stable_noisy_response_raises_no_alarm(tmp_path_factory, recordings):
    """Turbulence (0.4 deg rms in alpha_G) at 0.88 u_f, 10 minutes: no alarm class at all."""
    cfg = _cfg(tmp_path_factory, 10, "unsteady", 0.88 * recordings["uf10"], 600, turbulence=0.4, seed=7)
    r = simulate_run(cfg)
    x = r["sensors"]["rvdt_pitch"]
    assert np.std(x) > 5 * 2e-4            # the response is real motion, well above the RVDT noise
    reps = detect_record(x, DT, airspeed=r["state"]["airspeed"])
    c = _counts(reps)
    assert not set(c) & set(ALARM_CLASSES), c

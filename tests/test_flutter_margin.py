"""Flutter speed from sub-critical steps: ZW margin, NExT-ERA modes, the margin monitor.

Truth comes from outside the module: the Routh-Hurwitz discriminant of the quartic whose
roots are the two modes (for the ZW formula), a linear 2-DOF system with known eigenvalues
(for the identification), and the linearised plant's flutter crossing (store_rig.stability.flutter,
for the prediction from emulated turbulence response of the real plant).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from conftest import CONFIG
from store_rig.model.config import load_run
from store_rig.model.params import rig_params
from store_rig.model.pipeline import blocks, build_rig
from store_rig.monitor.flutter_margin import (
    FlutterMarginTracker,
    IdentSettings,
    MarginMonitor,
    Mode,
    StepModes,
    identify_step,
    zw_margin,
)
from store_rig.stability import flutter

DT = 1.0 / 800.0
RAMP = str(CONFIG / "runs/flutter_ramp_theta10.yaml")


def routh_F(b1, w1, b2, w2):
    """Hurwitz determinant Delta_3 / a3^2 of prod (s^2 + 2 b s + b^2 + w^2)."""
    p = np.polymul([1, 2 * b1, b1 ** 2 + w1 ** 2], [1, 2 * b2, b2 ** 2 + w2 ** 2])
    a3, a2, a1, a0 = p[1], p[2], p[3], p[4]
    return (a1 * a2 * a3 - a1 ** 2 - a0 * a3 ** 2) / a3 ** 2


def test_zw_margin_is_the_routh_discriminant():
    rng = np.random.default_rng(0)
    for _ in range(50):
        b1, b2 = rng.uniform(0.01, 3.0, 2)
        w1, w2 = rng.uniform(3.0, 20.0, 2)
        assert zw_margin(b1, w1, b2, w2) == pytest.approx(routh_F(b1, w1, b2, w2), rel=1e-9)
    assert zw_margin(0.0, 9.0, 1.5, 12.0) == pytest.approx(0.0, abs=1e-9)     # a neutral mode: flutter
    assert zw_margin(-0.05, 9.0, 1.5, 12.0) < 0 < zw_margin(0.05, 9.0, 1.5, 12.0)


def _two_mode_response(lams, seconds, seed=0, noise=0.01):
    """Outputs of a 2-DOF linear system with eigenvalues ``lams`` under white forcing."""
    A = np.zeros((4, 4))
    for k, lam in enumerate(lams):
        b, w = -lam.real, lam.imag
        A[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[0, 1], [-(b * b + w * w), -2 * b]]
    T = np.array([[1.0, 0.0, 0.6, 0.0], [0.4, 0.0, -1.0, 0.0]])          # mixes the modes
    n = int(round(seconds / DT))
    Ad = linalg.expm(A * DT)
    rng = np.random.default_rng(seed)
    x = np.zeros(4)
    out = np.empty((n, 2))
    f = rng.standard_normal((n, 2)) * math.sqrt(DT)
    for i in range(n):
        x = Ad @ x
        x[1] += f[i, 0]
        x[3] += f[i, 1]
        out[i] = T @ x
    return out * (1 + noise * rng.standard_normal(out.shape))


def test_era_recovers_two_modes_from_random_response():
    lams = [complex(-0.08, 2 * math.pi * 1.5), complex(-1.2, 2 * math.pi * 2.0)]
    y = _two_mode_response(lams, 600.0)
    st = identify_step(y, DT, 20.0, 1.225, IdentSettings(n_boot=30))
    m1, m2 = st.modes
    assert m1.frequency == pytest.approx(1.5, rel=0.01)
    assert m2.frequency == pytest.approx(2.0, rel=0.03)
    s1, s2 = st.beta_std
    assert abs(m1.beta - 0.08) < max(3 * s1, 0.02)
    assert abs(m2.beta - 1.2) < max(3 * s2, 0.3)
    assert len(st.boot) >= 25
    with pytest.raises(ValueError, match="at least"):
        identify_step(y[:4000], DT, 20.0, 1.225)
    with pytest.raises(ValueError, match="constant"):
        identify_step(np.column_stack([y[:, 0], np.ones(len(y))]), DT, 20.0, 1.225)
    with pytest.raises(ValueError, match="non-finite"):
        identify_step(np.where(np.arange(len(y))[:, None] == 5, np.nan, y), DT, 20.0, 1.225)


def _plant_modes(rp, u):
    lam = flutter.eigen(rp, u)[0]
    lam = lam[(lam.imag > 2 * math.pi * 0.9) & (lam.imag < 2 * math.pi * 3.0)]
    lam = lam[np.argsort(lam.imag)]
    return [Mode(frequency=l.imag / (2 * math.pi), damping_ratio=-l.real / abs(l), beta=-l.real, omega=l.imag)
            for l in lam[:2]]


def _uf(rp):
    sw = flutter.eigen_sweep(rp, np.arange(15.0, 40.0, 0.5))
    return min(c.u for c in flutter.find_crossings(rp, sw) if c.direction == "unstable" and c.kind == "flutter")


def test_zw_extrapolation_of_exact_modes_finds_the_flutter_speed():
    rp = rig_params(load_run(RAMP))
    uf = _uf(rp)
    tr = FlutterMarginTracker(rho=rp.rho, n_mc=0)
    for u in (0.6 * uf, 0.7 * uf, 0.8 * uf, 0.88 * uf):
        modes = _plant_modes(rp, u)
        st = StepModes(airspeed=u, q=rp.q(u), modes=modes, boot=np.zeros((0, 4)), duration=0.0)
        st.zw_F = zw_margin(modes[0].beta, modes[0].omega, modes[1].beta, modes[1].omega)
        tr.add(st)
    p = tr.predict()
    assert p.u_zw == pytest.approx(uf, rel=0.03), (p.u_zw, uf)
    # the damping extrapolation (linear in u through the last steps) is the cruder estimate
    assert math.isfinite(p.u_damping) and abs(p.u_damping - uf) >= abs(p.u_zw - uf) - 0.2


def test_prediction_from_emulated_turbulence_steps():
    """Steps at 0.6-0.9 u_f of the real plant in tunnel turbulence: the ZW prediction's 5-95 %
    band holds the linearised flutter speed and its point estimate is within 10 %."""
    cfg = load_run(RAMP, {"run": {"duration": 1600.0, "airspeed": 16.0, "airspeed_schedule": [],
                                  "initial_perturbation": {"h": 0.0}, "seed": 4},
                          "gust": {"enabled": False, "turbulence_deg": 0.3}})
    rig = build_rig(cfg)
    uf = _uf(rig.rp)
    speeds = [round(f * uf, 2) for f in (0.6, 0.7, 0.8, 0.9)]
    hold = 330.0
    mon = MarginMonitor(rig.dt, rho=rig.rp.rho, settle=30.0, min_duration=200.0, max_duration=300.0)
    steps = []
    for b in blocks(rig, n_samples=int(len(speeds) * hold / rig.dt)):
        t = b.k0 * rig.dt
        i = min(int(t // hold), len(speeds) - 1)
        rig.airspeed.command(speeds[i], 0.0)
        st = mon.update(np.column_stack([b.sensors["rvdt_pitch"], b.sensors["rvdt_plunge"]]), b.state["airspeed"])
        if st is not None:
            steps.append(st)
    st = mon.flush()
    if st is not None:
        steps.append(st)
    assert len(steps) == len(speeds), mon.tracker.rejected
    p = mon.prediction
    assert p.n_steps == 4 and p.u_zw_found > 0.8
    assert p.u_zw_p05 - 0.5 <= uf <= p.u_zw_p95 + 0.5, (p.u_zw_p05, uf, p.u_zw_p95)
    assert p.u_zw == pytest.approx(uf, rel=0.10), (p.u_zw, uf)
    # every step found the plunge-like flutter mode near 1.5 Hz and the pitch-like one near 2 Hz
    rp = rig.rp
    for st in steps:
        true = _plant_modes(rp, st.airspeed)
        assert st.modes[0].frequency == pytest.approx(true[0].frequency, abs=0.03)
        assert st.modes[1].frequency == pytest.approx(true[1].frequency, abs=0.15)


def test_monitor_cuts_steps_at_airspeed_changes():
    y = _two_mode_response([complex(-0.1, 9.4), complex(-1.0, 12.6)], 500.0, seed=2)
    u = np.r_[np.full(200 * 800, 20.0), np.linspace(20, 22, 20 * 800), np.full(280 * 800, 22.0)]
    mon = MarginMonitor(DT, settle=10.0, min_duration=150.0, max_duration=200.0,
                        tracker=FlutterMarginTracker(settings=IdentSettings(n_boot=5)))
    got = []
    for i in range(0, len(u), 4000):
        st = mon.update(y[i:i + 4000], u[i:i + 4000])
        if st is not None:
            got.append((i + 4000, st.airspeed, st.duration))
    # step 1 (190 s kept) when the ramp starts; step 2 once 200 s are kept; the ramp is no step
    assert [a for _, a, _ in got] == [20.0, 22.0]
    assert got[0][0] == 200 * 800 + 4000 and got[0][2] == pytest.approx(190.0, abs=2 * DT)
    assert got[1][0] == (220 + 10 + 200) * 800 and got[1][2] == pytest.approx(200.0, abs=2 * DT)
    # an unknown airspeed (NaN) ends a step; a step shorter than min_duration is dropped
    mon2 = MarginMonitor(DT, settle=0.0, min_duration=150.0, max_duration=500.0,
                         tracker=FlutterMarginTracker(settings=IdentSettings(n_boot=5)))
    assert mon2.update(y[:100 * 800], 20.0) is None
    assert mon2.update(y[100 * 800:101 * 800], math.nan) is None
    assert mon2.tracker.steps == [] and mon2.flush() is None
    with pytest.raises(ValueError, match="two correlation segments"):
        MarginMonitor(DT, min_duration=60.0)

"""Time-domain response without gust: growth rates against the linear analysis, continuation,
long transients, window measurements, divergence, LCO figures."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.commands.flutter import load_analysis_config, rig_for
from store_rig.stability import flutter, response


@pytest.fixture(scope="module")
def cfg():
    return load_analysis_config(str(CONFIG / "rig_flutter.yaml"))


def linear_settings(**kw):
    """Tiny perturbation (stays linear even at growth 0.25/s), 50 s, growth over the last 30 s."""
    base = dict(duration=50.0, window=30.0, perturb_phi_deg=1e-6, classify=False)
    base.update(kw)
    return response.ResponseSettings(**base)


def plunge_root(rp, u):
    """The root of the plunge branch at ``u``, followed from low speed by the flutter code."""
    sw = flutter.eigen_sweep(rp, [u - 0.25, u], refine=False)
    b = next(b for b in sw.upper_branches() if sw.origin[b] == "plunge" and sw.lam[-1, b].imag > 0)
    return sw.lam[-1, b]


@pytest.mark.parametrize("model", ["unsteady", "quasi_steady"])
def test_time_domain_onset_matches_linear_flutter_speed(cfg, model):
    """The first grid airspeed at which the simulated motion grows is the first grid point
    above the linear flutter speed (sweep resolution 0.5 m/s)."""
    rp = rig_for(cfg, model, 0.0)
    uf = flutter.eigen_sweep(rp, np.arange(2.0, 60.0, 0.5)).flutter_speed().u
    grid = np.arange(math.floor(uf) - 1.0, math.floor(uf) + 2.01, 0.5)
    s = linear_settings()
    growth = []
    for u in grid:
        r = response.simulate_point(rp, float(u), s)
        assert not r.diverged
        g = r.metrics["growth_rate"]
        growth.append(g)
        # the envelope of the simulated motion grows at Re(lambda) of the plunge branch
        assert g == pytest.approx(plunge_root(rp, float(u)).real, abs=2e-3)
    growth = np.array(growth)
    first_growing = grid[np.argmax(growth > 0)]
    assert (growth > 0).any() and np.all(growth[grid > uf] > 0) and np.all(growth[grid < uf] < 0)
    assert first_growing - 0.5 < uf <= first_growing


def test_growth_rate_and_frequency_follow_the_linear_system(cfg):
    rp = rig_for(cfg, "unsteady", -5.0)
    for u in (20.0, 34.0):
        lam = plunge_root(rp, u)
        r = response.simulate_point(rp, u, linear_settings(duration=80.0, window=60.0))
        assert r.metrics["growth_rate"] == pytest.approx(lam.real, abs=1e-3)
        assert r.metrics["frequency_hz"] == pytest.approx(lam.imag / (2 * math.pi), abs=0.01)


def test_continuation_starts_from_the_previous_final_state(cfg):
    rp = rig_for(cfg, "quasi_steady", -5.0)
    s = response.ResponseSettings(duration=20.0, window=10.0, classify=False)
    pts = response.continuation(rp, [30.0, 31.0, 32.0], s)
    assert [p.start for p in pts] == ["equilibrium", "continued", "continued"]
    again = response.simulate_point(rp, 31.0, s, x0=pts[0].x_final)
    assert np.array_equal(again.x_final, pts[1].x_final)
    assert np.array_equal(again.window_phi_deg, pts[1].window_phi_deg)
    fresh = response.simulate_point(rp, 31.0, s)
    assert not np.array_equal(fresh.x_final, pts[1].x_final)


def test_seed_long_transient_is_simulable_with_bounded_memory(cfg):
    """2600 s at 800 Hz (seed Fig. 15a), keeping a 10 Hz history and a 60 s full-rate window."""
    rp = rig_for(cfg, "unsteady", 10.0)
    s = response.ResponseSettings(duration=2600.0, window=60.0, record_rate=10.0, classify=False)
    r = response.simulate_point(rp, 25.4, s)
    assert r.simulated == pytest.approx(2600.0)
    assert len(r.history_t) == 26001 and r.history_t[-1] == pytest.approx(2600.0)
    assert len(r.window_t) == 48001 and r.window_t[0] == pytest.approx(2540.0)
    assert np.all(np.isfinite(r.x_final))


def test_measure_window_on_known_signals():
    dt = 1 / 800
    t = np.arange(0, 60, dt)
    x = 0.7 + 2.0 * np.sin(2 * math.pi * 1.65 * t)     # 99 whole cycles
    m = response.measure_window(x, dt)
    assert m["mean_deg"] == pytest.approx(0.7, abs=1e-3)
    assert m["amplitude_peak_deg"] == pytest.approx(2.0, abs=1e-4)
    assert m["amplitude_rms_deg"] == pytest.approx(2.0 / math.sqrt(2), abs=1e-3)
    assert m["frequency_hz"] == pytest.approx(1.65, abs=0.005)
    assert abs(m["growth_rate"]) < 1e-6
    y = np.exp(0.05 * t) * np.sin(2 * math.pi * 2.2 * t)
    assert response.measure_window(y, dt)["growth_rate"] == pytest.approx(0.05, abs=1e-4)
    # Poincare section of a circle: h = sin, phi = cos -> upward zero of h at phi = 1
    pts = response.poincare_points(t, np.sin(2 * math.pi * t), np.cos(2 * math.pi * t), t)
    assert len(pts) == 59 and np.allclose(pts[:, 0], 1.0, atol=1e-4)


def test_divergent_motion_stops_early_and_is_classified(cfg):
    rp = rig_for(cfg, "unsteady", 0.0)
    s = response.ResponseSettings(duration=600.0, window=30.0, perturb_phi_deg=1.0, diverge_deg=5.0,
                                  classify=False)
    r = response.simulate_point(rp, 45.0, s)
    assert r.diverged and r.classification == "diverged"
    assert 0 < r.simulated < 600.0
    assert np.max(np.abs(r.window_phi_deg - r.phi_bar_deg)) <= 5.0
    none = response.simulate_point(rig_for(cfg, "quasi_steady", 10.0), 75.0, s)
    assert none.no_equilibrium and none.classification == "no_equilibrium"


def test_quasi_steady_lco_is_bounded_above_flutter_and_figures(cfg, tmp_path):
    """Seed Sec. V.B: with the static stall curve the motion above flutter saturates in an
    LCO whose amplitude grows with u."""
    rp = rig_for(cfg, "quasi_steady", -5.0)
    uf = flutter.eigen_sweep(rp, np.arange(2.0, 60.0, 0.5)).flutter_speed().u
    s = response.ResponseSettings(duration=400.0, window=60.0, record_rate=20.0, classify=False)
    amps = []
    for u in (uf + 0.5, uf + 1.5):
        r = response.simulate_point(rp, u, s)
        assert not r.diverged
        assert abs(r.metrics["growth_rate"]) < 1e-3      # settled cycle
        amps.append(r.metrics["amplitude_peak_deg"])
    assert 0.5 < amps[0] < amps[1] < 30.0
    response.plot_time_history(r, str(tmp_path / "th.png"))
    response.plot_psd_poincare(r, str(tmp_path / "pp.png"), section="h")
    response.plot_psd_poincare(r, str(tmp_path / "pq.png"), section="phidot")
    assert len(r.poincare_h) > 50
    for n in ("th.png", "pp.png", "pq.png"):
        assert (tmp_path / n).stat().st_size > 10000


def test_classification_uses_the_live_detector(cfg):
    lco = pytest.importorskip("store_rig.monitor.lco")
    rp = rig_for(cfg, "quasi_steady", -5.0)
    uf = flutter.eigen_sweep(rp, np.arange(2.0, 60.0, 0.5)).flutter_speed().u
    s = response.ResponseSettings(duration=300.0, window=60.0)
    r = response.simulate_point(rp, uf + 1.0, s)
    phi_rel = np.radians(r.window_phi_deg - r.phi_bar_deg)
    direct = lco.classify_record(phi_rel, s.dt, **response.detector_kw(s, uf + 1.0, rp))
    assert r.classification == str(direct.classification)
    assert r.report["amplitude_peak"] == pytest.approx(direct.amplitude_peak)

"""Parts of the mismatch tool: library, gust recovery, noise model, alignment, conditions."""
from __future__ import annotations

import math

import numpy as np
import pytest

from store_rig import cli
from store_rig.mismatch import effects as E
from store_rig.mismatch import model as M
from store_rig.mismatch import suite as SU
from store_rig.mismatch.fit import Problem
from store_rig.mismatch.recording import Recording
from store_rig.mismatch.simulate import ConditionMismatch, check_conditions, simulate_nominal
from store_rig.model.config import load_run

REQUIRED = {"pitch_coulomb_friction", "plunge_coulomb_friction", "pitch_freeplay", "pitch_cubic_stiffness",
            "plunge_cubic_stiffness", "pitch_quadratic_damping", "amplitude_stops", "sensor_delay",
            "sensor_gain", "gust_harmonic", "aero_added_mass", "aero_lag_state", "stiffness_error",
            "damping_error", "turbulence"}


@pytest.fixture(scope="module")
def control(tmp_path_factory):
    """A noise-only plunge recording made by DOP853 (not the tool's integrator)."""
    wd = str(tmp_path_factory.mktemp("control"))
    return SU.generate(SU.case("plunge_control"), wd)


def test_library_has_the_required_terms():
    assert REQUIRED <= set(E.NAMES)
    for e in E.LIBRARY:
        assert e.equation in ("pitch", "plunge", "gust", "aero") or e.equation.startswith("sensor:")
        assert e.params and all(p.unit and p.scale > 0 for p in e.params)
        assert e.doc
    # a quasi-steady model can miss a lag state; an unsteady one cannot
    cfg = SU.load_yaml_config(SU.model_yaml("plunge", aero_model="quasi_steady"), "/tmp/_mm_qs.yaml")
    keys = {e.key for e in E.candidates(M.nominal_spec(cfg))}
    assert "aero_lag_state@aero" in keys and "aero_added_mass@plunge" not in keys
    assert not any(k.endswith("@pitch") or "rvdt_pitch" in k for k in keys)


def test_gust_recovered_from_the_probe(control):
    rec = control.recording
    spec = M.nominal_spec(control.model_cfg)
    drive = M.make_drive(rec, spec)
    # the truth gust of the same run (the probe sees all of it in a control)
    n = rec.n
    (ag, agd), _ = SU._gusts(control.case, control.model_cfg, n, rec.dt)
    err = drive.alpha_g - ag
    assert np.std(err) < 0.03 * np.std(ag)
    # the error is the probe noise (white 0.2 Pa): no lag left -> no correlation with the gust rate
    assert abs(np.corrcoef(err[100:-100], agd[100:-100])[0, 1]) < 0.05


def test_noise_model_is_right_on_a_control(control):
    pb = Problem(control.recording, M.nominal_spec(control.model_cfg))
    for c, s in pb.levels.sigma.items():
        assert s == pytest.approx(control.model_cfg["sensors"][c]["noise_std"], rel=0.05)
    nom = pb.nominal()
    for ev in (nom.fit, nom.held):
        assert abs(ev.reduced - 1.0) < 4 * math.sqrt(2.0 / ev.dof) + 0.01


def _probe_noise_variance_along(pb, keys, values, draws: int) -> dict:
    """Mean square, over synthetic probe-noise draws passed through the nominal model, of the
    whitened (nuisance-projected) residual along the unit direction in which each term moves
    the prediction; at most 1 when the noise model is right (the sensors' share is absent)."""
    from store_rig.mismatch import signals
    from store_rig.model.noise import rng_for

    p0 = M.predict(pb.spec0, pb.drive, pb.x0, pb.channels)

    def white(seg, series):
        S = pb.segments[seg]
        z = S.whitener({c: series[c][S.k0:S.k1] for c in pb.channels})
        Q = S.Q if seg == "fit" else S.Qs
        return z - Q @ (Q.T @ z)

    dirs = {}
    for key, v in zip(keys, values):
        p1 = M.predict(pb.build((E.by_key(key),), [v]), pb.drive, pb.x0, pb.channels)
        for seg in ("fit", "held"):
            u = white(seg, {c: p1[c] - p0[c] for c in pb.channels})
            dirs[(seg, key)] = u / np.linalg.norm(u)
    acc = {k: 0.0 for k in dirs}
    lv, d = pb.levels, pb.drive
    for i in range(draws):
        w = lv.sigma_alpha * rng_for(i, "test.synthetic_probe_noise").standard_normal(pb.n)
        y = signals.lowpass_zero_phase(w, pb.dt, lv.cutoff)
        a = y + lv.probe_lag * signals.derivative(y, pb.dt)
        drv = M.Drive(d.dt, d.alpha_g + a, d.alpha_g_dot + signals.derivative(a, pb.dt), d.u, d.z1, d.f_gust)
        pn = M.predict(pb.spec0, drv, pb.x0, pb.channels)
        z = {seg: white(seg, {c: pn[c] - p0[c] for c in pb.channels}) for seg in ("fit", "held")}
        for (seg, key), u in dirs.items():
            acc[(seg, key)] += float(u @ z[seg]) ** 2 / draws
    return acc


def test_noise_model_holds_at_a_mode_narrower_than_the_bins(tmp_path):
    """The flutter configuration's 1.5 Hz plunge mode (zeta = 0.009: a 0.013 Hz half-power
    band against DFT bins 0.05-0.08 Hz apart) leaks the probe noise it amplifies into
    neighbouring bins and correlates them.  Along the directions of a plunge damping error
    and of plunge friction the whitened probe noise must not exceed unit variance (bound 1.5:
    the scatter of 32 draws; a per-bin noise model gives 3.7-4.3 on the fit part and 6.7-6.8
    on the held-out part of this record, the joint one 0.7-1.0)."""
    gen = SU.generate(SU.case("coupled_control"), str(tmp_path))
    pb = Problem(gen.recording, M.nominal_spec(gen.model_cfg))
    var = _probe_noise_variance_along(pb, ["damping_error@plunge", "plunge_coulomb_friction@plunge"],
                                      [0.006, 1.5e-5], draws=32)
    assert all(v < 1.5 for v in var.values()), var


def test_a_stiffness_error_is_a_term_not_in_the_noise(control):
    """The same control with the model's plunge stiffness off by 0.5 %: chi2 rises far
    beyond the noise, and the stiffness term brings it back."""
    cfg = load_run(control.model_cfg["source"]["run_file"])
    cfg["rig"]["published"]["structure"]["f_h"] *= math.sqrt(1.005)
    cfg["rig"]["published"]["structure"]["K_h"] = None
    pb = Problem(control.recording, M.nominal_spec(cfg))
    nom = pb.nominal()
    r = pb.fit([E.by_key("stiffness_error@plunge")])
    assert nom.fit.chi2 - r.fit.chi2 > 1000
    assert r.values[0] == pytest.approx(1 / 1.005 - 1, rel=0.05)


def test_probe_time_shift_is_removed(control):
    rec = control.recording
    k = 24                                  # 30 ms: a time-base error, not physics
    ch = {c: v.copy() for c, v in rec.channels.items()}
    ch["gust_probe"] = np.concatenate((np.full(k, ch["gust_probe"][0]), ch["gust_probe"][:-k]))
    shifted = Recording(rec.dt, ch, dict(rec.conditions), dict(rec.declared_noise), "shifted")
    run = simulate_nominal(shifted, control.model_cfg)
    assert run.alignment["lag_applied_s"] == pytest.approx(-k * rec.dt, abs=0.6 * rec.dt)
    assert run.nominal.held.reduced < 1.1


def test_mismatched_conditions_are_errors(control):
    rec = control.recording
    cfg = control.model_cfg
    bad = Recording(rec.dt, dict(rec.channels), dict(rec.conditions, airspeed=20.0), {}, "rec")
    with pytest.raises(ConditionMismatch, match="airspeed 20 m/s.*25.7"):
        check_conditions(bad, cfg)
    bad = Recording(rec.dt, dict(rec.channels), dict(rec.conditions, dof_mode="coupled"), {}, "rec")
    with pytest.raises(ConditionMismatch, match="dof_mode coupled.*plunge_only"):
        check_conditions(bad, cfg)
    # a pitch channel that moves while the model locks pitch
    ch = dict(rec.channels)
    ch["rvdt_pitch"] = ch["rvdt_pitch"] + 1e-3 * np.sin(2 * np.pi * 4.3 * rec.t)
    bad = Recording(rec.dt, ch, {}, {}, "rec")
    with pytest.raises(ConditionMismatch, match="rvdt_pitch moves"):
        check_conditions(bad, cfg)
    short = rec.segment(0, 800)
    with pytest.raises(ConditionMismatch, match="at least"):
        check_conditions(short, cfg)


def test_cli_reports_a_mismatch_with_exit_2(control, tmp_path, capsys):
    from store_rig.mismatch.bagio import write_recording

    bag = tmp_path / "bag"
    write_recording(str(bag), control.recording)
    other = SU.load_yaml_config(SU.model_yaml("pitch"), str(tmp_path / "pitch.yaml"))
    rc = cli.main(["diagnose", str(bag), "--model", other["source"]["run_file"], "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "dof_mode plunge_only" in err and "pitch_only" in err

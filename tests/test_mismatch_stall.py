"""Dynamic stall, reduced (the full suite is bench/bench_mismatch_stall.py).

Limit-cycle recordings of the flutter configuration (coupled, theta0 = 12.5 deg above its
critical speed, released from a 12 deg pitch deflection, the ONERA non-linear part on),
written as real MCAP bags and diagnosed from the bag and a nominal model with the stall
removed (linear aerodynamics).  The tool must name the lift stall, estimate its slope, and
its fitted model must reproduce the recorded limit cycle; an airspeed ramp recorded on the
conditions topic must reach the model.
"""
from __future__ import annotations

import numpy as np
import pytest

from store_rig.mismatch import suite_stall as SS
from store_rig.mismatch.bagio import read_recording, write_recording
from store_rig.mismatch.diagnose import diagnose
from store_rig.mismatch.recording import Recording
from store_rig.model.airspeed import AirspeedSchedule
from store_rig.model.config import load_run


def test_airspeed_steps_and_ramps_survive_the_bag(tmp_path):
    """A step, a ramp up and a ramp down written as RunConditions and read back sample by
    sample (ConditionsAirspeed, as the live nodes replay them)."""
    dt, n = 1.0 / 800, 4000
    u = AirspeedSchedule(25.0, dt, [{"t": 0.5, "target": 26.0, "rate": 0.0},
                                    {"t": 1.0, "target": 28.3, "rate": 1.7},
                                    {"t": 3.5, "target": 27.1, "rate": 0.9}]).block(n)
    rng = np.random.default_rng(3)
    rec = Recording(dt, {"gust_probe": rng.standard_normal(n), "rvdt_pitch": rng.standard_normal(n)},
                    {"airspeed": 25.0, "theta0": 0.0, "dof_mode": "pitch_only"}, airspeed=u)
    write_recording(str(tmp_path / "bag"), rec)
    back = read_recording(str(tmp_path / "bag"))
    # rounding only: the ramp is replayed from its first sample at its rate
    np.testing.assert_allclose(back.airspeed, u, rtol=0, atol=1e-9)
    assert back.conditions["airspeed"] == 25.0
    # a constant run carries no series
    const = Recording(dt, dict(rec.channels), dict(rec.conditions))
    write_recording(str(tmp_path / "const"), const)
    assert read_recording(str(tmp_path / "const")).airspeed is None


@pytest.fixture(scope="module")
def lco(tmp_path_factory):
    folder = str(tmp_path_factory.mktemp("lco"))
    case = SS.REDUCED[0]
    bag, model, gen = SS.write_case(case, folder)
    rec = read_recording(bag)
    d = diagnose(rec, load_run(model))
    return case, gen, rec, d


def test_the_recorded_ramp_drives_the_model(lco):
    """The airspeed the model is driven with is the bag's ramp, not the model file's constant
    airspeed (its run section has no schedule)."""
    case, gen, rec, d = lco
    assert load_run(gen.model_path)["run"]["airspeed_schedule"] == []
    np.testing.assert_allclose(d.problem.drive.u, gen.recording.airspeed, rtol=0, atol=1e-9)
    t, target, _ = case.schedule[0]
    assert d.problem.drive.u[0] == case.airspeed and d.problem.drive.u[-1] == pytest.approx(target)
    assert d.problem.spec0.release is not None          # started from the measured deflection


def test_the_lift_stall_is_named_and_estimated(lco):
    case, gen, rec, d = lco
    assert d.findings and d.findings[0].effect.name == "lift_stall", d.verdict
    s = SS.score(gen, d)
    lift = next(p for p in s["parameters"] if p["coef"] == "L")
    k, ek = lift["k_stall"]
    # the suite's criterion (25 %); the error must also be within 4 standard errors (the
    # Monte-Carlo scatter is part of them on a limit cycle, limit_cycle.py)
    assert abs(k / lift["truth_k_stall"] - 1) <= 0.25, lift
    assert 0 < ek and abs(k - lift["truth_k_stall"]) < 4 * ek, lift


def test_the_phase_drift_adds_no_second_term(lco):
    """Only the stall is named, and the status is *found*: the right model's excess is the
    probe-noise phase drift, and a further term's chi^2 drops must exceed 4 x the chi^2
    scatter that drift alone makes (limit_cycle.significant).  Before that rule a plunge-RVDT
    gain (held-out drop 1.5e6) and a pitch-RVDT gain were added on this record."""
    from store_rig.mismatch import limit_cycle as LC

    case, gen, rec, d = lco
    assert [f.effect.name for f in d.findings] == ["lift_stall"], d.verdict
    # the excess is there (the stationary noise model does not hold), and it is the drift's
    assert d.final.result.held.reduced > 2, d.final.result.held.reduced
    assert LC.drift_scale(d.problem, d.final.result) is not None
    assert d.status == "found", d.verdict
    assert "phase drift" in d.verdict


def test_a_real_second_effect_is_still_named(tmp_path):
    """Pitch Coulomb friction beside the stall, 10 x the 6e-5 N m the coupled stationary
    suite finds (suite.py): it lowers the recorded limit cycle from about 10.9 to 9.6 deg, a
    change far beyond the drift's (0.01-0.03 deg rms), so the drift rule must not hide it.
    On a limit cycle of one amplitude and frequency Coulomb friction acts as its describing-
    function equivalent, a viscous pitch damping (4 T / (pi A omega)), which the record cannot
    tell from it (docs/mismatch.md, Limits): a pitch term of either name must be found."""
    truth = 6.0e-4
    case = SS.StallCase("lco_friction", 12.5, 26.3, "linear", duration=8.0, seed=82,
                        extra=(("pitch_coulomb_friction", truth),))
    bag, model, gen = SS.write_case(case, str(tmp_path))
    d = diagnose(read_recording(bag), load_run(model))
    names = {f.effect.name: f for f in d.findings}
    assert "lift_stall" in names, d.verdict
    second = [f for f in d.findings if f.effect.name in ("pitch_coulomb_friction", "damping_error")
              and f.equation == "pitch"]
    assert second, d.verdict
    if second[0].effect.name == "pitch_coulomb_friction":
        assert abs(second[0].parameters["friction_torque"][0] / truth - 1) <= 0.25, second[0].parameters


def test_the_fitted_model_reaches_the_recorded_limit_cycle(lco):
    case, gen, rec, d = lco
    t = SS.lco_table(gen, d)["record"]
    rec_a, rec_f = t["recorded"]["amplitude_deg"], t["recorded"]["frequency_hz"]
    # the linear model cannot oscillate at that amplitude (its equilibrium is stable)
    assert t["nominal"]["amplitude_deg"] < 0.5 * rec_a
    # the fitted model: amplitude within 3 % and frequency within 1 % -- the right model's
    # own prediction differs from the record by the probe-noise phase diffusion only
    # (0.01-0.03 deg rms on ~12 deg), while a k_stall off by the 25 % criterion moves the
    # amplitude by several percent
    assert abs(t["fitted"]["amplitude_deg"] / rec_a - 1) < 0.03, t
    assert abs(t["fitted"]["frequency_hz"] / rec_f - 1) < 0.01, t


def test_a_nominal_that_diverges_is_one_clear_error(tmp_path):
    """A lift stall much harder than the rig's (alpha_s 7.5 deg, k 30 /rad^2) makes the nominal
    model run away on the theta0 = 12.5 deg record: one line naming the problem, no traceback."""
    from store_rig.mismatch.simulate import ConditionMismatch, simulate_nominal

    case = SS.StallCase("diverging", 12.5, 26.3, "off", (("L", 7.5, 30.0),), duration=6.0, seed=74)
    gen = SS.generate(case, str(tmp_path))
    with pytest.raises(ConditionMismatch, match="diverges on this recording"):
        simulate_nominal(gen.recording, load_run(gen.model_path))

"""Concealed-effect suite, reduced (the full one is bench/bench_mismatch.py).

Each case is generated from a fixed seed -- some through scipy's DOP853 on the plant's
right-hand side, not the plant's RK4 -- written as a real MCAP bag (sensor streams and run
conditions only) and diagnosed from that bag and the nominal model file alone.  The tool must
name the right effect first with its parameter within 25 %, say ``none`` on the control and
``unexplained`` for a mismatch outside its library.
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import pytest
import yaml

from store_rig.bag import BagReader
from store_rig.mismatch import suite as SU
from store_rig.mismatch.bagio import read_recording
from store_rig.mismatch.diagnose import diagnose
from store_rig.mismatch.report import to_json
from store_rig.model.config import load_run

REDUCED = ["pitch_friction", "pitch_control", "plunge_gust_harmonic", "plunge_vibration"]


def _check_blind(bag: str, model: str, gen) -> None:
    """Nothing the tool reads holds the effect: no run configuration in the bag, the model
    file is the nominal one (no extra physics, default sensors)."""
    assert BagReader(bag).run_config is None
    doc = yaml.safe_load(open(model))
    assert set(doc) == {"rig", "run", "gust"}
    cfg = load_run(model)
    assert all(v in (0.0, 2.0e-3, 50.0) for v in cfg["rig"]["extra_physics"].values())
    assert all(cfg["sensors"][c]["gain"] == 1.0 and cfg["sensors"][c]["delay"] == 0.0 for c in cfg["sensors"])
    assert gen.case.effect in (None, "out_of_library") or gen.truth["value"] != 0.0
    # not even the file names say which case it is
    for path in (bag, model):
        assert gen.case.name not in path and (gen.case.effect or "none") not in path


@pytest.mark.parametrize("name", REDUCED)
def test_reduced_suite(name, tmp_path):
    case = SU.case(name)
    bag, model, gen = SU.write_case(case, str(tmp_path))
    _check_blind(bag, model, gen)
    rec = read_recording(bag)
    assert rec.n == gen.recording.n
    d = diagnose(rec, load_run(model))
    s = SU.score(gen, d)
    if case.effect is None:
        assert d.status == "none", d.verdict
        assert d.verdict.startswith("none")
        assert to_json(d)["findings"] == []
    elif case.effect == "out_of_library":
        assert d.status == "unexplained", d.verdict
        assert to_json(d)["findings"] == []
        assert "unexplained residual" in d.verdict
    else:
        # concealed: below the noise RMS on every channel it reaches, invisible in an overlay
        for ch, c in gen.concealment.items():
            assert c["ratio"] < 1.0, (ch, c)
            assert c["peak_share"] < 0.03, (ch, c)
        first = d.findings[0]
        assert first.effect.name == case.effect, d.verdict
        assert first.equation == case.equation
        assert s["relative_error"] is not None and s["relative_error"] <= 0.25, s
        # the fit improves on the held-out part and the parameter's uncertainty is finite
        assert first.heldout_nrmse_after < first.heldout_nrmse_before
        v, e, unit = first.parameters[case.primary]
        assert 0 < e < abs(v)


def test_diagnose_cli_on_a_bag(tmp_path):
    """The command end to end in its own process: summary on stdout, JSON of the schema,
    report folder with figures."""
    bag, model, gen = SU.write_case(SU.case("pitch_accel_delay"), str(tmp_path))
    out = tmp_path / "out.json"
    rep = tmp_path / "report"
    p = subprocess.run([sys.executable, "-m", "store_rig.cli", "diagnose", bag, "--model", model,
                        "--json", str(out), "--report", str(rep), "--quiet"],
                       capture_output=True, text=True, timeout=600, env=dict(os.environ))
    assert p.returncode == 0, p.stderr
    assert "Channel accel_pitch" in p.stdout and "NRMSE" in p.stdout
    j = json.loads(out.read_text())
    assert set(j) == {"verdict", "findings", "detection_limits"}
    lims = {(l["effect"], l["equation"]): l for l in j["detection_limits"]}
    assert ("sensor_delay", "sensor:accel_pitch") not in lims          # found, so not a limit
    fr = lims[("pitch_coulomb_friction", "pitch")]
    assert fr["unit"] == "N m" and 0 < fr["value"] < 1e-3
    f = j["findings"][0]
    assert set(f) == {"effect", "equation", "parameters", "evidence", "nrmse_before", "nrmse_after",
                      "heldout_nrmse_before", "heldout_nrmse_after"}
    assert f["effect"] == "sensor_delay" and f["equation"] == "sensor:accel_pitch"
    d = f["parameters"]["delay"]
    assert set(d) == {"value", "stderr", "unit"} and d["unit"] == "s"
    assert abs(d["value"] - 1.25e-3) < 0.25 * 1.25e-3
    for name in ("overlay.png", "residual_state.png", "residual_spectrum.png", "report.md"):
        assert (rep / name).stat().st_size > 1000, name
    assert json.loads((rep / "diagnosis.json").read_text()) == j


def test_detection_limit_is_calibrated(tmp_path):
    """The limit ``diagnose`` reports for pitch friction on a control recording predicts what
    it finds when that friction is put into the same recording (same seed, noise and gust):
    at 0.4 times the limit nothing, at 4 times the limit the friction, named first and within
    25 %; and the limit it reports on the 0.4 x recording is the control's."""
    from store_rig.mismatch.detect import detection_limits
    from store_rig.mismatch.simulate import simulate_nominal

    ctrl = SU.case("pitch_control")
    gen = SU.generate(ctrl, str(tmp_path))
    s1 = simulate_nominal(gen.recording, load_run(gen.model_path))
    lim = next(l for l in detection_limits(s1.problem, s1.nominal) if l.key == "pitch_coulomb_friction@pitch")
    assert lim.kind == "detection" and 1e-7 < lim.value < 1e-4, lim
    for level in (0.4, 4.0):
        c = dataclasses.replace(ctrl, name=f"calibration_x{level:g}", effect="pitch_coulomb_friction",
                                equation="pitch", value=level * lim.value)
        g, d, s = SU.run_case(c, str(tmp_path))
        if level < 1:
            assert d.status == "none", d.verdict
            again = next(l for l in d.limits if l.key == lim.key)
            assert abs(again.value / lim.value - 1) < 0.1, (again.value, lim.value)
            assert "pitch_coulomb_friction " in d.summary
        else:
            assert s["correct"], (d.verdict, s)

"""``store-rig analyze``: offline identification over bags, JSON schema, bad bags.

The bags here are written directly from the offline pipeline with the project's bag writer
(the recorder's format, read back by the independent ``mcap`` reader inside BagReader); the
live-suite comparison on a real recording is tests/test_ident_live.py.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.bag.decode import _sample_ns
from store_rig.cli import main as cli
from store_rig.ident import OnlineIdentifier
from store_rig.ident.synthetic import feed, sensor_blocks, write_bag
from store_rig.model.config import load_run
from store_rig.offline.compare import offline_message_fields
from store_rig.offline.replay import analyze_bag

LIFT = CONFIG / "runs/identification_lift.yaml"


@pytest.fixture(scope="module")
def lift_cfg():
    return load_run(str(LIFT), {"run": {"duration": 8.0}})


@pytest.fixture(scope="module")
def lift_bag(tmp_path_factory, lift_cfg):
    return write_bag(tmp_path_factory.mktemp("bags") / "lift", lift_cfg)


def _live_results(cfg, perturb=None):
    """The messages the node would have published for cfg's run: (topic, stamp, fields)."""
    reps = feed(OnlineIdentifier(cfg), sensor_blocks(cfg))
    out = []
    fs = cfg["run"]["sample_rate"]
    for rep in reps:
        for res in rep.methods.values():
            f = offline_message_fields(rep, res)
            f = {k: (np.array(v, dtype=float) if isinstance(v, np.ndarray) else v) for k, v in f.items()}
            out.append(("/identification/lift", _sample_ns(rep.k1, fs), f))
    if perturb is not None:
        perturb(out)
    return reps, out


def test_analyze_gives_the_in_memory_results(lift_cfg, lift_bag):
    ref = feed(OnlineIdentifier(lift_cfg), sensor_blocks(lift_cfg))
    a = analyze_bag(lift_bag)
    assert a.coefficient == "L" and not a.problems
    assert len(a.reports) == len(ref) > 20
    for x, y in zip(a.reports, ref):
        assert (x.k0, x.k1, x.reason) == (y.k0, y.k1, y.reason)
        for m in x.methods:
            np.testing.assert_array_equal(x.methods[m].values, y.methods[m].values)
            np.testing.assert_array_equal(x.methods[m].stderr, y.methods[m].stderr)
    assert a.comparison is None          # no live results in this bag
    assert a.lco_channel == "rvdt_plunge" and a.lco_reports
    assert a.data_seconds == pytest.approx(8.0)


def test_live_results_equal_and_a_difference_is_found(tmp_path, lift_cfg):
    reps, live = _live_results(lift_cfg)
    a = analyze_bag(write_bag(tmp_path / "same", lift_cfg, results=live))
    c = a.comparison
    assert c["equal"] and c["matched"] == c["messages_live"] == 2 * len(reps) and c["max_rel_diff"] == 0.0

    def nudge(out):
        for _topic, _stamp, f in out:
            if f["valid"] and f["method"] == "output_error":
                f["values"] = f["values"] * (1 + 1e-6)
                return

    _, live2 = _live_results(lift_cfg, nudge)
    c2 = analyze_bag(write_bag(tmp_path / "nudged", lift_cfg, results=live2)).comparison
    assert not c2["equal"]
    assert c2["max_rel_diff"] == pytest.approx(1e-6, rel=1e-3)
    assert [m["field"] for m in c2["mismatches"]] == ["values"]


def test_cli_json_document(tmp_path, lift_bag, capsys):
    out = tmp_path / "a.json"
    assert cli(["analyze", lift_bag, "--json", str(out), "--cycles"]) == 0
    text = capsys.readouterr().out
    assert "identification of C_L" in text and "x real time" in text
    doc = json.loads(out.read_text())
    assert doc["schema"] == "store_rig.analyze/1"
    assert doc["run"]["dof_mode"] == "plunge_only"
    (run,) = doc["runs"]
    assert run["coefficient"] == "L" and run["moment"] is None
    for method in ("lsp_seed000", "output_error"):
        coeffs = run["lift"][method]["coefficients"]
        assert set(coeffs) == {"lambda", "delta", "s"}
        assert all(isinstance(coeffs[k]["value"], float) and coeffs[k]["stderr"] > 0 for k in coeffs)
    assert doc["identification"]["cycles"]["valid"]["output_error"] > 10
    assert doc["identification"]["per_cycle"][5]["methods"]["output_error"]["valid"] in (True, False)
    assert isinstance(doc["ck"], list) and doc["ck"] and {"k", "gain", "gain_sigma", "phase_deg",
                                                           "theodorsen"} <= set(doc["ck"][0])
    assert doc["lco"]["channel"] == "rvdt_plunge" and doc["lco"]["events"]
    assert {"t", "airspeed", "amplitude_peak", "frequency_hz", "class"} <= set(doc["lco"]["events"][0])
    assert doc["flutter_speed"]["value"] is None
    assert doc["live_comparison"]["identification"] is None
    assert doc["timing"]["speed_x_real_time"] > 0
    # --json without a file prints the document alone on stdout
    assert cli(["analyze", lift_bag, "--json", "--no-lco"]) == 0
    assert json.loads(capsys.readouterr().out)["lco"] is None


def test_bag_without_the_needed_topics(tmp_path, lift_cfg, capsys):
    bag = write_bag(tmp_path / "noacc", lift_cfg, drop_topics=("/sensors/accel_plunge",))
    assert cli(["analyze", bag, "--json", str(tmp_path / "x.json")]) == 0
    doc = json.loads((tmp_path / "x.json").read_text())
    assert doc["identification"] is None and doc["runs"] == []
    assert any("/sensors/accel_plunge" in p and "skipped" in p for p in doc["problems"])
    assert doc["lco"] is not None and doc["lco"]["reports"] > 0        # what is there still runs
    capsys.readouterr()
    none = write_bag(tmp_path / "nosensors", lift_cfg,
                     drop_topics=tuple("/sensors/" + c for c in ("rvdt_plunge", "rvdt_pitch", "accel_plunge",
                                                                 "accel_pitch", "gust_probe")))
    assert cli(["analyze", none]) == 2
    err = capsys.readouterr().err
    assert "nothing to analyse" in err and "/sensors/accel_plunge" in err


def test_bag_without_run_configuration_or_not_a_bag(tmp_path, lift_cfg, capsys):
    bag = write_bag(tmp_path / "nocfg", lift_cfg, run_config=False)
    assert cli(["analyze", bag]) == 2
    assert "holds no run configuration" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert cli(["analyze", str(junk)]) == 2
    assert "not an MCAP file" in capsys.readouterr().err
    assert cli(["analyze", str(tmp_path / "missing")]) == 2


def test_damaged_bag_reports_the_damage_and_keeps_the_rest(tmp_path, lift_cfg):
    blks = sensor_blocks(lift_cfg)
    hit = [i for i, b in enumerate(blks) if b.channel == "accel_plunge" and b.first_sample in (2400, 4800)]
    blks[hit[0]].samples = blks[hit[0]].samples.copy()
    blks[hit[0]].samples[3] = np.inf
    del blks[hit[1]]                                     # a lost block: gap
    doc = analyze_bag(write_bag(tmp_path / "damaged", lift_cfg, blks)).to_json()
    ev = {(e["channel"], e["cause"]) for e in doc["identification"]["data_events"]}
    assert {("accel_plunge", "nan"), ("accel_plunge", "gap")} <= ev
    assert doc["identification"]["cycles"]["invalid_reasons"].get("missing data", 0) >= 2
    assert doc["identification"]["cycles"]["valid"]["lsp_seed000"] >= 15
    assert doc["runs"] and doc["runs"][0]["lift"]["output_error"]["cycles"] > 0


def test_sweep_bag_gives_c_of_k_points_and_a_bode_plot(tmp_path):
    cfg = load_run(str(CONFIG / "runs/sweep_ck.yaml"), {"run": {"duration": 24.0},
                                                         "gust": {"sweep": [{"frequency": 3.0, "duration": 8.0},
                                                                            {"frequency": 4.29, "duration": 8.0},
                                                                            {"frequency": 6.0, "duration": 8.0}]}})
    bag = write_bag(tmp_path / "sweep", cfg)
    png = tmp_path / "bode.png"
    assert cli(["analyze", bag, "--json", str(tmp_path / "s.json"), "--bode", str(png), "--no-lco"]) == 0
    doc = json.loads((tmp_path / "s.json").read_text())
    freqs = [p["frequency_hz"] for p in doc["ck"]]
    assert len(freqs) == 3 and freqs == pytest.approx([3.0, 4.29, 6.0], rel=0.01)
    for p in doc["ck"]:
        on = p["onera_configured"]
        assert abs(p["gain"] - on["gain"]) < 3 * p["gain_sigma"]
        assert abs(p["phase_deg"] - on["phase_deg"]) < 3 * p["phase_sigma_deg"]
        assert p["k"] == pytest.approx(math.pi * p["frequency_hz"] * 0.268 / 25.7, rel=1e-9)
    assert png.stat().st_size > 10_000


def test_results_do_not_depend_on_where_the_conditions_were_recorded(tmp_path):
    """Airspeed steps whose RunConditions the recorder wrote 0.3 s (six blocks) after the
    sensor blocks they govern give the same identification and LCO reports as in order:
    conditions take effect by sample, not by their place in the file."""
    cfg = load_run(str(LIFT), {"run": {"duration": 8.0, "airspeed_schedule": [
        {"t": 2.5, "target": 24.0, "rate": 0.0}, {"t": 5.0, "target": 25.0, "rate": 2.0}]}})
    a = analyze_bag(write_bag(tmp_path / "in_order", cfg))
    b = analyze_bag(write_bag(tmp_path / "late", cfg, conditions_delay_s=0.3))
    assert len(a.lco_reports) > 10 and len(a.reports) > 5
    u_a = [r.airspeed for r in a.lco_reports]
    assert {round(u, 6) for u in u_a if math.isfinite(u)} >= {25.7, 24.0}      # both steps were seen
    assert u_a == [r.airspeed for r in b.lco_reports]
    assert [(r.k1, r.airspeed) for r in a.reports] == [(r.k1, r.airspeed) for r in b.reports]

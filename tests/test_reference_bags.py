"""The committed reference bags, re-read and re-analysed.

``bags/reference/`` holds three small recordings made through the real node suite in
sim-time lockstep (``scripts/record_reference_bags.py``): the lift and moment identification
runs with the live ``online_identifier`` (and the ``lco_detector`` on the moment run), and a
coupled run at theta0 = 10 deg above the flutter speed with the live ``lco_detector``.

- An independent reader (``mcap`` + ``mcap_ros2``) finds every topic of ``metadata.yaml``
  with its count, and gap-free sensor blocks.
- ``store-rig analyze`` (a real process) reproduces every result the nodes published live
  into the bag, within the tolerance ``--live-tolerance auto`` picks: exact on a machine like
  the recording one (the bag's ``store_rig.recording_host``), else the cross-machine bounds
  of ``store_rig.ident.live_tolerance`` (compiled kernels and BLAS round differently on
  another CPU; measured on an AMD EPYC against bags recorded elsewhere: up to 2.2e-5
  relative, 0.0017 of the bounds).  On the recording machine a deliberate change of the
  estimators' numerics makes this fail until the bags are recorded again.
- A moment run recorded here through the node suite and analysed at once: live and offline
  bit-identical (``exact``), its log times in file order; a copy with the live results
  nudged by 1e-5 relative (rounding on another CPU) passes the cross-machine bounds and not
  the exact ones, a copy nudged by 0.05 standard errors (a real difference) passes neither.
- The physics in them: the output-error coefficients within 3.5 standard errors of the
  configured truth (with standard errors small enough to mean something); the limit cycle
  of the flutter configuration at the amplitude and frequency the model gives.
"""
from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO, domain_env
from store_rig.ident.live_tolerance import CROSS_MACHINE, EXACT
from store_rig.offline.compare import live_tolerance_for
from store_rig.offline.replay import analyze_bag
from store_rig.ros import names
from test_log_order import assert_ordered

REFERENCE = REPO / "bags" / "reference"
BAGS = ("identification_lift", "identification_moment", "flutter_lco_theta10")


def _bag(name: str) -> Path:
    path = REFERENCE / name
    if not (path / "metadata.yaml").is_file():
        pytest.fail(f"{path} is missing: the reference bags are committed (scripts/record_reference_bags.py)")
    return path


@pytest.mark.parametrize("name", BAGS)
def test_independent_reader_sees_every_topic_and_gap_free_blocks(name):
    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = _bag(name)
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    expected = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    (mcap_name,) = meta["relative_file_paths"]
    sensors = names.BagTopics.of(expected).sensor_prefix      # under the namespace the run had
    counts: dict = {}
    first_samples: dict = {}
    with open(bag / mcap_name, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        channels = {c.topic for c in reader.get_summary().channels.values()}
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic.startswith(sensors):
                first_samples.setdefault(channel.topic, []).append((msg.first_sample, len(msg.samples)))
    # a topic listed with no message (a command topic nobody used) is a channel without messages
    assert counts == {t: n for t, n in expected.items() if n}
    assert channels == set(expected)
    assert meta["message_count"] == sum(expected.values())
    assert len(first_samples) >= 3
    for topic, blocks in first_samples.items():
        ends = [k + n for k, n in blocks[:-1]]
        assert [k for k, _ in blocks[1:]] == ends, f"{topic}: blocks not contiguous"
        assert blocks[0][0] == 0


def test_analyze_command_reproduces_the_live_identification(tmp_path):
    bag = _bag("identification_moment")
    out = tmp_path / "a.json"
    r = subprocess.run([sys.executable, "-m", "store_rig.cli", "analyze", str(bag), "--json", str(out),
                        "--require-live-equal"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads(out.read_text())
    ident = doc["live_comparison"]["identification"]
    assert ident["equal"] and ident["matched"] == ident["messages_live"] >= 100
    assert doc["live_comparison"]["lco"]["equal"]


@pytest.mark.parametrize("name", BAGS)
def test_live_results_in_the_bag_equal_analyze(name):
    a = analyze_bag(_bag(name))
    policy = live_tolerance_for(_bag(name) / f"{name}_0.mcap")
    assert policy.name in ("exact", "cross-machine"), policy
    if name.startswith("identification"):
        c = a.comparison
        assert c is not None and c["equal"], json.dumps((c or {}).get("mismatches", [])[:3], default=str)
        assert c["tolerance_policy"]["name"] == policy.name, (c["tolerance_policy"], policy)
        assert c["matched"] == c["messages_live"] == 2 * len(a.reports)
        if policy.name == "exact":
            assert c["max_rel_diff"] == 0.0
    if name != "identification_lift":
        lc = a.lco_comparison
        assert lc is not None and lc["equal"] and lc["matched"] == lc["messages_live"] == len(a.lco_reports) > 30


@pytest.mark.parametrize("name, coefficient, rel_stderr_max", [
    ("identification_lift", "lift", 0.10), ("identification_moment", "moment", 0.05)])
def test_output_error_coefficients_cover_the_configured_truth(name, coefficient, rel_stderr_max):
    from store_rig.model.params import rig_params

    a = analyze_bag(_bag(name), lco=False)
    rp = rig_params(a.cfg)
    z = "L" if coefficient == "lift" else "M"
    truth = {"lambda": getattr(rp, f"lambda_{z}"), "delta": getattr(rp, f"delta_{z}"), "s": getattr(rp, f"s_{z}")}
    (run,) = a.to_json()["runs"]
    got = run[coefficient]["output_error"]["coefficients"]
    for k, true in truth.items():
        v, se = got[k]["value"], got[k]["stderr"]
        assert se / abs(true) < rel_stderr_max, (k, v, se)
        assert abs(v - true) < 3.5 * se, f"{name} {k}: {v:.4g} +- {se:.2g}, configured {true:.4g}"


def test_flutter_bag_holds_the_limit_cycle_of_the_model():
    a = analyze_bag(_bag("flutter_lco_theta10"))
    labels = [r.classification for r in a.lco_reports]
    assert "limit_cycle" in labels
    first = labels.index("limit_cycle")
    assert all(lab == "limit_cycle" for lab in labels[first:]), labels[first:]
    assert first * 1.0 / len(labels) < 0.5                  # established within the first half
    last = a.lco_reports[-1]
    assert 14.0 < math.degrees(last.amplitude_peak) < 17.0  # model: about 15.6 deg
    assert 1.4 < last.frequencies[0] < 1.8                  # about 1.59 Hz


def test_gust_driven_identification_run_is_forced_not_an_lco():
    """The moment run's steady response at the 6.2 Hz gust: the live detector called it
    "forced" (locked to the gust probe), and no report of the run is an alarm."""
    a = analyze_bag(_bag("identification_moment"))
    labels = [m.label for m in a.live_lco]
    assert labels.count("forced") > len(labels) / 2
    assert not any(r.alarm for r in a.lco_reports), {r.classification for r in a.lco_reports}


# -- recorded here, analysed at once ------------------------------------------------------
def _recorder_script():
    spec = importlib.util.spec_from_file_location("record_reference_bags", REPO / "scripts" / "record_reference_bags.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod             # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def fresh_moment(tmp_path_factory):
    """The moment reference run (identifier + detector live), 4 s, recorded on this machine."""
    rr = _recorder_script()
    (ref,) = [r for r in rr.REFERENCES if r.name == "identification_moment"]
    tmp = tmp_path_factory.mktemp("fresh")
    with domain_env(tmp) as env:
        return rr.record(ref, env, out=tmp / "bags", duration=4.0)


def test_recorded_here_live_equals_analyze_bit_for_bit(fresh_moment, tmp_path):
    out = tmp_path / "a.json"
    r = subprocess.run([sys.executable, "-m", "store_rig.cli", "analyze", str(fresh_moment), "--json", str(out),
                        "--require-live-equal"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    c = json.loads(out.read_text())["live_comparison"]
    ident, lco = c["identification"], c["lco"]
    assert ident["tolerance_policy"]["name"] == "exact", ident["tolerance_policy"]   # auto: same machine
    assert ident["equal"] and ident["max_rel_diff"] == 0.0 and ident["matched"] == ident["messages_live"] >= 20
    assert lco["equal"] and lco["max_rel_diff"] == 0.0 and lco["matched"] == lco["messages_live"] > 0
    # every result the nodes published is in the bag, the first ones included (the recorder
    # subscribes to the result topics before it lets the run start)
    assert ident["offline_only"] == 0 and ident["messages_live"] == ident["messages_offline"], ident
    assert lco["messages_live"] == lco["reports_offline"], lco
    assert_ordered(fresh_moment)


def _nudged_copy(src: Path, dst: Path, nudge) -> int:
    """Copy of bag ``src`` with every valid live AeroCoefficients message changed by ``nudge(msg)``."""
    from rclpy.serialization import deserialize_message, serialize_message

    from store_rig.bag import BagReader, BagWriter
    from store_rig.bag.reader import ros_message_class

    reader = BagReader(src)
    n = 0
    with BagWriter(dst, run_config=reader.run_config) as w:
        for name, ti in reader.topics.items():
            w.add_topic(name, ti.type, ti.offered_qos, ti.type_hash, schema_text=ti.schema_text)
        for m in reader.messages():
            data = m.data
            if m.type == "store_rig_msgs/msg/AeroCoefficients":
                msg = deserialize_message(data, ros_message_class(m.type))
                if msg.valid:
                    nudge(msg)
                    data, n = serialize_message(msg), n + 1
            w.write(m.topic, data, m.log_time, m.publish_time, m.sequence)
    return n


def test_cross_machine_bounds_accept_rounding_and_reject_a_real_difference(fresh_moment, tmp_path):
    def rounding(msg):          # what another CPU's rounding did to the reference bags, 1e-5
        msg.values = [v * (1 + 1e-5) for v in msg.values]
        msg.stderr = [v * (1 - 1e-5) for v in msg.stderr]
        msg.loop_simulated = [v * (1 + 1e-5) for v in msg.loop_simulated]

    def real(msg):              # 0.05 standard errors: small, but not rounding
        msg.values = [v + 0.05 * se for v, se in zip(msg.values, msg.stderr)]

    rounded, shifted = tmp_path / "rounded", tmp_path / "shifted"
    assert _nudged_copy(fresh_moment, rounded, rounding) >= 10
    assert _nudged_copy(fresh_moment, shifted, real) >= 10
    assert live_tolerance_for(rounded / "rounded_0.mcap").name == "cross-machine"   # no host record
    c = analyze_bag(rounded, lco=False).comparison
    assert c["equal"] and 5e-6 < c["max_rel_diff"] < 2e-5, c["max_rel_diff"]
    assert not analyze_bag(rounded, lco=False, tolerance=EXACT).comparison["equal"]
    c = analyze_bag(shifted, lco=False, tolerance=CROSS_MACHINE).comparison
    assert not c["equal"] and {m["field"] for m in c["mismatches"]} == {"values"}

"""The committed reference bags, re-read and re-analysed.

``bags/reference/`` holds three small recordings made through the real node suite in
sim-time lockstep (``scripts/record_reference_bags.py``): the lift and moment identification
runs with the live ``online_identifier`` (and the ``lco_detector`` on the moment run), and a
coupled run at theta0 = 10 deg above the flutter speed with the live ``lco_detector``.

- An independent reader (``mcap`` + ``mcap_ros2``) finds every topic of ``metadata.yaml``
  with its count, and gap-free sensor blocks.
- ``store-rig analyze`` (a real process) reproduces every result the nodes published live
  into the bag; a deliberate change of the estimators' numerics makes this fail until the
  bags are recorded again.
- The physics in them: the output-error coefficients within 3.5 standard errors of the
  configured truth (with standard errors small enough to mean something); the limit cycle
  of the flutter configuration at the amplitude and frequency the model gives.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from store_rig.ident.replay import analyze_bag
from store_rig.ros import names

from conftest import REPO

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
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic.startswith(sensors):
                first_samples.setdefault(channel.topic, []).append((msg.first_sample, len(msg.samples)))
    assert counts == expected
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
    if name.startswith("identification"):
        c = a.comparison
        assert c is not None and c["equal"], json.dumps((c or {}).get("mismatches", [])[:3], default=str)
        assert c["max_rel_diff"] <= 1e-9 and c["matched"] == c["messages_live"] == 2 * len(a.reports)
    if name != "identification_lift":
        lc = a.lco_comparison
        assert lc is not None and lc["equal"] and lc["matched"] == lc["messages_live"] == len(a.lco_reports) > 30


@pytest.mark.parametrize("name, coefficient, rel_stderr_max", [
    ("identification_lift", "lift", 0.10), ("identification_moment", "moment", 0.05)])
def test_output_error_coefficients_cover_the_configured_truth(name, coefficient, rel_stderr_max):
    from store_rig.params import rig_params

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

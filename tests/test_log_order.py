"""Every bag the project writes has log times non-decreasing in file order, as rosbag2 writes
them, so strict-order readers (``mcap doctor --strict-message-order``, readers that merge by
file order) accept it.

The check reads the MCAP records in file order with the independent ``mcap`` stream reader
(chunks decompressed in place, messages in the order they are stored), never sorted:
:func:`file_order_log_times`.  Covered: the committed reference bags (recorded through the
node suite), a recorder's bag in sim time (header stamps, reordered by the recorder) and in
real time, ``store-rig import-csv`` output, the synthetic bags of
``store_rig.ident.synthetic.write_bag`` (conditions recorded late, live results) and
``store_rig.mismatch.bagio.write_recording``, and what ``info --recover`` writes.  That the
check can fail is shown on a bag written out of order on purpose.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import REPO
from conftest_bag import bag_env, cdr, store_rig  # noqa: F401  (bag_env: fixture)

REFERENCE = REPO / "bags" / "reference"


def file_order_log_times(bag) -> list[tuple[int, int]]:
    """(channel id, log time) of every message of the bag's .mcap, in file order."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    (mcap,) = sorted(p for p in bag.iterdir() if p.suffix == ".mcap")
    with open(mcap, "rb") as f:
        return [(r.channel_id, r.log_time) for r in StreamReader(f).records if isinstance(r, Message)]


def assert_ordered(bag) -> int:
    """Fail naming the first message whose log time is before the latest one; returns the count."""
    times = file_order_log_times(bag)
    assert times, f"{bag}: no messages"
    latest = -math.inf
    for i, (channel, t) in enumerate(times):
        assert t >= latest, (f"{bag}: message {i} (channel {channel}) has log time {t} ns, "
                             f"less than the latest log time {latest} ns before it")
        latest = t
    return len(times)


def test_the_check_finds_a_bag_written_out_of_order(tmp_path):
    from store_rig.bag import BagWriter

    with BagWriter(tmp_path / "unordered") as w:
        w.add_topic("/a", "std_msgs/msg/String")
        for t in (10, 30, 20):
            w.write("/a", cdr("std_msgs/msg/String", data=str(t)), t)
    with pytest.raises(AssertionError, match="log time 20 ns, less than the latest log time 30"):
        assert_ordered(tmp_path / "unordered")


@pytest.mark.parametrize("name", ("identification_lift", "identification_moment", "flutter_lco_theta10"))
def test_reference_bags_are_in_log_time_order(name):
    """Fails for bags recorded before the recorder kept the order: re-record them
    (scripts/record_reference_bags.py)."""
    assert_ordered(REFERENCE / name)


def test_synthetic_bags_are_in_log_time_order(tmp_path):
    from store_rig.bag.decode import _sample_ns
    from store_rig.ident import OnlineIdentifier
    from store_rig.ident.synthetic import feed, sensor_blocks, write_bag
    from store_rig.mismatch.bagio import write_recording
    from store_rig.mismatch.recording import Recording
    from store_rig.model.config import load_run
    from store_rig.offline.compare import offline_message_fields

    cfg = load_run(REPO / "config" / "runs" / "identification_lift.yaml", {"run": {"duration": 4.0}})
    reports = feed(OnlineIdentifier(cfg), sensor_blocks(cfg))
    live = [("/identification/lift", _sample_ns(rep.k1, 800.0), offline_message_fields(rep, res))
            for rep in reports for res in rep.methods.values()]
    assert live
    assert assert_ordered(Path(write_bag(tmp_path / "late", cfg, conditions_delay_s=0.5, results=live))) > 100
    n = 1600
    rec = Recording(dt=1 / 800, channels={"rvdt_pitch": 1e-3 * np.sin(np.arange(n) / 40),
                                          "gust_probe": np.cos(np.arange(n) / 40)},
                    conditions={"airspeed": 25.7, "theta0": 0.0, "dof_mode": "pitch_only"})
    write_recording(tmp_path / "recording", rec)
    assert assert_ordered(tmp_path / "recording") == 1 + 2 * n // 40


def test_import_csv_bag_is_in_log_time_order(tmp_path):
    from store_rig import cli

    t = np.arange(2000) / 800
    csv = tmp_path / "run.csv"
    csv.write_text("t,h,alpha_g\n" + "".join(f"{ti:.7f},{1e-3 * math.sin(27 * ti):.9g},"
                                             f"{0.017 * math.sin(27 * ti):.9g}\n" for ti in t))
    out = tmp_path / "bag"
    rig = os.path.join(REPO, "config", "rig_identification.yaml")
    assert cli.main(["import-csv", str(csv), "--airspeed", "25.7", "--theta0", "0", "--mode", "plunge",
                     "--config", rig, "-o", str(out)]) == 0
    assert assert_ordered(out) > 50


def test_recovered_bag_is_in_log_time_order(tmp_path, bag_env):  # noqa: F811  (fixture)
    """``info --recover`` copies in log-time order (a truncated sim-time bag as input)."""
    from store_rig.ident.synthetic import write_bag
    from store_rig.model.config import load_run

    cfg = load_run(REPO / "config" / "runs" / "identification_lift.yaml", {"run": {"duration": 20.0}})
    bag = Path(write_bag(tmp_path / "whole", cfg))
    (mcap,) = [p for p in bag.iterdir() if p.suffix == ".mcap"]
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])                  # as a killed recorder leaves it
    r = store_rig("info", bag, "--recover", tmp_path / "fixed", env=bag_env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert assert_ordered(tmp_path / "fixed") > 0

"""Run namespaces and ids, a bag's namespace found by topic suffix, and the one-run check of
a bag (:mod:`store_rig.ros.names`, :mod:`store_rig.bag.runs`) -- no DDS."""
from __future__ import annotations

import pytest

from conftest import CONFIG
from store_rig import cli
from store_rig.bag import BagReader, BagWriter, runs
from store_rig.bag.info import bag_info
from store_rig.errors import UserError
from store_rig.ros import names
from store_rig.util.cdr import CdrWriter

GUST = "store_rig_msgs/msg/GustState"
COND = "store_rig_msgs/msg/RunConditions"


def _gust(k0: int, n: int = 40) -> bytes:
    w = CdrWriter()
    w.header(k0 * 1_250_000, "")
    w.prim("Q", 8, k0)
    w.prim("d", 8, 1 / 800)
    for _ in range(3):
        w.f64_sequence([0.0] * n)
    w.prim("d", 8, 4.29)
    w.prim("d", 8, 0.017)
    return w.data()


def _conditions(run_id: str | None) -> bytes:
    """RunConditions; ``None``: as bags before the run_id field (ends after configuration)."""
    w = CdrWriter()
    w.header(0, "")
    for v in (25.7, 25.7, 0.0, 0.0, 1.225):
        w.prim("d", 8, v)
    w.prim("B", 1, 0)
    w.string("unsteady")
    w.string("identification_lift")
    if run_id is not None:
        w.string(run_id)
    return w.data()


def test_namespace_validated_and_normalised():
    assert names.namespace("rig1") == "/rig1"
    assert names.namespace("/a/b/") == "/a/b"
    assert names.namespace("/") == "/"
    for bad in ("rig-1", "1rig", "/a//b", "a b"):
        with pytest.raises(UserError, match="not a valid ROS name token"):
            names.namespace(bad)


def test_run_ids_are_valid_names_and_differ_per_process(monkeypatch):
    a = names.new_run_id("identification_lift")
    assert names.namespace(a) == "/" + a and a.startswith("identification_lift_")
    monkeypatch.setattr(names.os, "getpid", lambda: 1)
    assert names.new_run_id("identification_lift") != a


def test_bag_namespace_by_suffix_and_two_namespaces_refused():
    assert names.bag_namespace(["/store_plant/state", "/sensors/rvdt_pitch", "/clock", "/diagnostics"]) == ""
    assert names.bag_namespace(["/r/x/store_plant/conditions", "/r/x/sensors/rvdt_pitch", "/r/x/clock"]) == "/r/x"
    with pytest.raises(UserError, match=r"several runs, in namespaces /a, /b"):
        names.bag_namespace(["/a/store_plant/state", "/b/sensors/rvdt_pitch"], "bag")
    t = names.BagTopics.of(["/rig1/sensors/rvdt_pitch"])
    assert t.sensor("rvdt_pitch") == "/rig1/sensors/rvdt_pitch" and t.name(names.LCO_STATUS) == "/rig1/lco/status"


def test_run_check_reads_first_sample_and_run_id():
    assert runs.first_sample(_gust(1240)) == 1240
    assert runs.run_id(_conditions("run_a")) == "run_a"
    assert runs.run_id(_conditions(None)) == ""          # a bag from before the field
    rc = runs.RunCheck()
    for k in range(5):
        rc.add("/g", GUST, _gust(40 * k))
    rc.add("/c", COND, _conditions("run_a"))
    rc.add("/c", COND, _conditions(None))
    assert rc.problems == []
    rc.add("/g", GUST, _gust(80))                        # a second run's block, behind the stream
    rc.add("/c", COND, _conditions("run_b"))
    assert len(rc.problems) == 2
    assert "/g: 1 blocks repeat or go back in first_sample (the first at sample 80 after 160)" in rc.problems[0]
    assert "2 runs: run_a (/c), run_b (/c)" in rc.problems[1]


@pytest.mark.parametrize("mixed", [False, True])
def test_info_says_mixed_for_a_bag_of_two_runs(tmp_path, mixed, capsys):
    bag = tmp_path / "b"
    with BagWriter(bag) as w:
        w.add_topic("/store_plant/conditions", COND)
        w.add_topic("/gust_generator/gust", GUST)
        w.write("/store_plant/conditions", _conditions("run_a"), 0)
        for k in range(4):
            w.write("/gust_generator/gust", _gust(40 * k), k * 50_000_000)
        if mixed:   # a second run starting later on the same topic
            w.write("/store_plant/conditions", _conditions("run_b"), 1)
            w.write("/gust_generator/gust", _gust(0), 160_000_000)
    info = bag_info(bag)
    assert info.integrity == ("mixed" if mixed else "ok"), info.integrity_detail
    assert bool(runs.check(BagReader(bag))) == mixed
    assert cli.main(["info", str(bag), "--strict"]) == (1 if mixed else 0)
    out = capsys.readouterr().out
    assert ("Integrity:      MIXED: more than one run in the bag" in out) == mixed


def test_launch_refuses_a_bad_namespace_in_one_line(capsys):
    assert cli.main(["launch", str(CONFIG / "runs" / "identification_lift.yaml"), "--namespace", "rig-1",
                     "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["store-rig launch: error: --namespace 'rig-1': 'rig-1' is not a valid ROS name token "
                   "(letters, digits and _, not starting with a digit)"]

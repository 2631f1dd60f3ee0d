"""A campaign in one command: ``store-rig diagnose`` and ``analyze`` over many bags.

Real MCAP bags (two 8 s pitch recordings at the identification gust, of the concealed-effect
suite: a control and one with bearing friction below the noise; the committed reference bags for ``analyze``) and a bad bag among them;
the commands run as processes, in parallel on local processes and on a Dask cluster started
here on 127.0.0.1.  The bad bag must get its one-line error in the table and a non-zero exit
while the others are still done, with the same answers as each bag diagnosed alone.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from store_rig.mismatch import suite as S

CLI = [sys.executable, "-m", "store_rig.cli"]
REFERENCE = Path(__file__).resolve().parent.parent / "bags" / "reference"


def _cli(*args, timeout=600):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("campaign")
    runs = tmp / "runs"
    cases = [S._c("control", "pitch", None, None, 0.0, "rk4", 41, gust="identification", duration=8.0),
             S._c("friction", "pitch", "pitch_coulomb_friction", "pitch", 4e-5, "rk4", 42,
                  gust="identification", duration=8.0)]
    bags, model = [], None
    for c in cases:
        bag, m, _ = S.write_case(c, str(runs))
        bags.append(bag)
        model = model or m
    bad = tmp / "bad_bag"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("not a bag\n")
    return tmp, runs, bags, model, bad


def _table_rows(stdout: str) -> list[str]:
    return [ln for ln in stdout.splitlines() if ln.startswith("rec_") or ln.startswith("bad_bag")]


def test_many_bags_local_processes_bad_bag_reported(campaign):
    tmp, _, bags, model, bad = campaign
    r = _cli("diagnose", bags[0], bad, bags[1], "--model", model, "--quiet", "--jobs", "2",
             "--json", tmp / "all.json", "--report", tmp / "rep")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stdout + r.stderr
    rows = _table_rows(r.stdout)
    assert len(rows) == 3
    assert rows[1].startswith("bad_bag") and "error: " in rows[1] and "metadata.yaml" in rows[1]
    assert "1 of 3 bag(s) could not be diagnosed" in r.stderr
    doc = json.load(open(tmp / "all.json"))
    assert [Path(x["bag"]).name for x in doc["runs"]] == [Path(bags[0]).name, "bad_bag", Path(bags[1]).name]
    assert "error" in doc["runs"][1] and "diagnosis" not in doc["runs"][1]
    control, friction = doc["runs"][0], doc["runs"][2]
    assert control["verdict"].startswith("none:")
    assert "pitch_coulomb_friction" in friction["verdict"]
    assert friction["diagnosis"]["findings"][0]["parameters"]["friction_torque"]["stderr"] > 0
    # each bag's answer is the one it gets alone
    alone = _cli("diagnose", bags[1], "--model", model, "--quiet", "--json", tmp / "alone.json")
    assert alone.returncode == 0, alone.stderr
    assert json.load(open(tmp / "alone.json"))["verdict"] == friction["verdict"]
    index = (tmp / "rep" / "index.html").read_text()
    for name in (Path(bags[0]).name, "bad_bag", Path(bags[1]).name):
        assert name in index
    assert (tmp / "rep" / Path(bags[1]).name / "index.html").exists()


def test_folder_of_bags_on_a_dask_cluster(campaign):
    distributed = pytest.importorskip("distributed")
    tmp, runs, bags, model, _ = campaign
    local = json.load(open(tmp / "all.json")) if (tmp / "all.json").exists() else None
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        r = _cli("diagnose", runs, "--model", model, "--quiet", "--scheduler", cluster.scheduler_address,
                 "--json", tmp / "dask.json")
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.load(open(tmp / "dask.json"))
    assert sorted(Path(x["bag"]).name for x in doc["runs"]) == sorted(Path(b).name for b in bags)
    if local is not None:
        by_name = {Path(x["bag"]).name: x["verdict"] for x in local["runs"] if "verdict" in x}
        for x in doc["runs"]:
            assert x["verdict"] == by_name[Path(x["bag"]).name]


def test_analyze_many_bags(tmp_path):
    bad = tmp_path / "bad_bag"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("not a bag\n")
    r = _cli("analyze", REFERENCE / "identification_moment", bad, REFERENCE / "identification_lift",
             "--jobs", "2", "--json", tmp_path / "a.json")
    assert r.returncode == 2
    assert "Traceback" not in r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert any(ln.startswith("identification_moment") and "equal" in ln and "lambda" in ln for ln in lines)
    assert any(ln.startswith("bad_bag") and "error: " in ln for ln in lines)
    runs = json.load(open(tmp_path / "a.json"))["runs"]
    assert len(runs) == 3 and "error" in runs[1]
    assert runs[0]["identification"]["coefficient"] == "M" and runs[2]["identification"]["coefficient"] == "L"


def test_analyze_json_before_the_bags_reads_every_bag():
    """``--json`` takes an optional FILE: in ``--json bag_a bag_b`` the first bag must not be
    taken as the JSON destination (and overwritten); both are analysed, JSON on stdout."""
    moment, lift = REFERENCE / "identification_moment", REFERENCE / "identification_lift"
    r = _cli("analyze", "--json", moment, lift, "--no-lco", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    runs = json.loads(r.stdout[r.stdout.index("{"):])["runs"]
    assert [Path(x["bag"]).name for x in runs] == ["identification_moment", "identification_lift"]
    assert (moment / "metadata.yaml").is_file()


@pytest.mark.parametrize("args, message", [
    (["{tmp}/no_such_*", "--jobs", "2"], "no bag matches this pattern"),
    (["{tmp}/a", "{tmp}/b", "--jobs", "0"], "--jobs must be >= 1"),
    (["{tmp}"], "neither a bag nor a folder of bags"),
])
def test_bad_campaign_arguments_are_one_line(tmp_path, args, message):
    (tmp_path / "notes.txt").write_text("no bag here\n")
    model = Path(S.CONFIG_DIR) / "runs" / "identification_moment.yaml"
    r = _cli("diagnose", *[a.format(tmp=tmp_path) for a in args], "--model", model)
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and message in err[0], r.stderr


def test_design_test_on_a_control_has_nothing_to_separate(campaign):
    """design-test needs two significant terms; on the control it says so in one line."""
    _, _, bags, model, _ = campaign
    r = _cli("design-test", bags[0], "--model", model, "--quiet", "--out", Path(bags[0]).parent / "x.yaml")
    assert r.returncode == 2
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and "nothing to tell apart" in err[0], r.stderr
    assert not (Path(bags[0]).parent / "x.yaml").exists()

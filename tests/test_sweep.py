"""Sweeps: task layout, identical results in-process, on a local process pool and on a Dask
LocalCluster (bound to 127.0.0.1, started and stopped here), CLI output and bad input."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.commands.flutter import load_analysis_config, rig_for
from store_rig.stability import response, sweep

FIELDS = ("x_final", "window_t", "window_phi_deg", "window_h", "poincare_h", "poincare_phidot")


@pytest.fixture(scope="module")
def cfg():
    return load_analysis_config(str(CONFIG / "rig_flutter.yaml"))


def small_sweep(cfg):
    s = response.ResponseSettings(duration=30.0, window=15.0, perturb_phi_deg=1.0)
    rps = [rig_for(cfg, "quasi_steady", -5.0), rig_for(cfg, "unsteady", 10.0)]
    up_down = sweep.make_branches(rps, [33.0, 35.0, 37.0], s, down=True)
    indep = sweep.make_branches(rps[:1], [34.0, 36.0], s, independent=True)
    return up_down + indep


def assert_identical(a, b):
    assert len(a) == len(b)
    for pa, pb in zip(a, b):
        assert len(pa) == len(pb)
        for x, y in zip(pa, pb):
            assert (x.u, x.aero_model, x.theta0_deg, x.start, x.classification, x.diverged) == \
                (y.u, y.aero_model, y.theta0_deg, y.start, y.classification, y.diverged)
            for f in FIELDS:
                assert np.array_equal(getattr(x, f), getattr(y, f), equal_nan=True), f
            assert x.metrics.keys() == y.metrics.keys()
            for k in x.metrics:
                assert x.metrics[k] == y.metrics[k] or (math.isnan(x.metrics[k]) and math.isnan(y.metrics[k]))


def test_branch_layout(cfg):
    br = small_sweep(cfg)
    assert [b.direction for b in br] == ["up", "down", "up", "down", "independent", "independent"]
    assert br[0].speeds == (33.0, 35.0, 37.0) and br[1].speeds == (37.0, 35.0, 33.0)
    assert [b.speeds for b in br[4:]] == [(34.0,), (36.0,)]


def test_local_pool_and_dask_cluster_give_identical_results(cfg):
    distributed = pytest.importorskip("distributed")
    br = small_sweep(cfg)
    serial = sweep.run(br, workers=1, progress=False)
    pool = sweep.run(br, workers=2, progress=False)
    assert_identical(serial, pool)
    # the down branch starts where the up branch did not: continuation really carries state
    assert [p.start for p in serial[1]] == ["equilibrium", "continued", "continued"]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        dask = sweep.run(br, scheduler=cluster.scheduler_address, progress=False)
    assert_identical(serial, dask)


def test_unreachable_scheduler_is_a_clear_error(cfg):
    from store_rig.errors import UserError

    br = small_sweep(cfg)[:1]
    with pytest.raises(UserError, match="Dask scheduler"):
        sweep.run(br, scheduler="tcp://127.0.0.1:9", progress=False)


def test_cli_sweep_writes_csv_json_png(tmp_path, capsys):
    from store_rig.cli import main

    out = tmp_path / "out"
    rc = main(["sweep", str(CONFIG / "rig_flutter.yaml"), "--u", "33:35:1", "--theta0", "-5",
               "--model", "quasi_steady", "--down", "--duration", "40", "--window", "20",
               "--workers", "2", "--out", str(out), "--no-progress"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "sweep.csv")))
    assert [(r["direction"], float(r["u"])) for r in rows] == \
        [("up", 33.0), ("up", 34.0), ("up", 35.0), ("down", 35.0), ("down", 34.0), ("down", 33.0)]
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["meta"]["mode"] == "up+down" and len(doc["points"]) == 6
    assert (out / "lco_quasi_steady_theta0_m5.png").stat().st_size > 10000
    capsys.readouterr()
    for bad, word in ((["--u", "0:5:1"], "--u"), (["--u", "30:35:1", "--duration", "0"], "--duration"),
                      (["--u", "a:b:c"], "--u"), (["--u", "30:35:1", "--theta0", "45"], "--theta0")):
        assert main(["sweep", str(CONFIG / "rig_flutter.yaml"), *bad, "--out", str(tmp_path / "x")]) == 2
        assert word in capsys.readouterr().err

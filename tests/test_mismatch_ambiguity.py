"""Two answers that fit equally, and the run that tells them apart, end to end.

A pitch-only run at the seed's identification gust (one frequency, 6.2 Hz, 3 % amplitude
wander), 8 s, with Coulomb friction of the pitch bearing (4e-5 N m, below the RVDT noise) is
recorded through the node suite (``store-rig launch``, sim time).  On one frequency at almost
one amplitude the friction and its describing-function equivalent, extra viscous damping,
predict nearly the same response: ``diagnose`` must say ``ambiguous``, give both with their
chi^2 difference and likelihood ratio, and propose a program; ``design-test`` writes that
program as a run file, which is recorded through the node suite with the same hidden
friction and diagnosed: the friction must then be named decisively, by about the separation
the design expected.

Tolerances: the observed score difference Delta of two fitted terms is, for a true term whose
projected prediction differs from the other's by a non-centrality lambda, lambda + 2 d.n
(mean lambda, standard deviation 2 sqrt(lambda), ``mismatch/design.py``; calibrated over seeds
in ``bench/results/ambiguity.md``); the checks allow three standard deviations.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest
import yaml

from conftest import domain_env

pytest.importorskip("rclpy")

from store_rig.mismatch import rank as RK  # noqa: E402
from store_rig.mismatch import suite as S  # noqa: E402
from store_rig.suite.runner import recorder_available  # noqa: E402

FRICTION = 4.0e-5       # N m: ~2.5 x its detection limit on this run, contribution 0.4-0.7 x noise RMS
CLI = [sys.executable, "-m", "store_rig.cli"]


def _cli(*args, env=None, timeout=600):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True, env=env, timeout=timeout)


def _with_friction(run_path, out_path):
    """The run file of the "real" rig: the same run with the friction the model lacks."""
    doc = yaml.safe_load(open(run_path))
    doc["overrides"] = {"rig": {"extra_physics": {"pitch_coulomb_friction": FRICTION}}}
    out_path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out_path


def _record(run_path, bag, env):
    r = _cli("launch", run_path, "--no-progress", "--no-identifier", "--no-detector", "--bag", bag, env=env)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return bag


@pytest.fixture(scope="module")
def ambiguous_run(tmp_path_factory):
    if not recorder_available():
        pytest.skip("recorder node not installed")
    tmp = tmp_path_factory.mktemp("ambiguity")
    doc = S.model_yaml("pitch", 8.0, gust_program="identification", seed=42)
    doc["run"]["mode"] = "sim_time"
    model = tmp / "model.yaml"
    model.write_text(yaml.safe_dump(doc, sort_keys=False))
    with domain_env(tmp) as env:
        bag = _record(_with_friction(model, tmp / "truth.yaml"), tmp / "one_frequency", env)
        yield tmp, model, bag, env


def test_diagnose_reports_ambiguity_and_a_separating_program(ambiguous_run):
    tmp, model, bag, _ = ambiguous_run
    r = _cli("diagnose", bag, "--model", model, "--quiet", "--json", tmp / "d.json", "--report", tmp / "rep")
    assert r.returncode == 0, r.stderr
    doc = json.load(open(tmp / "d.json"))
    assert doc["verdict"].startswith("ambiguous: pitch_coulomb_friction (pitch) or damping_error (pitch)")
    amb = doc["ambiguity"]
    names = {c["effect"] for c in amb["candidates"]}
    assert names == {"pitch_coulomb_friction", "damping_error"}
    delta = amb["chi2_difference"]
    assert delta < RK.AMBIGUITY == pytest.approx(2 * math.log(100))
    assert amb["likelihood_ratio"] == pytest.approx(math.exp(delta / 2), rel=1e-9)
    scores = [c["score"] for c in amb["candidates"]]
    assert delta == pytest.approx(scores[0] - scores[1], abs=1e-6)      # both one parameter: no penalty
    test = amb["proposed_test"]
    lam_here = test["expected_on_this_recording"]["leader_true"]
    assert abs(delta - lam_here) <= 3 * 2 * math.sqrt(lam_here), (delta, lam_here)
    assert test["duration_s"] is not None and min(test["expected_separation"].values()) >= test["target_separation"]
    assert "Ambiguous:" in r.stdout and "Next run to separate them" in r.stdout
    html = (tmp / "rep" / "index.html").read_text()
    assert "Two terms fit equally" in html and "Proposed run to separate them" in html


def test_proposed_program_separates_them_through_the_node_suite(ambiguous_run):
    tmp, model, bag, env = ambiguous_run
    run = tmp / "design_test.yaml"
    r = _cli("design-test", bag, "--model", model, "--quiet", "--out", run, "--json", tmp / "design.json")
    assert r.returncode == 0, r.stderr
    prop = json.load(open(tmp / "design.json"))["proposed_test"]
    assert prop["expected_separation"]["leader_true"] >= prop["target_separation"]
    # the run file's seed fixes the realization of the program's random amplitude wander:
    # the separation to compare with is that realization's (the first), not the mean
    lam = prop["expected_separation_realizations"][0]["leader_true"]
    cfg = yaml.safe_load(open(run))
    assert cfg["run"]["duration"] == prop["duration_s"] and cfg["gust"]["sweep"] == prop["gust"]["sweep"]
    new_bag = _record(_with_friction(run, tmp / "design_truth.yaml"), tmp / "designed", env)
    r = _cli("diagnose", new_bag, "--model", run, "--quiet", "--json", tmp / "d2.json")
    assert r.returncode == 0, r.stderr
    doc = json.load(open(tmp / "d2.json"))
    assert doc["verdict"] == "missing physics: pitch_coulomb_friction (pitch)", doc["verdict"]
    f = doc["findings"][0]
    m = re.search(r"next best damping_error@pitch \(drops [-\d.]+ / [-\d.]+, ([-\d.]+) less\)", f["evidence"])
    assert m, f["evidence"]
    reached = float(m.group(1))
    assert reached >= RK.AMBIGUITY
    assert abs(reached - lam) <= 3 * 2 * math.sqrt(lam), (reached, lam)
    p = f["parameters"]["friction_torque"]
    assert abs(p["value"] - FRICTION) <= 3 * p["stderr"]

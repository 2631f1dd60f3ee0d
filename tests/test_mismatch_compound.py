"""Compound concealed-effect suite, reduced (the full one is bench/bench_mismatch.py --compound).

Each recording carries two or three terms at once -- a non-linearity or a sensor term beside a
small nominal-parameter offset -- is generated from a fixed seed (one of them through scipy's
DOP853, not the plant's RK4), written as a real MCAP bag and diagnosed from that bag and the
nominal model file alone.  The diagnosis must name every true term and nothing else, fit them
jointly with each parameter within K standard errors of its truth, and bring the held-out
whitened chi^2/dof to the noise floor -- the true model's figure on the same recording --
within K times the scatter sqrt(2/dof) of a chi^2 variable, where the nominal model is not.
K = 3.66 (suite_compound.K_SIGMA): the two-sided normal quantile that gives a right answer a
1e-3 chance of failing any of a case's at most four checks (Bonferroni).
"""
from __future__ import annotations

import pytest

from store_rig.mismatch import suite_compound as SC
from store_rig.mismatch.bagio import read_recording, write_recording
from store_rig.mismatch.diagnose import diagnose
from store_rig.mismatch.suite import blind_name
from store_rig.model.config import load_run

#: short records (12 s: four of the eight gust-program steps) keep the test to about a minute
#: the issue's example (DOP853), a sensor term beside a structural one, and the plunge pair
REDUCED = ["pitch_friction+stiffness", "pitch_rvdt_gain+friction", "plunge_friction+stiffness"]
DURATION = 12.0


@pytest.mark.parametrize("name", REDUCED)
def test_compound_case(name, tmp_path):
    c = SC.variant(SC.compound_case(name), duration=DURATION)
    gen = SC.generate(c, str(tmp_path))
    bag = str(tmp_path / blind_name(c.case))
    write_recording(bag, gen.recording, run_name=f"suite:{c.run}", overwrite=True)
    d = diagnose(read_recording(bag), load_run(gen.model_path))
    s = SC.score(c, gen, d)
    # every true term named, nothing else
    assert sorted(s["named"]) == sorted(c.keys), d.verdict
    # the joint fit: each parameter within K standard errors of its truth, errors finite
    for p in s["parameters"]:
        assert 0 < p["stderr"] < abs(p["estimate"]), p
        assert abs(p["z"]) <= SC.K_SIGMA, p
    # ranked by contribution: every term's removal from the joint model costs chi^2
    contrib = [sum(f.contribution) for f in d.findings]
    assert contrib == sorted(contrib, reverse=True) and min(contrib) > 0, contrib
    # held-out fit at the noise floor (the true model's chi^2/dof), where the nominal model is not
    k = SC.K_SIGMA * s["held_scatter"]
    assert abs(s["held_reduced_final"] - s["held_reduced_truth"]) <= k, s
    assert s["held_reduced_nominal"] - s["held_reduced_truth"] > k, s
    assert s["at_noise_floor"]

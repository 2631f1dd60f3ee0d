"""Insufficient excitation and missing data: a reason, no coefficients, only the affected cycles.

Gust off, a gust far from resonance, a signal at the noise floor, a single harmonic (ill
conditioned), non-finite samples, a dropped block (gap) and swapped blocks (out of order).
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.ident import METHOD_LSP, METHOD_OE, OnlineIdentifier
from store_rig.ident.synthetic import feed, sensor_blocks
from store_rig.model.config import load_run

LIFT = CONFIG / "runs/identification_lift.yaml"
CH = ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch", "gust_probe")


def run(overrides, blocks_fn=None, duration=8.0):
    over = {"run": {"duration": duration}}
    for k, v in overrides.items():
        over.setdefault(k, {}).update(v)
    cfg = load_run(str(LIFT), over)
    blks = sensor_blocks(cfg)
    if blocks_fn is not None:
        blks = blocks_fn(blks)
    ident = OnlineIdentifier(cfg)
    return ident, feed(ident, blks)


def assert_no_values(rep):
    for m in (METHOD_LSP, METHOD_OE):
        res = rep.methods[m]
        assert not res.valid and res.reason
        assert res.values.size == 0 and res.stderr.size == 0 and res.loop_alpha.size == 0


def test_gust_off_gives_reports_that_say_so():
    ident, reps = run({"gust": {"enabled": False}})
    assert reps, "a silent identifier would hide the missing excitation"
    for r in reps:
        assert_no_values(r)
        assert "gust off" in r.reason or "no gust cycle" in r.reason, r.reason
    # one report per timeout (2 s), not one per noise crossing
    assert len(reps) <= 8 / 2.0 + 1


def test_gust_far_from_resonance_is_refused_with_the_frequencies():
    ident, reps = run({"gust": {"frequency": 2.0}})
    cyc = [r for r in reps if np.isfinite(r.frequency)]
    assert len(cyc) >= 10
    for r in cyc:
        assert_no_values(r)
    assert any("far from the natural frequency 4.34 Hz" in r.reason for r in cyc)


def test_signal_at_the_noise_floor_is_refused_with_the_snr():
    ident, reps = run({"gust": {"amplitude_deg": 0.12}, "sensors": {"accel_plunge": {"noise_std": 0.2}}})
    cyc = [r for r in reps if "noise floor" in r.reason]
    assert len(cyc) >= 0.8 * len(reps) and cyc, [r.reason for r in reps][:5]
    for r in cyc:
        assert_no_values(r)
        assert "SNR" in r.reason and r.snr < 2.0


def test_single_harmonic_gust_is_ill_conditioned():
    quiet = {c: {"noise_std": 0.0, "quantization": 0.0} for c in CH}
    ident, reps = run({"gust": {"harmonic2_ratio": 0.0, "wander_amplitude": 0.0, "wander_phase_deg": 0.0,
                                "turbulence_deg": 0.0}, "sensors": quiet}, duration=10.0)
    late = [r for r in reps if r.t_start > 4.5]          # after the start transient has decayed
    assert late
    for r in late:
        res = r.methods[METHOD_LSP]
        assert not res.valid and "condition number" in res.reason, res.reason
        assert res.values.size == 0


def _corrupt(channel, k_from, fn):
    def apply(blks):
        out = []
        done = False
        for b in blks:
            if not done and b.channel == channel and b.first_sample >= k_from:
                done = True
                b = fn(b)
                if b is None:
                    continue
            out.append(b)
        return out
    return apply


def _refused_beyond_reference(reps, ref):
    """Cycles refused for missing data that the undamaged run does not refuse as well (the
    start-up cycles, refused while the conditioning filters settle, are in both)."""
    start_up = {(r.k0, r.k1, r.reason) for r in ref if r.reason.startswith("missing data")}
    return [r for r in reps if r.reason.startswith("missing data") and (r.k0, r.k1, r.reason) not in start_up]


def _nan(b):
    b.samples = b.samples.copy()
    b.samples[5:9] = np.nan
    return b


@pytest.mark.parametrize("case,fn,words", [
    ("nan", _nan, "non-finite"),
    ("gap", lambda b: None, "gap of 40 samples on accel_plunge"),
])
def test_missing_data_skips_only_the_affected_cycles(case, fn, words):
    ref_ident, ref = run({}, duration=10.0)
    ident, reps = run({}, _corrupt("accel_plunge", 4000, fn), duration=10.0)
    t_bad = 4000 / 800.0
    bad = _refused_beyond_reference(reps, ref)
    assert bad and all(words in r.reason for r in bad[:1]), [r.reason for r in bad]
    for r in bad:
        assert_no_values(r)
        assert r.t_start < t_bad + 1.0 and r.t_end > t_bad - 0.6       # only around the damage
    assert len(bad) <= 6
    # cycles before the damage are identical to the undamaged run; later ones are valid again
    before = [r for r in reps if r.t_end < t_bad - 0.6]
    for a, b in zip(before, ref):
        assert a.k1 == b.k1 and a.reason == b.reason
        np.testing.assert_array_equal(a.methods[METHOD_OE].values, b.methods[METHOD_OE].values)
    after = [r for r in reps if r.t_start > t_bad + 1.0]
    assert after and all(not r.reason for r in after[3:])
    assert any(e.channel == "accel_plunge" for e in ident.events)


def test_out_of_order_blocks_are_dropped_and_reported():
    def swap(blks):
        idx = [i for i, b in enumerate(blks) if b.channel == "rvdt_plunge" and b.first_sample >= 4000][:2]
        i, j = idx
        blks[i], blks[j] = blks[j], blks[i]
        return blks

    ref_ident, ref = run({}, duration=10.0)
    ident, reps = run({}, swap, duration=10.0)
    causes = {e.cause for e in ident.events if e.channel == "rvdt_plunge"}
    assert {"gap", "out_of_order"} <= causes
    bad = _refused_beyond_reference(reps, ref)
    assert bad and any("rvdt_plunge" in r.reason for r in bad)
    assert all(5.0 - 0.6 < r.t_end and r.t_start < 5.0 + 1.0 for r in bad)
    assert [r for r in reps if r.t_start > 6.5 and not r.reason]

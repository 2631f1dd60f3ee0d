"""Identification on emulated runs recovers the configured coefficients (fixed seeds).

The plant implements Eqs. (1)-(2), (7)-(10) with the DOF locks, so on noise-free sensors
both estimators must return the configured lambda_z, delta_z, s_z (validating plant and
identification together); with the realistic noise of the benchmark (RVDT 0.5 %, accelerometer
1 % of the signal rms) the output-error estimator stays within the benchmark's tolerance
while seed 000's equation-error procedure is visibly biased (bench/results/ident_accuracy.md).
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.ident import METHOD_LSP, METHOD_OE, OnlineIdentifier
from store_rig.ident.synthetic import Block, feed, sensor_blocks
from store_rig.model import params as P
from store_rig.model.config import load_run
from store_rig.model.plant import stall_delta, static_equilibrium

CH = ("rvdt_plunge", "rvdt_pitch", "accel_plunge", "accel_pitch", "gust_probe")
QUIET = {c: {"noise_std": 0.0, "quantization": 0.0} for c in CH}
RUN = {"L": CONFIG / "runs/identification_lift.yaml", "M": CONFIG / "runs/identification_moment.yaml"}
# signal rms of the noise-free identification runs (20 s): h, h'' and phi, phi''
RMS = {"L": (4.76e-4, 0.347), "M": (6.28e-3, 9.53)}
SENSOR = {"L": ("rvdt_plunge", "accel_plunge"), "M": ("rvdt_pitch", "accel_pitch")}


def truth(rp, z):
    return np.array([rp.lambda_L, rp.delta_L, rp.s_L] if z == "L" else [rp.lambda_M, rp.delta_M, rp.s_M])


def identify(z, overrides, options=None):
    cfg = load_run(str(RUN[z]), overrides)
    ident = OnlineIdentifier(cfg, None, options)
    reps = feed(ident, sensor_blocks(cfg))
    return ident, reps


def realistic(z, seed, duration=20.0):
    rv, ac = SENSOR[z]
    return {"run": {"seed": seed, "duration": duration},
            "sensors": {rv: {"noise_std": 0.005 * RMS[z][0]}, ac: {"noise_std": 0.01 * RMS[z][1]}}}


@pytest.mark.parametrize("z", ["L", "M"])
def test_noise_free_runs_recover_the_configured_coefficients(z):
    ident, reps = identify(z, {"sensors": QUIET})
    assert ident.coefficient == z
    tr = truth(ident.rp, z)
    summary = ident.summaries[-1]
    assert summary.step == "linear"
    # output error within 0.5 %; the three-point LSP within 1 % (its discretization of the
    # broadband turbulence content near the identification low-pass)
    np.testing.assert_allclose(summary.methods[METHOD_OE]["values"], tr, rtol=5e-3)
    np.testing.assert_allclose(summary.methods[METHOD_LSP]["values"], tr, rtol=1e-2)
    valid = [r for r in reps if not r.reason]
    assert len(valid) >= 0.9 * len(reps)       # only the filter start-up cycles are refused
    last = valid[-1].methods
    np.testing.assert_allclose(last[METHOD_OE].values, tr, rtol=0.02)
    np.testing.assert_allclose(last[METHOD_LSP].values, tr, rtol=0.03)
    assert last[METHOD_LSP].cycles == (4 if z == "L" else 6) == last[METHOD_OE].cycles
    for m in (METHOD_LSP, METHOD_OE):
        res = last[m]
        assert np.all(res.stderr > 0) and np.all(np.isfinite(res.scatter))
        assert res.loop_alpha.size == res.loop_measured.size == res.loop_simulated.size > 500
        # the re-simulated loop follows the measured one (noise-free)
        err = np.sqrt(np.mean((res.loop_simulated - res.loop_measured) ** 2)) / np.std(res.loop_measured)
        assert err < 0.05, (m, err)


def test_moment_realistic_noise_output_error_within_benchmark_tolerance():
    """bench/results/ident_accuracy.md, C_M 0.5 % / 1 %, 20 s: largest |error| 4.6 % over 8 seeds."""
    ident, _ = identify("M", realistic("M", seed=2))
    tr = truth(ident.rp, "M")
    meth = ident.summaries[-1].methods
    oe = np.array(meth[METHOD_OE]["values"])
    assert np.all(np.abs(oe / tr - 1) < 0.05), oe
    assert np.all(np.abs(oe - tr) < 3 * np.array(meth[METHOD_OE]["stderr"])), oe


def test_lift_realistic_noise_seed_procedure_is_biased_output_error_is_not():
    """bench: C_L 0.5 % / 1 %, 60 s: LSP lambda -10.5 %, s -9.1 % mean error (bias); output
    error mean error <= 0.2 %, largest |error| 7.6 % over 8 seeds."""
    ident, _ = identify("L", realistic("L", seed=2, duration=60.0))
    tr = truth(ident.rp, "L")
    meth = ident.summaries[-1].methods
    lsp = np.array(meth[METHOD_LSP]["values"])
    oe = np.array(meth[METHOD_OE]["values"])
    # errors in variables: the equation-error lambda_L and s_L come out too low
    assert lsp[0] < 0.93 * tr[0] and lsp[2] < 0.93 * tr[2], lsp
    assert np.all(np.abs(oe / tr - 1) < 0.08), oe
    assert np.all(np.abs(oe / tr - 1) < np.abs(lsp / tr - 1)), (oe, lsp)
    # the output error's standard errors are honest (HAC): the error is within 3 of them
    se = np.array(meth[METHOD_OE]["stderr"])
    assert np.all(np.abs(oe - tr) < 3 * se), (oe - tr, se)


def test_lift_with_a_two_omega_rich_gust_is_within_3_percent():
    """config/runs/identification_lift_2omega.yaml (60 s, 30 % 2-omega, realistic noise) at its
    committed seed: the output error within 3 % on lambda_L, delta_L and s_L (bench: largest
    |error| 2.1 % over 8 seeds), and its standard errors below 1.5 % -- the 2-omega content, not
    luck, separates the coefficients (the seed's 8 % gust: ~4.6 % at 20 s, 2.6 % at 60 s)."""
    cfg = load_run(str(CONFIG / "runs/identification_lift_2omega.yaml"))
    ident = OnlineIdentifier(cfg, None)
    feed(ident, sensor_blocks(cfg))
    tr = truth(ident.rp, "L")
    oe = ident.summaries[-1].methods[METHOD_OE]
    err = np.abs(np.array(oe["values"]) / tr - 1)
    assert np.all(err < 0.03), err
    assert np.all(np.array(oe["stderr"]) / np.abs(tr) < 0.015), oe["stderr"]


def test_results_do_not_depend_on_the_block_size():
    cfg = load_run(str(RUN["L"]), {"run": {"duration": 8.0}})
    small = sensor_blocks(cfg)
    by = {}
    for b in small:
        by.setdefault(b.channel, []).append(b)
    big = []
    for ch, lst in by.items():
        for i in range(0, len(lst), 7):
            part = lst[i:i + 7]
            big.append(Block(ch, part[0].first_sample, np.concatenate([p.samples for p in part]),
                             part[0].noise_std, part[0].quantization, part[0].unit))
    big.sort(key=lambda b: (b.first_sample, b.channel))
    r1 = feed(OnlineIdentifier(cfg), small)
    r2 = feed(OnlineIdentifier(cfg), big)
    assert len(r1) == len(r2) > 20
    for a, b in zip(r1, r2):
        assert (a.k0, a.k1, a.reason) == (b.k0, b.k1, b.reason)
        for m in a.methods:
            np.testing.assert_array_equal(a.methods[m].values, b.methods[m].values)
            np.testing.assert_array_equal(a.methods[m].loop_simulated, b.methods[m].loop_simulated)


def test_step2_nonlinear_coefficients_at_theta0_20_deg():
    """Step 2 (Eqs. 15-18) in stall: w_L, d_L, e_L near the configured curves at alpha_bar.

    The configured coefficients vary with Delta C_z inside a cycle (rig file: c0 + c2 dC^2);
    a constant-coefficient fit per cycle gives their value near the static equilibrium.
    """
    ident, reps = identify("L", {"run": {"theta0_deg": 20.0}, "sensors": QUIET})
    rp = ident.rp
    x = static_equilibrium(rp, 25.7)
    dc, _ = stall_delta(rp.theta0 + x[2], rp.vector(), P.P_L_BASE)
    st = rp.stall_L
    ref = np.array([st.w[0] + st.w[1] * dc ** 2, st.d[0] + st.d[1] * dc ** 2, st.e[0] + st.e[1] * dc ** 2])
    summary = ident.summaries[-1]
    assert summary.step == "nonlinear"
    valid = [r for r in reps if r.methods[METHOD_LSP].valid]
    assert valid and valid[-1].methods[METHOD_LSP].names == ("w", "d", "e")
    for m in (METHOD_LSP, METHOD_OE):
        got = np.array(summary.methods[m]["values"])
        assert abs(got[0] / ref[0] - 1) < 0.10, (m, got, ref)
        assert np.all(np.abs(got[1:] / ref[1:] - 1) < 0.25), (m, got, ref)

"""Building blocks of the identification: conditioning, fusion, LSP, output error, C(k), CDR."""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import CONFIG
from store_rig.bag.decode import decode_sensor_samples
from store_rig.ident import linalg, lsp
from store_rig.ident import output_error as oe
from store_rig.ident.conditioning import ConditioningChain, Element, Fusion, channel_elements, d1, d2_5, matched_chains
from store_rig.ident.freqresp import onera_ck, theodorsen, transfer_function
from store_rig.ident.synthetic import Block, sensor_cdr
from store_rig.model.config import load_run

FS = 800.0
DT = 1.0 / FS


def lift_cfg():
    return load_run(str(CONFIG / "runs/identification_lift.yaml"))


def test_matched_conditioning_gives_every_channel_the_same_total_filter():
    cfg = lift_cfg()
    own = {ch: channel_elements(cfg["sensors"][ch], DT) for ch in ("rvdt_plunge", "accel_plunge", "gust_probe")}
    assert own["accel_plunge"] and own["gust_probe"], "the test needs a filtered accelerometer and a lagged probe"
    chains = matched_chains(own, Element("butter", 10.85, 4), FS)
    responses = [ConditioningChain(own[ch] + chains[ch].elements, FS).impulse_response(4000) for ch in own]
    for r in responses[1:]:
        assert np.max(np.abs(r - responses[0])) < 1e-12
    # without matching the accelerometer lags the RVDT by > 10 deg at 4.29 Hz (what matching removes)
    from store_rig.model.sensors import analog_phase

    sc = cfg["sensors"]["accel_plunge"]
    assert math.degrees(-analog_phase(4.29, sc["lowpass_hz"], sc["lowpass_order"])) > 10.0


def test_chain_restarts_after_nan_and_reports_settling():
    ch = ConditioningChain([Element("butter", 20.0, 4)], FS)
    x = np.ones(2000)
    x[500:510] = np.nan
    y, settled = ch.process(x)
    assert np.all(np.isnan(y[500:510]))
    assert np.all(np.isfinite(y[510:]))
    assert not settled[510:510 + ch.settle].any() and settled[510 + ch.settle:].all()
    assert ch.starts == 2


def test_fusion_changes_no_signal_and_lowers_the_force_noise():
    m, K = 1.993, 1480.96
    t = np.arange(8000) * DT
    w1, w2 = 2 * math.pi * 4.29, 2 * math.pi * 8.58
    z = 4e-4 * np.sin(w1 * t) + 3e-5 * np.sin(w2 * t + 0.4)
    a = -4e-4 * w1 ** 2 * np.sin(w1 * t) - 3e-5 * w2 ** 2 * np.sin(w2 * t + 0.4)
    fu = Fusion(m, K, 2.4e-6, 3.5e-3, FS)
    af = fu.acceleration(z, a, DT)
    sl = slice(fu.M + 2, -fu.M - 2)
    assert np.max(np.abs(af[sl] - a[sl])) < 1e-6 * np.max(np.abs(a))
    rng = np.random.default_rng(5)
    nz, na = 2.4e-6 * rng.standard_normal(t.size), 3.5e-3 * rng.standard_normal(t.size)
    f_direct = m * na + K * nz
    f_fused = m * fu.acceleration(nz, na, DT) + K * nz
    # the gain is in the identification band (below the low-pass at 2.5 f_h), where the
    # displacement's noise, multiplied by |K - m w^2|, is small near resonance
    from scipy import signal

    sos = signal.butter(4, 10.85, fs=FS, output="sos")
    band = lambda x: signal.sosfilt(sos, x[sl])[400:]
    assert np.std(band(f_fused)) < 0.6 * np.std(band(f_direct))


def test_printed_eq11_regressors_have_rank_one():
    """Seed 000 Eq. (11) as printed: all three regressors are multiples of alpha(i+1)."""
    alpha = np.sin(np.linspace(0, 20, 300)) + 0.1 * np.sin(np.linspace(0, 53, 300))
    a0, t_tau = 2.99, 0.268 / 25.7
    Y = np.column_stack([alpha, a0 * DT * alpha / t_tau, t_tau * alpha / (2 * DT)])
    assert np.linalg.matrix_rank(Y) == 1


def _model_data(lam, delta, s, a, n=4000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    t_tau = 0.268 / 25.7
    comps = [(1.0, 4.29, 0.0), (0.15, 8.58, 0.7), (0.05, 13.0, 1.9)]
    alpha = sum(A * np.sin(2 * math.pi * f * t + p) for A, f, p in comps) * 0.0175
    alpha_dot = sum(A * 2 * math.pi * f * np.cos(2 * math.pi * f * t + p) for A, f, p in comps) * 0.0175
    c = oe.linear_model(alpha, alpha_dot, a, lam, delta, s, t_tau, DT)
    return c, alpha, alpha_dot, t_tau, rng


@pytest.mark.parametrize("truth", [(0.195, 1.615, 2.51, 2.99), (0.32, -3.1, 1.2, 0.88)])
def test_lsp_and_output_error_recover_model_data(truth):
    lam, delta, s, a = truth
    c, alpha, alpha_dot, t_tau, _ = _model_data(lam, delta, s, a)
    rows = lsp.rows_every_third(200, 3800)
    f = lsp.fit_linear(c, alpha, alpha_dot, a, t_tau, DT, rows)
    assert f.valid and f.condition_number < 1e3
    # the three-point scheme's own discretization error, O((w dt)^2) at the 13 Hz component
    np.testing.assert_allclose(f.values, [lam, delta, s], rtol=5e-3)
    # the seed's q parameters and their back-substitution (Eq. 14)
    q1, q2, q3 = f.extra["q1"], f.extra["q2"], f.extra["q3"]
    lam_b = q2 / (1 - DT * q2 / t_tau)
    assert lam_b == pytest.approx(f.values[0], rel=1e-12)
    assert q1 * (1 + DT * lam_b / t_tau) == pytest.approx(f.values[1], rel=1e-12) and q3 == f.values[2]
    fo, aux = oe.fit_linear(c[200:], alpha[200:], alpha_dot[200:], a, t_tau, DT, lags=20)
    assert fo.valid
    np.testing.assert_allclose(fo.values, [lam, delta, s], rtol=1e-5)   # search tolerance 1e-6 in log lambda


def test_output_error_is_not_biased_by_output_noise_and_its_stderr_covers_the_error():
    lam, delta, s, a = 0.195, 1.615, 2.51, 2.99
    c, alpha, alpha_dot, t_tau, rng = _model_data(lam, delta, s, a, n=16000, seed=3)
    from scipy import signal

    sos = signal.butter(4, 11.0, fs=FS, output="sos")
    errs, ses = [], []
    for _k in range(6):
        noise = signal.sosfilt(sos, 0.01 * rng.standard_normal(c.size))
        fo, _ = oe.fit_linear(c + noise, alpha, alpha_dot, a, t_tau, DT, lags=int(2 * FS / 11.0))
        errs.append(fo.values - [lam, delta, s])
        ses.append(fo.stderr)
    errs, ses = np.array(errs), np.array(ses)
    assert np.all(np.abs(errs.mean(axis=0)) < 3 * ses.mean(axis=0) / math.sqrt(6) + 1e-9)
    # HAC standard errors have the size of the actual scatter (white-noise ones would be ~4x small)
    ratio = errs.std(axis=0, ddof=1) / ses.mean(axis=0)
    assert np.all(ratio < 2.5) and np.all(ratio > 0.3)


def test_nonlinear_step_on_model_data():
    w, d, e = 0.06, 0.35, -0.4
    t_tau = 0.268 / 25.7
    n = 4000
    t = np.arange(n) * DT
    rng = np.random.default_rng(1)
    dc = 0.17 + 0.03 * np.sin(2 * math.pi * 4.29 * t) + 0.006 * np.sin(2 * math.pi * 8.58 * t + 1.0) \
        + 0.002 * np.convolve(rng.standard_normal(n), np.ones(20) / 20, mode="same")
    c2 = oe.stall_model(dc, w, d, e, t_tau, DT)
    lam, delta, s, a = 0.195, 1.615, 2.51, 2.99
    alpha = 0.35 + 0.0175 * np.sin(2 * math.pi * 4.29 * t)
    alpha_dot = 0.0175 * 2 * math.pi * 4.29 * np.cos(2 * math.pi * 4.29 * t)
    c = lsp.simulate_c1(alpha, a, lam, delta, t_tau, DT) + c2 + s * t_tau * alpha_dot
    fo = oe.fit_nonlinear(c, alpha, alpha_dot, dc, a, (lam, delta, s), t_tau, DT, slice(400, None), lags=20)
    assert fo.valid
    np.testing.assert_allclose(fo.values, [w, d, e], rtol=1e-4)
    fl = lsp.fit_nonlinear(c, alpha, alpha_dot, dc, a, (lam, delta, s), t_tau, DT, lsp.rows_every_third(400, n))
    assert fl.valid
    np.testing.assert_allclose(fl.values, [w, d, e], rtol=0.05)
    assert {"p1", "p2", "p3", "p4"} <= set(fl.extra)


def test_frequency_response_of_a_known_ratio():
    n = 8000
    t = np.arange(n) * DT
    f = 4.29
    g, ph = 0.72, -0.30
    rng = np.random.default_rng(2)
    qs = np.sin(2 * math.pi * f * t) + 0.001 * rng.standard_normal(n)
    us = g * np.sin(2 * math.pi * f * t + ph)
    r = transfer_function(us, qs, FS)
    assert r["gain"] == pytest.approx(g, rel=2e-3)
    assert r["phase"] == pytest.approx(ph, abs=2e-3)
    assert r["frequency"] == pytest.approx(f, rel=1e-3)
    # instrument term of 1.5 % RSS'd with the (tiny) trimming scatter
    assert r["gain_sigma"] == pytest.approx(math.hypot(r["gain_sigma_trim"], 0.015 * r["gain"]))
    assert r["phase_sigma"] >= 0.015 and r["trims"] == 50


def test_theodorsen_and_onera_c_of_k():
    assert abs(theodorsen(1e-4) - 1.0) < 2e-3
    c = complex(theodorsen(0.1))
    assert c.real == pytest.approx(0.8319, abs=2e-4) and c.imag == pytest.approx(-0.1723, abs=2e-4)
    assert abs(complex(theodorsen(50.0)) - 0.5) < 0.01
    assert abs(complex(onera_ck(0.0, 0.195, 1.615, 2.99)) - 1.0) < 1e-12
    assert complex(onera_ck(1e6, 0.195, 1.615, 2.99)) == pytest.approx(1.615 / 2.99, rel=1e-5)


def test_least_squares_kernels_match_numpy():
    rng = np.random.default_rng(3)
    A = rng.standard_normal((500, 4)) * np.array([1e-3, 1.0, 1e2, 5.0])
    y = A @ np.array([2.0, -1.0, 0.03, 0.5]) + 0.01 * rng.standard_normal(500)
    ref, *_ = np.linalg.lstsq(A, y, rcond=None)
    np.testing.assert_allclose(linalg.solve_normal(A, y), ref, rtol=1e-10)
    As = A / np.linalg.norm(A, axis=0)
    assert linalg.normalised_cond(A) == pytest.approx(np.linalg.cond(As), rel=1e-9)
    Q, cov, r = linalg.ols_covariance(A, y)
    np.testing.assert_allclose(Q, ref, rtol=1e-10)
    np.testing.assert_allclose(cov, (r @ r) / (500 - 4) * np.linalg.inv(A.T @ A), rtol=1e-8)
    # HAC with lag 0 is White's sandwich; a zero column gives an infinite condition number
    U = A * r[:, None]
    bread = np.linalg.inv(A.T @ A)
    np.testing.assert_allclose(linalg.hac_covariance(A, r, 0), bread @ U.T @ U @ bread, rtol=1e-8)
    A[:, 2] = 0.0
    assert linalg.normalised_cond(A) == math.inf


def test_hac_meat_is_u_against_its_bartlett_weighted_convolution():
    U = np.random.default_rng(0).standard_normal((300, 3))
    for L in (1, 7, 40):
        w = 1 - np.abs(np.arange(-L, L + 1)) / (L + 1)
        ref = np.column_stack([np.convolve(U[:, j], w, mode="same") for j in range(3)])
        assert np.max(np.abs(linalg.bartlett_meat(U, L) - U.T @ ref)) < 1e-10


def test_sensor_samples_cdr_round_trip():
    b = Block("accel_plunge", 1234, np.linspace(-1, 1, 40), 0.02, 0.0, "m/s^2")
    blk = decode_sensor_samples(sensor_cdr(b, DT, 1_542_500_000))
    assert (blk.channel, blk.unit, blk.first_sample, blk.stamp_ns) == ("accel_plunge", "m/s^2", 1234, 1_542_500_000)
    assert blk.sample_period == DT and blk.noise_std == 0.02
    np.testing.assert_array_equal(blk.samples, b.samples)


def test_difference_stencils():
    t = np.arange(400) * DT
    x = np.sin(2 * math.pi * 5 * t)
    w = 2 * math.pi * 5
    assert np.nanmax(np.abs(d1(x, DT) - w * np.cos(w * t))) < 1e-3 * w
    assert np.nanmax(np.abs(d2_5(x, DT) + w * w * x)) < 1e-7 * w * w

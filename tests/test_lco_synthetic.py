"""LCO detector on synthetic signals with known answers, and its statistics and contracts.

Signals at 800 Hz in rad with white measurement noise of the pitch RVDT (2e-4 rad rms):
a sine (limit cycle), a sine with harmonics (LCO with harmonics), alternating amplitudes
(period-2 limit cycle, two Poincare clusters), an exponentially damped and a growing sine,
the two-tone 1.63 + 2.2 Hz motion of seed 000 Sec. V (quasi-periodic), the Roessler
attractor's x(t) scaled to 1.6 Hz (chaotic, largest Lyapunov exponent 0.071 per time unit,
about 0.43 per cycle), noise alone (no oscillation), a stop strike and non-finite samples
(diverged).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from store_rig.monitor.lco.classes import ALARM_CLASSES, LcoThresholds
from store_rig.monitor.lco.detector import LcoDetector, classify_record, detect_record
from store_rig.monitor.lco.features import commensurate, envelope_growth, lyapunov_rosenstein, noise_std

DT = 1.0 / 800.0
NOISE = 2e-4


def _t(seconds):
    return np.arange(0.0, seconds, DT)


def _noise(n, seed=0):
    return NOISE * np.random.default_rng(seed).standard_normal(n)


def _classes(reps, after=0.0):
    return [r.classification for r in reps if r.t >= after]


def _same(a, b) -> bool:
    """Report dicts equal, NaN equal to NaN."""
    if a.keys() != b.keys():
        return False
    for k in a:
        x, y = np.asarray(a[k], dtype=object), np.asarray(b[k], dtype=object)
        if x.shape != y.shape:
            return False
        for u, v in zip(x.ravel(), y.ravel()):
            if isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v):
                continue
            if u != v:
                return False
    return True


def roessler(seconds: float, f_hz: float = 1.6, scale: float = 0.01) -> np.ndarray:
    """x(t) of the Roessler system (a = b = 0.2, c = 5.7), mean period ~6.07 units -> f_hz."""
    k = 6.07 * f_hz                           # time units per second
    rhs = lambda _, s: [-s[1] - s[2], s[0] + 0.2 * s[1], 0.2 + s[2] * (s[0] - 5.7)]
    t_eval = 100.0 + _t(seconds) * k
    sol = solve_ivp(rhs, [0.0, t_eval[-1]], [1.0, 1.0, 0.0], t_eval=t_eval, rtol=1e-10, atol=1e-10)
    return scale * sol.y[0]


def _cold_lco_time() -> float:
    """Latest time (s) by which a steady oscillation present from the start is called a limit
    cycle while no background is known: the filter's start (init_seconds), one period to
    the first crossing, then equivalence_seconds_cold of cycles as evidence, plus one cycle."""
    th = LcoThresholds()
    return th.init_seconds + th.equivalence_seconds_cold + 2.0


def test_sine_is_a_limit_cycle_with_its_amplitude_and_frequency():
    t = _t(60)
    a = math.radians(3.0)
    x = a * np.sin(2 * math.pi * 1.63 * t) + _noise(t.size)
    reps = detect_record(x, DT)
    cls = _classes(reps, after=_cold_lco_time())
    assert cls and all(c == "limit_cycle" for c in cls), set(cls)
    # before: cold start (noise alone teaches no background), and the status says so
    early = [r for r in reps if 10.0 <= r.t < LcoThresholds().equivalence_seconds_cold]
    assert early and all(r.classification == "unknown" and "cold start" in r.reason for r in early)
    last = reps[-1]
    assert last.amplitude == pytest.approx(a, rel=0.01)
    assert last.amplitude_rms == pytest.approx(a / math.sqrt(2), rel=0.01)
    assert last.frequencies[0] == pytest.approx(1.63, abs=0.005)
    assert abs(last.growth_rate) < 0.005
    assert last.period_multiple == 1
    # onset: the first report of the present class, held since
    first_lco = next(r for r in reps if r.classification == "limit_cycle")
    assert last.onset_time == pytest.approx(first_lco.t)
    assert first_lco.t < _cold_lco_time()
    # Poincare return map of the maxima: one cluster at (a, a)
    pts = last.poincare
    assert pts.shape[1] == 2 and len(pts) >= 32
    assert np.allclose(pts, a, atol=0.02 * a)


def test_lco_with_harmonics_and_a_period_two_cycle():
    t = _t(60)
    w = 2 * math.pi * 1.66
    x = 0.05 * np.sin(w * t) + 0.01 * np.sin(2 * w * t + 0.3) + 0.004 * np.sin(3 * w * t) + _noise(t.size)
    last = detect_record(x, DT)[-1]
    assert last.classification == "limit_cycle" and last.period_multiple == 1
    assert last.frequencies[0] == pytest.approx(1.66, abs=0.005)
    assert any(abs(f - 3.32) < 0.01 for f in last.frequencies[1:])
    # period 2: every other cycle larger (a subharmonic at f/2), seed Fig. 13's two clusters
    f = 1.5
    x2 = 0.05 * np.sin(2 * math.pi * f * t) + 0.012 * np.sin(math.pi * f * t + 0.7) + _noise(t.size, 1)
    reps = detect_record(x2, DT)
    tail = [r for r in reps if r.t > _cold_lco_time()]
    assert tail and all(r.classification == "limit_cycle" for r in tail), {r.classification for r in tail}
    assert tail[-1].period_multiple == 2
    pts = tail[-1].poincare
    # two clusters: the points alternate between two places along the map
    d = np.hypot(*(pts[1:] - pts[:-1]).T)
    assert np.median(d) > 10 * np.median(np.hypot(*(pts[2:] - pts[:-2]).T))


def test_decaying_and_growing_sines_with_their_rates():
    t = _t(40)
    for rate, expect in ((-0.15, "decaying"), (0.12, "growing")):
        x = (0.1 if rate < 0 else 0.002) * np.exp(rate * t) * np.sin(2 * math.pi * 1.5 * t) + _noise(t.size)
        reps = detect_record(x, DT)
        # where the amplitude is at least 20 noise sigmas (the max - min amplitude of a
        # noisy cycle is biased up by about 2 sigma_n, which flattens the envelope near the
        # noise); growth is confirmed over 20 cycles while no background is known (13 s)
        lo_t, hi_t = (5.0, 15.0) if rate < 0 else (18.0, 28.0)
        mid = [r for r in reps if lo_t <= r.t <= hi_t and r.amplitude >= 20 * NOISE]
        assert len(mid) >= 5 and all(r.classification == expect for r in mid), (expect, {r.classification for r in mid})
        g = np.median([r.growth_rate for r in mid])
        assert g == pytest.approx(rate, rel=0.1)
        for r in mid:
            lo, hi = r.growth_rate_ci
            assert lo <= rate <= hi or abs(r.growth_rate - rate) < 0.02
    # after the decay into the noise: quiet reports stay "decaying" (settled), no alarm
    x = 0.02 * np.exp(-0.5 * t) * np.sin(2 * math.pi * 1.5 * t) + _noise(t.size)
    reps = detect_record(x, DT)
    assert not set(_classes(reps)) & set(ALARM_CLASSES)
    assert reps[-1].classification == "decaying" and reps[-1].t > 37.0


def test_two_tone_seed_frequencies_are_quasi_periodic():
    t = _t(90)
    x = 0.03 * np.sin(2 * math.pi * 1.63 * t) + 0.025 * np.sin(2 * math.pi * 2.2 * t + 1.0) + _noise(t.size)
    reps = detect_record(x, DT)
    tail = [r for r in reps if r.t > 50.0]
    assert tail and all(r.classification == "quasi_periodic" for r in tail), {r.classification for r in tail}
    f = sorted(tail[-1].frequencies[:2])
    assert f[0] == pytest.approx(1.63, abs=0.01) and f[1] == pytest.approx(2.2, abs=0.01)
    assert abs(tail[-1].lyapunov / 1.63) < 0.05
    # 3:2 locked tones are periodic, not quasi-periodic
    x = 0.03 * np.sin(2 * math.pi * 1.6 * t) + 0.025 * np.sin(2 * math.pi * 2.4 * t + 1.0) + _noise(t.size)
    assert "quasi_periodic" not in _classes(detect_record(x, DT), after=50.0)


def test_roessler_attractor_is_chaotic():
    x = roessler(120.0) + _noise(int(round(120.0 / DT)))
    reps = detect_record(x, DT)
    tail = [r for r in reps if r.t > 70.0]
    cls = [r.classification for r in tail]
    assert cls.count("chaotic") >= 0.9 * len(cls), {c: cls.count(c) for c in set(cls)}
    lam = np.median([r.lyapunov for r in tail if r.classification == "chaotic"])
    f1 = np.median([r.frequencies[0] for r in tail])
    assert 0.15 < lam / f1 < 1.0          # true value ~0.43 per mean cycle
    # its return map is spread over a range, not clustered
    pts = tail[-1].poincare
    assert np.ptp(pts[:, 0]) > 0.3 * np.max(np.abs(pts[:, 0]))


def test_noise_alone_raises_nothing():
    x = _noise(int(round(300 / DT)), 5) + 0.01
    reps = detect_record(x, DT)
    assert reps, "quiet reports are expected"
    assert not set(_classes(reps)) & set(ALARM_CLASSES)
    assert reps[-1].noise_std == pytest.approx(NOISE, rel=0.05)


def test_stops_and_non_finite_samples_are_divergence():
    t = _t(20)
    stop = math.radians(10)
    x = 0.01 * np.sin(2 * math.pi * 1.5 * t) + _noise(t.size)
    k = int(12.0 / DT)
    x[k:k + 400] += np.linspace(0, 1.2 * stop, 400)          # the model runs into its stop
    reps = detect_record(x, DT)
    div = [r for r in reps if r.classification == "diverged"]
    assert div and 12.0 < div[0].t < 12.5
    assert "stop" in div[0].reason
    # NaN from a blown-up integration
    y = 0.01 * np.sin(2 * math.pi * 1.5 * t) + _noise(t.size)
    y[int(15.0 / DT):] = np.nan
    reps = detect_record(y, DT)
    assert reps[-1].classification == "diverged" and "non-finite" in reps[-1].reason
    assert reps[-1].t == pytest.approx(15.0, abs=DT)
    # a smaller configured stop applies
    reps = detect_record(0.05 * np.sin(2 * math.pi * 1.5 * t), DT, stop_amplitude=0.04)
    assert "diverged" in _classes(reps)


def test_periodic_response_locked_to_the_measured_gust_is_forced():
    """A gust-driven steady response (the identification runs) is "forced", not an LCO; the
    same record without the excitation, or a self-excited LCO under a gust at another
    frequency, is a limit cycle."""
    t = _t(60)
    f_g = 4.29
    rng = np.random.default_rng(7)
    gust = math.radians(1.0) * (np.sin(2 * math.pi * f_g * t) + 0.08 * np.sin(4 * math.pi * f_g * t + 0.7)) \
        + math.radians(0.02) * rng.standard_normal(t.size)
    x = 0.01 * np.sin(2 * math.pi * f_g * t - 0.9) + _noise(t.size, 4)
    reps = detect_record(x, DT, excitation=gust)
    cls = _classes(reps, after=_cold_lco_time())
    # (a few "unknown" cycles where the short 4.3 Hz cycles leave the trend test open)
    assert cls.count("forced") > 0.9 * len(cls) and set(cls) <= {"forced", "unknown"}, set(cls)
    assert "forced" not in ALARM_CLASSES and not reps[-1].alarm
    assert "locked to the excitation" in reps[-1].reason
    assert reps[-1].frequencies[0] == pytest.approx(f_g, abs=0.01)
    cls = _classes(detect_record(x, DT), after=_cold_lco_time())
    assert cls.count("limit_cycle") > 0.9 * len(cls) and set(cls) <= {"limit_cycle", "unknown"}, set(cls)
    lco = 0.05 * np.sin(2 * math.pi * 1.6 * t) + 0.0005 * np.sin(2 * math.pi * f_g * t) + _noise(t.size, 5)
    reps = detect_record(lco, DT, excitation=gust)
    cls = _classes(reps, after=_cold_lco_time())
    assert cls.count("limit_cycle") > 0.9 * len(cls) and set(cls) <= {"limit_cycle", "unknown"}, set(cls)
    assert any("self-excited" in r.reason for r in reps if r.classification == "limit_cycle")
    # the excitation does not make the reports depend on the block split
    a, b = detect_record(x, DT, block=40, excitation=gust), detect_record(x, DT, block=777, excitation=gust)
    assert len(a) == len(b) and all(_same(ra.to_dict(), rb.to_dict()) for ra, rb in zip(a, b))
    with pytest.raises(ValueError, match="excitation has"):
        LcoDetector(DT).update(x[:100], 0.0, None, gust[:50])


def test_block_split_does_not_change_a_report():
    t = _t(70)
    x = (0.004 * np.exp(0.06 * t) * np.sin(2 * math.pi * 1.55 * t)).clip(-0.06, 0.06) \
        + 0.01 * np.sin(2 * math.pi * 2.2 * t) + _noise(t.size, 3)
    a = detect_record(x, DT, block=40)
    for block in (1, 777, 5000):
        b = detect_record(x, DT, block=block)
        assert len(a) == len(b)
        assert all(_same(ra.to_dict(), rb.to_dict()) for ra, rb in zip(a, b))
    # classify_record gives the streaming detector's last report
    assert _same(classify_record(x, DT).to_dict(), a[-1].to_dict())


def test_bad_input_is_refused_with_a_reason():
    det = LcoDetector(DT)
    det.update(np.zeros(800), t0=0.0)
    with pytest.raises(ValueError, match="out-of-order"):
        det.update(np.zeros(40), t0=0.5)
    with pytest.raises(TypeError, match="unknown LCO threshold.*snr_mn"):
        LcoDetector(DT, snr_mn=3)
    with pytest.raises(ValueError, match="confidence"):
        LcoDetector(DT, confidence=1.5)
    with pytest.raises(ValueError, match="sample period"):
        LcoDetector(0.0)
    # a gap: the cycle in progress is dropped, classification resumes after it
    t = _t(70)
    x = 0.05 * np.sin(2 * math.pi * 1.6 * t) + _noise(t.size)
    det = LcoDetector(DT)
    reps = det.update(x[:16000], t0=0.0)
    reps += det.update(x[20000:], t0=20000 * DT)
    after = [r for r in reps if r.t > _cold_lco_time() + 4000 * DT]     # the cold-start evidence, and the gap
    assert after and all(r.classification == "limit_cycle" for r in after)
    assert not any(16000 * DT < r.t < 20000 * DT for r in reps if not math.isnan(r.period))
    # too short a record: unknown, with the reason
    r = classify_record(x[:400], DT)
    assert r.classification == "unknown" and r.reason


def test_envelope_growth_interval_covers_the_true_rate():
    rng = np.random.default_rng(11)
    t = np.arange(10) * 0.65
    hits = 0
    n = 400
    for _ in range(n):
        a = 0.05 * np.exp(0.03 * t) * np.exp(0.02 * rng.standard_normal(t.size))
        g, se, lo, hi = envelope_growth(t, a, 0.95)
        hits += lo <= 0.03 <= hi
    assert hits / n >= 0.93          # nominal 0.95 (the serial-correlation inflation widens it)
    g, se, lo, hi = envelope_growth(t, 0.05 * np.exp(-0.1 * t))
    assert g == pytest.approx(-0.1) and se == pytest.approx(0.0, abs=1e-12)


def test_helpers():
    assert commensurate(1.6, 2.4, 0.002, 4) == (3, 2)
    assert commensurate(1.63, 2.2, 0.00625, 4) is None
    x = _noise(8000, 2)
    assert noise_std(x + 0.01 * np.sin(2 * math.pi * 1.5 * np.arange(8000) * DT)) == pytest.approx(NOISE, rel=0.05)
    t = _t(60)
    lam = lyapunov_rosenstein(0.05 * np.sin(2 * math.pi * 1.6 * t) + _noise(t.size), DT, 1.6)
    assert abs(lam / 1.6) < 0.02
    th = LcoThresholds.from_kw(snr_min=12.0)
    assert th.snr_min == 12.0 and th.stop_amplitude == pytest.approx(math.radians(10))


# -- the fast numerics are the numpy/scipy computations they replace, to the last bit ------
def _rosenstein_reference(y, dt, f0, dim=4, horizon=6.0, points_per_cycle=24, max_refs=400):
    """Rosenstein's estimate with a scipy k-d tree query of the 2 theiler + 3 nearest points."""
    from scipy.spatial import cKDTree

    r = max(1, int(round(1.0 / (f0 * dt * points_per_cycle))))
    m = y.size // r
    z = y[: m * r].reshape(m, r).mean(axis=1)
    h = r * dt
    ppc = 1.0 / (f0 * h)
    tau = max(1, int(round(ppc / 4)))
    theiler = int(math.ceil(ppc))
    kmax = int(math.ceil(horizon * ppc))
    n = m - (dim - 1) * tau
    if n - kmax < 4 * theiler + 8:
        return math.nan
    z = (z - z.mean()) / np.std(z)
    emb = np.column_stack([z[i * tau: i * tau + n] for i in range(dim)])
    nref = n - kmax
    tree = cKDTree(emb[:nref])
    idx = np.arange(0, nref, max(1, nref // max_refs))
    dist, nb = tree.query(emb[idx], k=min(nref, 2 * theiler + 3))
    far = np.abs(nb - idx[:, None]) > theiler
    has = far.any(axis=1)
    first = np.argmax(far, axis=1)
    i_ref, j_ref, d0 = idx[has], nb[has, first[has]], dist[has, first[has]]
    i_ref, j_ref = i_ref[d0 > 0], j_ref[d0 > 0]
    if i_ref.size < 8:
        return math.nan
    ks = np.arange(kmax + 1)
    dd = np.linalg.norm(emb[i_ref[:, None] + ks[None, :]] - emb[j_ref[:, None] + ks[None, :]], axis=2)
    curve = np.mean(np.log(np.maximum(dd, 1e-300)), axis=0)
    sel = ks >= 0.5 * ppc
    return float(np.polyfit(ks[sel] * h, curve[sel], 1)[0])


def test_lyapunov_neighbour_search_is_the_k_d_tree_one():
    rng = np.random.default_rng(8)
    t = _t(60)
    signals = [0.05 * np.sin(2 * math.pi * 1.6 * t) + _noise(t.size, 9),                    # a line
               0.03 * np.sin(2 * math.pi * 1.63 * t) + 0.02 * np.sin(2 * math.pi * 2.2 * t),  # two tones
               roessler(60.0) + _noise(t.size, 10),                                          # chaotic
               np.cumsum(rng.standard_normal(t.size)) * 1e-4]                                # a random walk
    for y in signals:
        for f0, dim in ((1.6, 4), (2.9, 4), (1.1, 3), (1.6, 6), (0.7, 9)):
            seg = y[: int(rng.integers(20000, y.size))]
            assert lyapunov_rosenstein(seg, DT, f0, dim) == _rosenstein_reference(seg, DT, f0, dim), (f0, dim)


def test_welch_filters_block_means_and_periodicity_match_numpy_scipy():
    from scipy import signal

    from store_rig.monitor.lco.cycles import block_means
    from store_rig.monitor.lco.features import periodic_multiple, welch_psd

    rng = np.random.default_rng(12)
    for _ in range(200):
        n = int(rng.integers(16, 5000))
        y = np.cumsum(rng.standard_normal(n)) * 1e-3 + rng.uniform(0, 1) * np.sin(0.3 * np.arange(n))
        nper = int(min(n, rng.choice([n, 1200, 3200, int(rng.integers(16, 4000))])))
        fs = float(rng.choice([80.0, 800.0, 123.4]))
        f0, p0 = signal.welch(y, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="constant")
        f1, p1 = welch_psd(y, fs, nper)
        assert np.array_equal(f0, f1) and np.array_equal(p0, p1), (n, nper, fs)
        r = int(rng.integers(1, 140))
        for end in (False, True):
            m = (n // r) * r
            ref = (y[n - m:] if end else y[:m]).reshape(-1, r).mean(axis=1)
            assert np.array_equal(block_means(y, r, align_end=end), ref), (n, r, end)

    def periodic_reference(amp, per, k, pmax, tol):
        for p in range(1, pmax + 1):
            if amp.size < p * k:
                break
            a, T = amp[-p * k:], per[-p * k:]
            if all(a[c::p].mean() > 0 and np.max(np.abs(a[c::p] - a[c::p].mean())) <= tol * a[c::p].mean()
                   and np.max(np.abs(T[c::p] - T[c::p].mean())) <= tol * T[c::p].mean() for c in range(p)):
                return p
        return 0

    # the high-pass and the stop reference, chunk by chunk with their states carried over
    from store_rig.monitor.lco.cycles import lfilter_1d, sosfilt_1d

    sos = signal.butter(2, 0.3, btype="highpass", fs=800.0, output="sos")
    b, a = signal.butter(1, 0.02, fs=800.0)
    x = np.cumsum(rng.standard_normal(20000)) * 1e-4
    z_ref = z = signal.sosfilt_zi(sos) * x[0]
    r_ref = r = signal.lfilter_zi(b, a) * x[0]
    pos = 0
    while pos < x.size:
        c = x[pos:pos + int(rng.integers(1, 900))]
        pos += c.size
        (y_ref, z_ref), (y, z) = signal.sosfilt(sos, c, zi=z_ref), sosfilt_1d(sos, c, z)
        (q_ref, r_ref), (q, r) = signal.lfilter(b, a, c, zi=r_ref), lfilter_1d(b, a, c, r)
        assert np.array_equal(y, y_ref) and np.array_equal(z, z_ref)
        assert np.array_equal(q, q_ref) and np.array_equal(r, r_ref)

    hits = set()
    for _ in range(3000):
        n, k = int(rng.integers(1, 70)), int(rng.integers(2, 12))
        amp = 0.05 * (1 + rng.normal(0, rng.choice([1e-3, 0.02, 0.05]), n))
        amp[::2] *= 1.0 if rng.random() < 0.7 else 1.5
        per = 0.6 * (1 + rng.normal(0, rng.choice([1e-4, 0.02]), n))
        tol = float(np.max(np.abs(amp[-k:] - amp[-k:].mean())) / amp[-k:].mean()) if n >= k else 0.05
        p = periodic_multiple(amp, per, k, 4, tol)       # the tolerance at a class's exact deviation
        assert p == periodic_reference(amp, per, k, 4, tol)
        hits.add(p)
    assert {0, 1, 2} <= hits


def test_spectrum_is_updated_once_per_spectrum_update():
    from store_rig.monitor.lco.cycles import block_means
    from store_rig.monitor.lco.features import spectral_peaks

    t = _t(90)
    x = 0.03 * np.sin(2 * math.pi * 1.63 * t) + 0.025 * np.sin(2 * math.pi * 2.2 * t + 1.0) + _noise(t.size)
    calls = []

    class Counting(LcoDetector):
        def _spectrum_at(self, end):
            calls.append(end)
            return super()._spectrum_at(end)

    th = LcoThresholds()
    r = 10                                              # block means: r dt <= 1 / (4 f_max)
    det = Counting(DT)
    reps, checked = [], 0
    for i in range(0, x.size, 800):
        new = det.update(x[i:i + 800], t0=0.0 if i == 0 else None)
        reps += new
        # a report's frequencies: the peaks over the 60 s up to the latest update (a multiple
        # of 1 s of samples) at or before its end, of the high-passed signal the detector keeps
        for rep in new:
            upto = math.ceil(rep.t / DT - 1e-9) + 1      # the samples up to the cycle's end
            end = upto // 800 * 800
            y = det._ring_y.window(end, 48000)
            if y.size == 48000:
                f = spectral_peaks(block_means(y, r, align_end=True), r * DT, th.spectrum_segment, th.f_min,
                                   th.f_max, th.peak_rel_power, th.max_peaks)[0]
                assert np.array_equal(rep.frequencies, f), rep.t
                checked += 1
    assert checked > 30
    # one spectrum per update instant, not one per cycle
    assert len(reps) > 120
    assert len(calls) == len(set(calls)) <= 90 and all(e % 800 == 0 for e in calls)
    # spectrum_update <= dt: a spectrum at every cycle end (the method without the updates)
    calls.clear()
    reps_every = Counting(DT, spectrum_update=DT).update(x, t0=0.0)
    assert len(set(calls)) >= len([q for q in reps_every if q.t > 7.0]) - 1
    assert _classes(reps_every, after=50.0) == _classes(reps, after=50.0)
    with pytest.raises(ValueError, match="spectrum_update"):
        LcoDetector(DT, spectrum_update=120.0)


def test_blocks_are_paired_by_first_sample_as_the_node_pairs_them():
    """store_rig.monitor.pairing, the rule the lco_detector node and analyze share."""
    from store_rig.monitor.pairing import PATIENCE, BlockPairer

    sim = BlockPairer({"rvdt_pitch", "gust_probe"}, deterministic=True)
    assert sim.add(0, "rvdt_pitch", "x0") == []
    assert sim.add(40, "rvdt_pitch", "x1") == []
    assert sim.add(40, "gust_probe", "e1") == []               # block 0 still waits for its probe
    assert sim.add(0, "gust_probe", "e0") == [(0, {"rvdt_pitch": "x0", "gust_probe": "e0"}),
                                                (40, {"rvdt_pitch": "x1", "gust_probe": "e1"})]
    for k in range(PATIENCE + 2):                               # sim time: a missing probe stalls
        assert sim.add(40 * (k + 2), "rvdt_pitch", k) == []
    real = BlockPairer({"rvdt_pitch", "gust_probe"}, deterministic=False)
    out = [real.add(40 * k, "rvdt_pitch", k) for k in range(PATIENCE + 1)]
    assert out[:PATIENCE - 1] == [[]] * (PATIENCE - 1)          # real time: waits, then goes on
    assert out[PATIENCE - 1] == [(0, {"rvdt_pitch": 0})]

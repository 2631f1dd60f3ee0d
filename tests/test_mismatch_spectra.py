"""The joint whitening block of the noise model on long records and wide bands: the chunked
sum is the whole sum, the narrowed and tiled block keeps chi^2 statistics, and its memory
grows linearly with the record length."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import linalg

from store_rig.mismatch import model as M
from store_rig.mismatch import signals
from store_rig.mismatch import spectra as SP
from store_rig.mismatch import suite as SU

CHANNELS = ("rvdt_plunge", "accel_plunge")
#: a sensor chain whose own noise is far below the probe noise it sees, up to the probe
#: conditioning's 150 Hz (no anti-alias filter): the wide block of issue-sized records
QUIET = {"rvdt_plunge": {"quantization": 0.0, "noise_std": 2e-7},
         "accel_plunge": {"lowpass_hz": 0.0, "noise_std": 2e-3}, "gust_probe": {"lag": 0.0}}
TAPER = 200          # samples: the 0.25 s ramps of fit.TAPER_S at 800 Hz


@pytest.fixture(scope="module")
def noise(tmp_path_factory):
    """The noise model of the identification-lift plunge run with the quiet chain."""
    doc = SU.model_yaml("plunge")
    doc["sensors"] = QUIET
    cfg = SU.load_yaml_config(doc, str(tmp_path_factory.mktemp("quiet") / "model.yaml"))
    spec = M.nominal_spec(cfg)
    dt = 1.0 / cfg["run"]["sample_rate"]
    lin = M.linearisation(spec, cfg["run"]["airspeed"])
    lv = SP.NoiseLevels({c: cfg["sensors"][c]["noise_std"] for c in CHANNELS}, 1.0e-4, 0.0, signals.GUST_CUTOFF)
    return SP.NoiseModel(spec, lin, CHANNELS, lv, dt)


def _bins(nm, n):
    k = np.arange(1, (n - 1) // 2 + 1)
    g = nm.gust_gain(k / (n * nm.dt))
    sig = np.array([nm.levels.sigma[c] for c in CHANNELS])
    return k, g, sig


def test_block_covariance_in_chunks_is_the_whole_sum(noise, monkeypatch):
    """The grid sum taken in column chunks equals the one-chunk sum to rounding: Q terms in
    float64 err by at most Q eps times the sum of their magnitudes, which is C_kk on the
    diagonal and at most sqrt(C_kk C_ll) off it (Cauchy-Schwarz); the bound is 2 Q eps."""
    n = int(3.0 / noise.dt)
    w = signals.tukey(n, TAPER)
    bins = np.arange(9, 21)                                    # 3-7 Hz, around the 4.3 Hz mode
    C1, G1 = noise.block_covariance(n, w, bins, 1e-6)
    rows = bins.size * len(CHANNELS)
    monkeypatch.setattr(SP, "CHUNK_ELEMENTS", rows * 997)      # 997 grid columns a chunk: tens of chunks
    C2, G2 = noise.block_covariance(n, w, bins, 1e-6)
    q = 2 * math.ceil((bins.max() / (n * noise.dt) + SP.BLOCK_MARGIN) * 64 * n * noise.dt) + 1  # R <= 64
    for A, B in ((C1, C2), (G1, G2)):
        d = np.sqrt(np.real(np.diag(A)))
        assert np.all(np.abs(A - B) <= 2 * q * np.finfo(float).eps * np.outer(d, d))


def test_marginals_are_the_diagonal_blocks_of_the_joint_covariance(noise):
    """The bins narrowed away from a large block are whitened with their exact marginal
    covariance, computed by one circular convolution per channel pair; it must equal the
    diagonal (channels x channels) blocks of the joint covariance.  Tolerance: FFT rounding,
    of order eps log2(N_f) relative to the l2 norm of the inputs; 1e-9 of sqrt(C_kk C_ll)
    leaves a factor > 1e4 over that on this grid and is far below any statistical effect."""
    n = int(3.0 / noise.dt)
    w = signals.tukey(n, TAPER)
    bins = np.arange(3, 40)                                    # 1-13 Hz, the 4.3 Hz mode inside
    C, G = noise.block_covariance(n, w, bins)
    M0, Gm = noise.marginal_covariance(n, w, bins)
    nc = len(CHANNELS)
    for A, Mb in ((C, M0), (G, Gm)):
        diag = np.stack([A[j * nc:(j + 1) * nc, j * nc:(j + 1) * nc] for j in range(bins.size)])
        d = np.sqrt(np.real(np.einsum("kcc->kc", diag)))
        assert np.all(np.abs(diag - Mb) <= 1e-9 * d[:, :, None] * d[:, None, :])


def test_tiled_block_keeps_chi2_statistics(noise):
    """A block cut into tiles drops the correlation between tiles.  With the whitening of the
    tiles applied to a residual of the exact covariance C, chi^2 = sum lambda_i |u_i|^2 over
    the eigenvalues lambda of C_tiles^-1 C: its mean stays the number of dimensions D
    (the tiles hold the exact diagonal blocks), its variance is sum lambda^2 instead of D.
    Tolerance: at most 10 % more variance (5 % more standard deviation), so a 4-sigma
    significance threshold moves by less than 0.2 sigma.  Case: the fit part of a 60 s
    record (36 s), whose narrowed block (1030 rows) is cut in two at 8.9 Hz."""
    n = int(36.0 / noise.dt)
    w = signals.tukey(n, TAPER)
    k, g, sig = _bins(noise, n)
    tiles, _ = noise._joint_bins(n, k, g, sig)
    assert len(tiles) > 1
    pos = np.concatenate(tiles)
    C, _ = noise.block_covariance(n, w, k[pos])
    Ct = linalg.block_diag(*[noise.block_covariance(n, w, k[t], local=True)[0] for t in tiles])
    L = linalg.cholesky(Ct, lower=True)
    A = linalg.solve_triangular(L, linalg.solve_triangular(L, C, lower=True).conj().T, lower=True)
    lam = np.linalg.eigvalsh(0.5 * (A + A.conj().T))
    assert abs(lam.mean() - 1) < 1e-3
    assert np.mean(lam ** 2) < 1.10, (lam.min(), lam.max(), np.mean(lam ** 2))


def test_block_memory_grows_linearly_with_the_record(noise):
    """Memory of the joint block: per tile C, G and L (16 B x rows^2 each), plus one column
    chunk of the leakage matrix.  From a 15 s to a 60 s segment it may grow 4 x (linear);
    the block as chosen by the probe-noise share alone (what was held whole before) grows
    about 16 x (rows^2, rows proportional to the length) and would not fit."""
    def cost(seconds):
        n = int(seconds / noise.dt)
        k, g, sig = _bins(noise, n)
        tiles, _ = noise._joint_bins(n, k, g, sig)
        rows = [t.size * len(CHANNELS) for t in tiles]
        assert all(r <= SP.DENSE_ROWS for r in rows)
        gp = np.abs(g) ** 2 * noise.probe_noise_power(k / (n * noise.dt))[:, None]
        whole = int(np.sum(np.max(gp / (gp + sig[None, :] ** 2), axis=1) > SP.BLOCK_SHARE)) * len(CHANNELS)
        return 3 * 16 * sum(r * r for r in rows) + 16 * SP.CHUNK_ELEMENTS, 3 * 16 * whole ** 2

    (b15, w15), (b60, w60) = cost(15.0), cost(60.0)
    assert b60 <= 4 * b15, (b15, b60)
    assert w60 > 12 * w15                      # the old block: quadratic, the test can tell
    assert b60 < 1e9


def test_narrowed_block_keeps_chi2_statistics(noise):
    """A wide block narrowed to the bins within BLOCK_MARGIN of an unresolved mode: the bins
    dropped are whitened alone with their exact marginals.  Against the exact joint block of
    all the bins the probe noise dominates (here the held-out part of a 12 s record, 4.8 s:
    748 bins to 191 Hz, narrowed to 55): the mean of chi^2 per dimension stays 1 (exact
    marginals) and its variance grows by at most 10 % (the tolerance of the tiled test)."""
    n = int(4.8 / noise.dt)
    w = signals.tukey(n, TAPER)
    k, g, sig = _bins(noise, n)
    tiles, rest = noise._joint_bins(n, k, g, sig)
    assert rest.size > 10 * sum(t.size for t in tiles)
    pos = np.sort(np.concatenate(tiles + [rest]))
    C, _ = noise.block_covariance(n, w, k[pos])
    nc = len(CHANNELS)
    at = {p: i for i, p in enumerate(pos)}
    parts = [noise.block_covariance(n, w, k[t])[0] for t in tiles]
    M0, _ = noise.marginal_covariance(n, w, k[rest])
    Ca = np.zeros_like(C)
    for t, Ct in zip(tiles, parts):
        r = (np.array([at[p] for p in t])[:, None] * nc + np.arange(nc)).ravel()
        Ca[np.ix_(r, r)] = Ct
    for p, Mp in zip(rest, M0):
        Ca[at[p] * nc:(at[p] + 1) * nc, at[p] * nc:(at[p] + 1) * nc] = Mp
    L = linalg.cholesky(Ca, lower=True)
    A = linalg.solve_triangular(L, linalg.solve_triangular(L, C, lower=True).conj().T, lower=True)
    lam = np.linalg.eigvalsh(0.5 * (A + A.conj().T))
    assert abs(lam.mean() - 1) < 1e-6
    assert np.mean(lam ** 2) < 1.10, (lam.min(), lam.max(), np.mean(lam ** 2))

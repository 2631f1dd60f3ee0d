"""Noise model of the residual and the frequency-domain whitening the fits use.

The residual r_c = y_c - y_hat_c of a response channel c of a correct model is not white:
besides the channel's own white noise (variance sigma_c^2) it carries the probe noise, which
drives the simulation through the gust input and comes out shaped by the structure, and it
may carry an unmeasured broadband gust at the model (turbulence, one-sided PSD S_w).
Per DFT bin k of a tapered segment (window w) the residual vector R_k over the channels has
covariance::

    S_k = sum(w^2) [ diag(sigma_c^2) + (sigma_a^2 P_a(f_k) + S_w fs / 2) g_k g_k^H ]

g_k = G_c(f_k) is the gust-to-channel transfer function of the nominal model
(:func:`.model.gust_transfer`), sigma_a the white noise of the probe-derived gust angle and
P_a(f) the power response of the probe conditioning (:func:`.signals.gust_from_probe`).
The whitened residual z_k = L_k^-1 R_k (S_k = L_k L_k^H) has unit variance per real
component, so sum |z|^2 is chi^2 distributed with 2 dof per bin for a correct model.

The per-bin form holds where the common (gust-borne) part of the spectrum is smooth over a
few bins.  Near a lightly damped mode whose half-power band zeta f is narrower than the bin
spacing 1/T (the flutter configuration's 1.5 Hz plunge mode, zeta = 0.009, decays in 12 s
against a 13-19 s segment) the windowed DFT of the probe noise seen through the structure
leaks the resonance peak into the neighbouring bins and correlates them (adjacent-bin
correlation 0.2-0.6, variance off by 0.5-2.5 x on the suite's coupled records).  In the bins
where the probe noise carries more than :data:`BLOCK_SHARE` of a channel's variance the
residual is therefore whitened jointly, with the exact covariance of the windowed DFT of a
stationary process::

    C[(k,c),(l,d)] = sum_q W(f_k - f_q) W*(f_l - f_q) Phi_cd(f_q) / N_f
                     + delta_cd sigma_c^2 sum_t w_t^2 exp(-2 pi i (k - l) t / n)

(W: DFT of the window zero-padded R-fold, Phi_cd = (sigma_a^2 P_a + S_w fs/2) g_c g_d^*),
factored C = L L^H.  A process that starts at rest at the segment start (the model's
response to the probe noise on the fit part) differs from the stationary one by a free
response from the initial state, which (but for the fast aerodynamic and sensor-filter
states) lies in the span of the initial-state nuisance the fit projects out, so the
stationary form serves both segments.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np
from scipy import linalg

from . import model as M
from . import signals

if TYPE_CHECKING:
    from .recording import Recording


@dataclass
class NoiseLevels:
    """White noise standard deviations per channel (channel unit) and of the gust angle (rad)."""

    sigma: dict
    sigma_alpha: float
    probe_lag: float
    cutoff: float


#: bins where the probe noise exceeds this share of a channel's variance are whitened jointly
BLOCK_SHARE = 0.01
#: Hz beyond the highest jointly whitened bin over which the window's leakage is summed
BLOCK_MARGIN = 10.0
#: refinement of the frequency grid of that sum (grid step = bin spacing / R)
BLOCK_REFINE_MIN, BLOCK_REFINE_MAX = 4, 64
#: rows (bins x channels) of a joint block computed, factored and applied as one exact dense
#: matrix (cost rows^2 x grid points; the suite's blocks have at most 584 rows); a larger
#: block is narrowed to the bins near unresolved modes and cut into tiles of this size
#: (see :meth:`NoiseModel._joint_bins`)
DENSE_ROWS = 640
#: a mode is unresolved while its half-power band zeta f spans fewer bins than this
UNRESOLVED_BINS = 4.0
#: complex elements of one column chunk of the leakage matrix (bounds its memory to 64 MB)
CHUNK_ELEMENTS = 1 << 22


class NoiseModel:
    """Residual covariance per frequency for one model linearisation and set of channels."""

    def __init__(self, spec: M.ModelSpec, lin: M.Linear, channels: Iterable[str], levels: NoiseLevels, dt: float):
        self.spec = spec
        self.lin = lin
        self.channels = tuple(channels)
        self.levels = levels
        self.dt = dt
        self._cache: dict[tuple, Whitener] = {}
        self._parts: dict[tuple, tuple[list, Any]] = {}

    def gust_gain(self, f: np.ndarray) -> np.ndarray:
        """(n_f, C) transfer g_c(f) from gust angle at the model to each channel."""
        g = M.gust_transfer(self.spec, self.lin, f, self.dt, self.channels)
        return np.stack([g[c] for c in self.channels], axis=1)

    def probe_noise_power(self, f: np.ndarray) -> np.ndarray:
        """sigma_a^2 P_a(f): per-sample variance density of the gust noise passed to the model."""
        lv = self.levels
        pa = signals.lowpass_power_response(f, self.dt, lv.cutoff) * (1 + (2 * math.pi * f * lv.probe_lag) ** 2)
        return lv.sigma_alpha ** 2 * pa

    def whitener(self, n: int, window: np.ndarray, s_w: float = 0.0) -> "Whitener":
        key = (n, float(window.sum()), float((window ** 2).sum()), s_w)
        if key in self._cache:
            return self._cache[key]
        f = np.fft.rfftfreq(n, self.dt)
        k = np.arange(1, (n - 1) // 2 + 1)        # exclude DC and Nyquist
        fk = f[k]
        g = self.gust_gain(fk)
        w2 = float(np.sum(window ** 2))
        sig = np.array([self.levels.sigma[c] for c in self.channels])
        common = self.probe_noise_power(fk) + s_w / (2 * self.dt)
        S = w2 * (np.einsum("kc,kd->kcd", g, np.conj(g)) * common[:, None, None]
                  + np.diag(sig ** 2)[None, :, :])
        blocks, (rest, M0, Gm) = self._joint_blocks(n, window, k, g, sig, s_w)
        S[rest] = M0 + s_w * Gm                    # narrowed away: the exact per-bin marginals
        nc = len(self.channels)
        for block in blocks:                       # per-bin marginals of the joint covariance
            for j, p in enumerate(block.pos):
                S[p] = block.C[j * nc:(j + 1) * nc, j * nc:(j + 1) * nc]
        L = np.linalg.cholesky(S)
        Linv = np.linalg.inv(L)
        wh = Whitener(n, window, k, fk, Linv, self.channels, g, S, tuple(blocks))
        self._cache[key] = wh
        return wh

    def _joint_blocks(self, n: int, window: np.ndarray, k: np.ndarray, g: np.ndarray, sig: np.ndarray,
                      s_w: float) -> tuple[list[Block], Any]:
        """The jointly whitened tiles of bins, each with C = C0 + s_w G factored, and the
        bins narrowed away from a large block with their exact marginals (C0 and G are computed
        once per segment and kept: a new unmeasured-gust PSD only refactors)."""
        key = (n, float(window.sum()), float((window ** 2).sum()))
        if key not in self._parts:
            tiles, rest = self._joint_bins(n, k, g, sig)
            parts = [(pos, *self.block_covariance(n, window, k[pos], 0.0, local=len(tiles) > 1))
                     for pos in tiles]
            self._parts[key] = (parts, (rest, *self.marginal_covariance(n, window, k[rest])))
        parts, rest = self._parts[key]
        out = []
        for pos, C0, G in parts:
            C = C0 + s_w * G if s_w else C0
            out.append(Block(pos, linalg.cholesky(C, lower=True), C, G))
        return out, rest

    def _joint_bins(self, n: int, k: np.ndarray, g: np.ndarray, sig: np.ndarray) -> tuple[list, np.ndarray]:
        """Positions (into the used bins) of the tiles whitened jointly, and of the bins
        narrowed away from the block (whitened per bin with their exact marginal covariance,
        :meth:`marginal_covariance`).  The block: the bins where the
        probe noise carries more than :data:`BLOCK_SHARE` of some channel's variance (chosen
        without the unmeasured-gust PSD, which would spread the block over the whole
        structural band) -- one tile, exact, while it has at most :data:`DENSE_ROWS` rows.

        A larger block (a channel whose own noise is far below the probe noise it sees, over
        a wide band; long records) keeps only the bins within :data:`BLOCK_MARGIN` of a mode
        the bins do not resolve (half-power band below :data:`UNRESOLVED_BINS` bins): the
        leakage that correlates bins comes from such peaks and the window's kernel carries it
        over a few Hz (normalized correlation 1e-2 at 5 Hz, below 1e-3 beyond 10 Hz, measured
        on 7.2 s and 36 s segments); elsewhere the gust-borne spectrum is smooth over the bins
        and each bin is whitened alone with the exact marginal.  What is left is cut into consecutive tiles of at most
        :data:`DENSE_ROWS` rows; the correlation between tiles is dropped, and so is the leakage
        into a tile from beyond :data:`BLOCK_MARGIN` of it."""
        nc = len(self.channels)
        df = 1.0 / (n * self.dt)
        fk = k * df
        gp = np.abs(g) ** 2 * self.probe_noise_power(fk)[:, None]
        share = np.max(gp / (gp + sig[None, :] ** 2), axis=1)
        pos = np.flatnonzero(share > BLOCK_SHARE)
        if pos.size * nc <= DENSE_ROWS:
            return ([pos] if pos.size else []), pos[:0]
        near = np.zeros(pos.size, dtype=bool)
        for fm, z in M.modes(self.lin):
            if fm > 0 and 0 < z < 0.3 and z * fm < UNRESOLVED_BINS * df:
                near |= np.abs(fk[pos] - fm) <= BLOCK_MARGIN
        kept = pos[near]
        per = max(1, DENSE_ROWS // nc)
        return [kept[i:i + per] for i in range(0, kept.size, per)], pos[~near]

    def _grid(self, n: int, window: np.ndarray, bins: np.ndarray, local: bool = False) -> tuple:
        """The refined grid of :meth:`block_covariance`: refinement R, its length N_f = n R,
        the zero-padded window DFT W (N_f), the grid indices q, the gust gain g(f_q) (conjugate
        at negative f) and the probe-noise power sigma_a^2 P_a(|f_q|)."""
        df = 1.0 / (n * self.dt)
        bw = [z * fm for fm, z in M.modes(self.lin) if fm > 0 and 0 < z < 0.3]
        R = BLOCK_REFINE_MIN if not bw else int(np.clip(math.ceil(2.0 * df / min(bw)), BLOCK_REFINE_MIN, BLOCK_REFINE_MAX))
        nf = n * R
        W = np.fft.fft(np.asarray(window, dtype=float), nf)
        q_max = int(math.ceil((bins.max() * df + BLOCK_MARGIN) * R / df))
        q_min = int(math.floor((bins.min() * df - BLOCK_MARGIN) * R / df)) if local else -q_max
        q = np.arange(q_min, q_max + 1)
        fa = np.abs(q) * df / R
        g = self.gust_gain(np.where(fa > 0, fa, df / R))
        g = np.where((q < 0)[:, None], np.conj(g), g)
        return R, nf, W, q, g, self.probe_noise_power(fa)

    def marginal_covariance(self, n: int, window: np.ndarray, bins: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The per-bin (channels x channels) blocks of :meth:`block_covariance` and of its
        derivative, (n_bins, C, C) each, at a cost independent of the number of bins:
        sum_q |W(f_k - f_q)|^2 Phi_cd(f_q) / N_f is one circular convolution on the grid (an
        FFT of length N_f per channel pair), plus sigma_c^2 sum_t w_t^2."""
        nc = len(self.channels)
        M0 = np.zeros((bins.size, nc, nc), dtype=complex)
        Gm = np.zeros_like(M0)
        if not bins.size:
            return M0, Gm
        R, nf, W, q, g, probe = self._grid(n, window, bins)
        K = np.fft.fft(np.abs(W) ** 2)
        at = (bins * R) % nf
        w2 = float(np.sum(np.asarray(window, dtype=float) ** 2))
        for c in range(nc):
            for d in range(c, nc):
                phi = np.zeros(nf, dtype=complex)
                phi[q % nf] = g[:, c] * np.conj(g[:, d])
                Gm[:, c, d] = np.fft.ifft(K * np.fft.fft(phi))[at] / (nf * 2 * self.dt)
                phi[q % nf] *= probe
                M0[:, c, d] = np.fft.ifft(K * np.fft.fft(phi))[at] / nf
                M0[:, d, c], Gm[:, d, c] = np.conj(M0[:, c, d]), np.conj(Gm[:, c, d])
            M0[:, c, c] = M0[:, c, c].real + self.levels.sigma[self.channels[c]] ** 2 * w2
            Gm[:, c, c] = Gm[:, c, c].real
        return M0, Gm

    def block_covariance(self, n: int, window: np.ndarray, bins: np.ndarray,
                         s_w: float = 0.0, local: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Joint covariance of the windowed DFT (bins ``bins`` of an ``n``-sample segment, all
        channels, bin-major) of the residual of a correct model, and its derivative with
        respect to the unmeasured-gust PSD S_w (rad^2/Hz).

        Gust-borne part: Phi_cd(f) = (sigma_a^2 P_a(f) + S_w fs/2) g_c(f) g_d(f)^* through the
        window's spectrum W, summed on a grid R times finer than the bins (R puts 2 grid steps
        in the narrowest mode's half-power band; the sum of a Lorentzian on a grid of step h
        errs by ~exp(-2 pi zeta f / h)) over |f| <= f_max + :data:`BLOCK_MARGIN` (``local``:
        over f_min - margin <= f <= f_max + margin only, for a tile of a narrowed block).
        Sensors: sigma_c^2 sum_t w_t^2 e^{-2 pi i (k - l) t / n}, exactly.  The grid is taken
        in column chunks of :data:`CHUNK_ELEMENTS`, so memory is rows^2, not rows x grid."""
        dt = self.dt
        R, nf, W, q, g, probe = self._grid(n, window, bins, local)
        nc = len(self.channels)
        rows = bins.size * nc
        step = max(1, CHUNK_ELEMENTS // rows)       # columns of B held at a time
        C = np.zeros((rows, rows), dtype=complex)
        G = np.zeros((rows, rows), dtype=complex)
        for a in range(0, q.size, step):
            sl = slice(a, a + step)
            B = np.empty((rows, q[sl].size), dtype=complex)
            for j, kb in enumerate(bins):
                Wk = W[(kb * R - q[sl]) % nf]          # W(f_k - f_q)
                B[j * nc:(j + 1) * nc] = (Wk[:, None] * g[sl]).T / math.sqrt(nf)
            C += (B * probe[None, sl]) @ B.conj().T
            G += B @ B.conj().T
        G /= 2 * dt
        C += s_w * G
        Ew = np.fft.fft(np.asarray(window, dtype=float) ** 2)
        Wd = Ew[(bins[:, None] - bins[None, :]) % n]
        for ci, c in enumerate(self.channels):
            C[ci::nc, ci::nc] += self.levels.sigma[c] ** 2 * Wd
        return 0.5 * (C + C.conj().T), 0.5 * (G + G.conj().T)


@dataclass
class Whitener:
    """Maps residual time series (one per channel, one segment) to a whitened real vector."""

    n: int
    window: np.ndarray
    bins: np.ndarray
    f: np.ndarray
    Linv: np.ndarray          # (n_f, C, C)
    channels: tuple
    g: np.ndarray             # (n_f, C) gust transfer
    S: np.ndarray             # (n_f, C, C) covariance (per bin; the joint blocks' marginals there)
    blocks: tuple = ()        # the jointly whitened tiles of bins near narrow modes (Block)

    def spectra(self, series: dict) -> np.ndarray:
        """(n_f, C) DFT of the tapered series at the used bins."""
        X = np.stack([np.fft.rfft(self.window * series[c])[self.bins] for c in self.channels], axis=1)
        return X

    def whiten_spectra(self, X: np.ndarray) -> np.ndarray:
        """L^-1 X: per bin, and jointly over each tile of bins near narrow modes."""
        z = np.einsum("kcd,kd->kc", self.Linv, X)
        for b in self.blocks:
            zb = linalg.solve_triangular(b.L, X[b.pos].ravel(), lower=True, check_finite=False)
            z[b.pos] = zb.reshape(b.pos.size, X.shape[1])
        return z

    def __call__(self, series: dict) -> np.ndarray:
        z = self.whiten_spectra(self.spectra(series))
        return math.sqrt(2.0) * np.concatenate([z.real.ravel(), z.imag.ravel()])

    @property
    def dof(self) -> int:
        return 2 * len(self.bins) * len(self.channels)

    def turbulence_terms(self, X: np.ndarray, sel: np.ndarray, c: float) -> tuple[np.ndarray, np.ndarray]:
        """(b_i, r_i) with which the log-likelihood gain of an unmeasured-gust PSD s over the
        bins ``sel`` (boolean over the bins) of residual spectra X is
        sum_i [s r_i / (1 + s b_i) - log(1 + s b_i)].

        Per bin (S_k = S0_k + s c g g^H, c = sum(w^2) / (2 dt)): b = c g^H S0^-1 g,
        r = c |g^H S0^-1 X_k|^2.  Jointly whitened bins (S = C0 + s G): with z = L0^-1 X and
        L0^-1 G L0^-H = U diag(lambda) U^H, b = lambda and r = lambda |U^H z|^2."""
        per = sel.copy()
        bs, rs = [], []
        for block in self.blocks:
            inb = sel[block.pos]
            per[block.pos] = False
            if np.any(inb):
                b, r = block.turbulence_terms(X, inb)
                bs.append(b)
                rs.append(r)
        Sinv = np.linalg.inv(self.S[per])
        g = self.g[per]
        a = np.einsum("kcd,kd->kc", Sinv, g)
        bs.append(c * np.real(np.einsum("kc,kc->k", np.conj(g), a)))
        rs.append(c * np.abs(np.einsum("kc,kc->k", np.conj(a), X[per])) ** 2)
        return np.concatenate(bs), np.concatenate(rs)


@dataclass
class Block:
    """Bins whitened jointly: positions (into the used bins), the lower Cholesky factor L of
    their covariance C (bin-major, channels inner) and dC/dS_w = G."""

    pos: np.ndarray
    L: np.ndarray
    C: np.ndarray
    G: np.ndarray

    def turbulence_terms(self, X: np.ndarray, inb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lambda_i, lambda_i |u_i^H z|^2) over the block's bins ``inb`` (boolean over the
        block): their marginal covariance C0 = L0 L0^H, z = L0^-1 X, and the eigenpairs of
        L0^-1 G L0^-H (a turbulence PSD s adds s G to C0)."""
        nc = X.shape[1]
        idx = (np.flatnonzero(inb)[:, None] * nc + np.arange(nc)[None, :]).ravel()
        L0 = linalg.cholesky(self.C[np.ix_(idx, idx)], lower=True)
        half = linalg.solve_triangular(L0, self.G[np.ix_(idx, idx)], lower=True)       # L0^-1 G
        Gt = linalg.solve_triangular(L0, half.conj().T, lower=True)                     # L0^-1 G L0^-H
        lam, U = np.linalg.eigh(0.5 * (Gt + Gt.conj().T))
        z = linalg.solve_triangular(L0, X[self.pos[inb]].ravel(), lower=True)
        keep = lam > 1e-12 * max(float(lam.max()), 1e-300)
        return lam[keep], lam[keep] * np.abs(U[:, keep].conj().T @ z) ** 2


def estimate_levels(rec: Recording, spec: M.ModelSpec, channels: Iterable[str],
                    cutoff: float = signals.GUST_CUTOFF) -> NoiseLevels:
    """White noise of each response channel and of the probe, read off the recording's
    high-frequency floor (nothing but noise lives there); the probe's in gust-angle units."""
    sig = {c: signals.white_noise_std(rec.channels[c], rec.dt) for c in channels}
    probe = M.PROBE
    sp = signals.white_noise_std(rec.channels[probe], rec.dt)
    pm = spec.sensors[probe]
    u = float(np.median(M.airspeed_series(spec.cfg, rec.n, rec.dt)))
    q = 0.5 * spec.rp.rho * u * u
    sigma_alpha = sp / (pm.gain * spec.rp.probe_gain * q) if q > 0 else 0.0
    return NoiseLevels(sig, sigma_alpha, pm.lag, cutoff)

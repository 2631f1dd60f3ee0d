"""Steps 5-6: show the fit improve and write it down.

- per-channel NRMSE, rms(residual) / rms(measured), before and after, on the fit part and on
  the held-out part, beside the noise floor (noise std / signal std: what a perfect model
  reaches);
- the information criterion: whitened chi^2 and BIC = chi^2 + k ln N of the nominal and the
  final model on the fit part (k: parameters of the terms), and the held-out chi^2;
- residual whiteness: the whitened residual's chi^2/dof and the Ljung-Box statistic of its
  first 20 autocorrelations per channel (a correct model leaves white noise);
- figures (matplotlib, Agg): overlay of recording, nominal and final model with residuals;
  residual against state (missing-force curves, restoring-force surface, equation-error
  residual); residual spectrum before and after;
- the ten-second summary, ``report.md``, and the JSON of the fixed schema::

    {"verdict": str, "findings": [{"effect", "equation", "parameters": {name: {"value",
     "stderr", "unit"}}, "evidence", "nrmse_before", "nrmse_after",
     "heldout_nrmse_before", "heldout_nrmse_after"}]}

  with one key added: ``"detection_limits"``, a list of ``{"effect", "equation",
  "parameter", "value", "unit", "meaning"}`` for the terms not found (:mod:`.detect`), and,
  when two terms fit equally, ``"ambiguity"``: both candidates with their evidence, the chi^2
  difference and likelihood ratio, and the proposed test (:mod:`.ambiguity`, :mod:`.design`).
"""
from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import stats

from . import ambiguity as AMB
from . import locate as L
from . import signals
from .design import DESIGN_S

if TYPE_CHECKING:
    from .ambiguity import Ambiguity
    from .diagnose import Diagnosis
    from .fit import Evaluation, FitResult, Problem

LJUNG_BOX_LAGS = 20


def to_json(d: Diagnosis) -> dict:
    """The diagnosis in the schema of the issue (findings ranked, most significant first)."""
    out: dict[str, Any] = {"verdict": d.verdict, "findings": []}
    for f in d.findings:
        out["findings"].append({
            "effect": f.effect.name,
            "equation": f.equation,
            "parameters": {k: {"value": float(v), "stderr": float(e) if math.isfinite(e) else None, "unit": u}
                           for k, (v, e, u) in f.parameters.items()},
            "evidence": f.evidence,
            "nrmse_before": float(f.nrmse_before),
            "nrmse_after": float(f.nrmse_after),
            "heldout_nrmse_before": float(f.heldout_nrmse_before),
            "heldout_nrmse_after": float(f.heldout_nrmse_after),
        })
    if d.ambiguity is not None:
        out["ambiguity"] = AMB.to_json(d.ambiguity)
    out["detection_limits"] = [
        {"effect": l.effect, "equation": l.equation, "parameter": l.parameter,
         "value": float(l.value) if math.isfinite(l.value) else None, "unit": l.unit, "meaning": l.meaning}
        for l in d.limits]
    return out


def write_json(d: Diagnosis, path: str) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)) or ".", exist_ok=True)
    with open(path, "w") as fh:
        json.dump(to_json(d), fh, indent=2)
        fh.write("\n")


# -- numbers --------------------------------------------------------------------------------------

def final_result(d: Diagnosis) -> FitResult:
    if d.final is not None:
        return d.final.result
    return d.nominal


def nrmse_table(d: Diagnosis) -> list[dict]:
    pb = d.problem
    nom, fin = d.nominal, final_result(d)
    rows = []
    for c in pb.channels:
        rows.append({"channel": c,
                     "fit_before": pb.nrmse(nom.fit, "fit")[c], "fit_after": pb.nrmse(fin.fit, "fit")[c],
                     "held_before": pb.nrmse(nom.held, "held")[c], "held_after": pb.nrmse(fin.held, "held")[c],
                     "noise_floor_held": pb.noise_nrmse("held")[c]})
    return rows


def information(d: Diagnosis) -> dict:
    pb = d.problem
    nom, fin = d.nominal, final_result(d)
    n = pb.segments["fit"].whitener.dof
    k = fin.n_params
    return {"N_fit": n, "k": k,
            "chi2_fit_nominal": nom.fit.chi2, "chi2_fit_final": fin.fit.chi2,
            "bic_nominal": nom.fit.chi2, "bic_final": fin.fit.chi2 + k * math.log(n),
            "aic_nominal": nom.fit.chi2, "aic_final": fin.fit.chi2 + 2 * k,
            "chi2_held_nominal": nom.held.chi2, "chi2_held_final": fin.held.chi2,
            "dof_held": pb.segments["held"].whitener.dof}


def whitened_series(pb: Problem, ev: Evaluation, segment: str = "all") -> dict:
    """Per-channel residual divided by its noise model in frequency, back in time (unit variance)."""
    seg = pb.segments[segment]
    wh = seg.whitener
    X = wh.spectra(ev.resid)
    S = np.real(np.einsum("kcc->kc", wh.S))
    n = seg.k1 - seg.k0
    out = {}
    for i, c in enumerate(pb.channels):
        full = np.zeros(n // 2 + 1, dtype=complex)
        full[wh.bins] = X[:, i] / np.sqrt(S[:, i])
        out[c] = np.fft.irfft(full, n) * math.sqrt(n)
    return out


def ljung_box(x: np.ndarray, lags: int = LJUNG_BOX_LAGS) -> tuple[float, float]:
    x = x - np.mean(x)
    n = len(x)
    den = float(x @ x)
    r = np.array([float(x[:-k] @ x[k:]) / den for k in range(1, lags + 1)])
    q = n * (n + 2) * float(np.sum(r ** 2 / (n - np.arange(1, lags + 1))))
    return q, float(stats.chi2.sf(q, lags))


def whiteness(d: Diagnosis) -> dict:
    pb = d.problem
    out = {}
    s_w = pb.s_w
    for name, spec in (("before", d.nominal.spec), ("after", final_result(d).spec)):
        pb.set_turbulence(0.0 if name == "before" else s_w)     # nominal: no turbulence term
        ev = pb.evaluate(spec, "all")
        ws = whitened_series(pb, ev)
        out[name] = {"chi2_per_dof": ev.reduced,
                     "ljung_box": {c: ljung_box(ws[c][pb.segments['all'].window > 0.99]) for c in pb.channels}}
    pb.set_turbulence(s_w)
    return out


# -- figures --------------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


UNITS = {"rvdt_plunge": "m", "rvdt_pitch": "rad", "accel_plunge": "m/s^2", "accel_pitch": "rad/s^2"}


def fig_overlay(d: Diagnosis, path: str) -> None:
    plt = _plt()
    pb = d.problem
    nom = pb.evaluate(d.nominal.spec, "all")
    fin = pb.evaluate(final_result(d).spec, "all")
    t = pb.rec.t
    C = len(pb.channels)
    fig, axes = plt.subplots(C, 2, figsize=(13, 2.6 * C), squeeze=False, gridspec_kw={"width_ratios": [3, 1]})
    ks = pb.segments["held"].k0
    for i, c in enumerate(pb.channels):
        ax = axes[i, 0]
        ax.plot(t, pb.y[c], color="0.6", lw=0.5, label="recording")
        ax.plot(t, nom.pred[c], color="C0", lw=0.8, label="nominal model")
        ax.plot(t, fin.pred[c], color="C3", lw=0.8, ls="--", label="with the terms found")
        ax.axvline(t[ks], color="k", lw=0.6, ls=":")
        ax.set_ylabel(f"{c} [{UNITS[c]}]")
        if i == 0:
            ax.legend(loc="upper right", fontsize=7, ncol=3)
            ax.set_title("overlay (dotted line: fit part | held-out part)")
        ax2 = axes[i, 1]
        sm = lambda r: signals.lowpass_zero_phase(r, pb.dt, 20.0)
        ax2.plot(t, sm(nom.resid[c]), color="C0", lw=0.6, label="residual, nominal (20 Hz low-pass)")
        ax2.plot(t, sm(fin.resid[c]), color="C3", lw=0.6, label="residual, final")
        ax2.axhline(pb.levels.sigma[c], color="k", lw=0.5, ls=":")
        ax2.axhline(-pb.levels.sigma[c], color="k", lw=0.5, ls=":")
        if i == 0:
            ax2.legend(fontsize=6)
            ax2.set_title("residuals (dotted: noise std)")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_state(d: Diagnosis, path: str) -> None:
    plt = _plt()
    loc = d.location
    eqs = [e for e in ("plunge", "pitch") if e in loc.surface]
    if not eqs:
        return
    fig, axes = plt.subplots(len(eqs), 4, figsize=(15, 3.4 * len(eqs)), squeeze=False)
    for r, eq in enumerate(eqs):
        for j, var in enumerate(("displacement", "velocity")):
            ax = axes[r, j]
            cur = next((c for c in loc.curves if c.equation == eq and c.variable == var), None)
            if cur is None:
                continue
            ax.errorbar(cur.centers, cur.force, yerr=2 * cur.stderr, fmt="o-", ms=3, capsize=2)
            ax.axhline(0, color="k", lw=0.5)
            ax.axvline(0, color="k", lw=0.5)
            ax.set_xlabel(f"{eq} {var} [{cur.unit_x}]")
            ax.set_ylabel(f"missing force [{cur.unit_f}]")
            ax.set_title(f"{eq} equation: missing force vs {var} (+-2 sigma)", fontsize=8)
        ex, ev_, grid, gerr = loc.surface[eq]
        ax = axes[r, 2]
        im = ax.pcolormesh(ex, ev_, grid.T, cmap="RdBu_r", shading="flat",
                           vmin=-np.nanmax(np.abs(grid)), vmax=np.nanmax(np.abs(grid)))
        fig.colorbar(im, ax=ax)
        ax.set_xlabel("displacement")
        ax.set_ylabel("velocity")
        ax.set_title("restoring-force surface of the residual", fontsize=8)
        ax = axes[r, 3]
        ee = loc.ee.get(eq)
        if ee is not None:
            bins = np.quantile(ee["v"], np.linspace(0, 1, 21))
            idx = np.clip(np.searchsorted(bins, ee["v"]) - 1, 0, 19)
            mean = [np.mean(ee["force"][idx == b]) if np.any(idx == b) else np.nan for b in range(20)]
            ax.plot(ee["v"][::7], ee["force"][::7], ",", color="0.6")
            ax.plot(0.5 * (bins[1:] + bins[:-1]), mean, "o-", color="C3", ms=3)
            ax.set_xlabel(f"{eq} velocity")
            ax.set_ylabel(f"equation-error residual [{ee['unit']}]")
            ax.set_title(f"Eq. ({1 if eq == 'plunge' else 2}) equation error vs velocity (bin means)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _smooth_spectrum(z2: np.ndarray, k: int = 9) -> np.ndarray:
    ker = np.ones(k) / k
    return np.convolve(z2, ker, mode="same")


def fig_spectrum(d: Diagnosis, path: str) -> None:
    plt = _plt()
    pb = d.problem
    seg = pb.segments["all"]
    wh = seg.whitener
    C = len(pb.channels)
    fig, axes = plt.subplots(C, 1, figsize=(11, 2.5 * C), squeeze=False, sharex=True)
    S = np.real(np.einsum("kcc->kc", wh.S))
    for name, spec, col in (("nominal", d.nominal.spec, "C0"), ("final", final_result(d).spec, "C3")):
        ev = pb.evaluate(spec, "all")
        X = wh.spectra(ev.resid)
        for i, _c in enumerate(pb.channels):
            z2 = np.abs(X[:, i]) ** 2 / S[:, i]
            axes[i, 0].semilogy(wh.f, _smooth_spectrum(z2), color=col, lw=0.7, label=name)
    lines = L.excitation_lines(pb.drive.alpha_g, pb.dt)
    for i, c in enumerate(pb.channels):
        ax = axes[i, 0]
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        for fl in lines:
            ax.axvline(fl, color="0.7", lw=0.5)
        for fm, zeta in L.M.modes(pb.lin):
            if fm > 0.2 and zeta < 0.3:
                ax.axvline(fm, color="C2", lw=0.6, ls="--")
        ax.set_xscale("log")
        ax.set_xlim(0.2, 0.45 / pb.dt)
        ax.set_ylabel(f"{c}\nresidual / noise model")
        if i == 0:
            ax.legend(fontsize=7)
            ax.set_title("residual spectrum before/after (1 = noise; grey: gust lines, green: modes)")
    axes[-1, 0].set_xlabel("f [Hz]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- the written report ----------------------------------------------------------------------------

def markdown(d: Diagnosis) -> str:
    pb = d.problem
    a = d.step1.alignment
    lines = ["# Model-mismatch diagnosis", "", f"Recording: {pb.rec.source}  ",
             f"Model: {pb.spec0.cfg.get('source', {}).get('run_file', '?')}  ",
             f"Run: {pb.dof_mode}, u = {pb.spec0.cfg['run']['airspeed']:g} m/s, "
             f"theta0 = {pb.spec0.cfg['run']['theta0_deg']:g} deg, {pb.rec.duration:.1f} s at {1 / pb.dt:g} Hz; "
             f"fit on the first {100 * pb.fit_share:.0f} %, judged on the rest", "",
             "## Summary", "", "```", d.summary, "```", "", f"Verdict: {d.verdict}", "",
             "## Step 1: nominal simulation and alignment", "",
             f"- time shift probe -> structure: {1e3 * a['lag_estimated_s']:.2f} ms estimated, "
             f"{1e3 * a['lag_applied_s']:.2f} ms removed (shifts below {1e3 * a['lag_limit_s']:.0f} ms are left to the library)",
             "- offsets: " + ", ".join(f"{c} {v:.3g}" for c, v in a["offsets"].items()),
             "- initial-state correction: " + ", ".join(f"{k} {v:.3g}" for k, v in a["initial_state_correction"].items()),
             "- noise std from the recording's high-frequency floor (declared by the DAQ): " +
             ", ".join(f"{c} {v:.3g} ({a['declared_noise_std'].get(c)})" for c, v in a["noise_std"].items()),
             f"- probe noise as gust angle: {a['gust_noise_std_rad']:.3g} rad", "",
             "## Step 2: where the residual lives (nominal model)", ""]
    lines += [f"- {s}" for s in d.location.summary_lines()]
    lines += ["", "| band | kind | chi2 | dof | p |", "|---|---|---|---|---|"]
    for b in sorted(d.location.bands, key=lambda b: -(b.chi2 - b.dof))[:12]:
        lines.append(f"| {b.label} | {b.kind} | {b.chi2:.0f} | {b.dof} | {b.p:.2g}{' *' if b.significant else ''} |")
    lines += ["", "## Step 3: candidate terms", "",
              "| rank | term | chi2 drop fit | chi2 drop held-out | BIC gain | significant | parameters |",
              "|---|---|---|---|---|---|---|"]
    for i, c in enumerate(d.ranking):
        pars = ", ".join(f"{k} {v:.3g} +- {e:.2g}" for k, (v, e, u) in c.effect.reported(c.result.values, c.result.cov).items())
        lines.append(f"| {i + 1} | {c.key} | {c.d_fit:.1f} | {c.d_held:.1f} | {c.bic:.1f} | {'yes' if c.significant else 'no'} | {pars} |")
    lines += ["", "## Step 4: model with the terms found", ""]
    if d.final is not None:
        lines.append(f"- {d.final.note}")
        fr = d.final.result
        sd = np.sqrt(np.clip(np.diag(fr.cov), 0, None))
        o = 0
        for e in fr.effects:
            for p in e.params:
                lines.append(f"- {e.key}.{p.name} = {fr.values[o]:.4g} +- {sd[o]:.2g} {p.unit}")
                o += 1
    for f in d.findings:
        lines.append(f"- **{f.effect.name}** ({f.equation}): " + ", ".join(
            f"{k} = {v:.4g} +- {e:.2g} {u}" for k, (v, e, u) in f.parameters.items()) + f". Evidence: {f.evidence}")
    if not d.findings:
        lines.append("- no term added")
    lines += ambiguity_markdown(d)
    lines += ["", "## Detection limits of the terms not found", "",
              "Smallest size of each term this recording reveals: at this size the term's expected chi^2 gains "
              "reach the significance rule (found about half the time; twice the size, almost always).", "",
              "| term | parameter | limit | unit | Fisher information fit / held-out |", "|---|---|---|---|---|"]
    for l in d.limits:
        info = "-" if l.kind == "reach" else f"{l.info_fit:.3g} / {l.info_held:.3g}"
        val = f"{l.value:.3g}" + (f" (largest measured amplitude: {l.meaning})" if l.kind == "reach" else "")
        lines.append(f"| {l.key} | {l.parameter} | {val} | {l.unit} | {info} |")
    lines += ["", "## Step 5: fit before and after", "",
              "| channel | NRMSE fit before | after | NRMSE held-out before | after | noise floor |", "|---|---|---|---|---|---|"]
    for r in nrmse_table(d):
        lines.append(f"| {r['channel']} | {100 * r['fit_before']:.3f} % | {100 * r['fit_after']:.3f} % | "
                     f"{100 * r['held_before']:.3f} % | {100 * r['held_after']:.3f} % | {100 * r['noise_floor_held']:.3f} % |")
    ic = information(d)
    lines += ["", f"Information criterion (fit part, N = {ic['N_fit']}): whitened chi2 {ic['chi2_fit_nominal']:.0f} -> "
              f"{ic['chi2_fit_final']:.0f}; BIC {ic['bic_nominal']:.0f} -> {ic['bic_final']:.0f} (k = {ic['k']}); "
              f"AIC {ic['aic_nominal']:.0f} -> {ic['aic_final']:.0f}. Held-out chi2 {ic['chi2_held_nominal']:.0f} -> "
              f"{ic['chi2_held_final']:.0f} on {ic['dof_held']} dof.", ""]
    wt = whiteness(d)
    lines += ["Residual whiteness (whitened residual; Ljung-Box Q over 20 lags, p-value):", ""]
    for name in ("before", "after"):
        w = wt[name]
        lines.append(f"- {name}: chi2/dof {w['chi2_per_dof']:.3f}; " + ", ".join(
            f"{c} Q {q:.0f} (p {p:.2g})" for c, (q, p) in w["ljung_box"].items()))
    lines += ["", "## Figures", "", "![overlay](overlay.png)", "", "![residual against state](residual_state.png)", "",
              "![residual spectrum](residual_spectrum.png)", ""]
    return "\n".join(lines)


def ambiguity_rows(d: Diagnosis) -> tuple[list, list]:
    """(candidate rows, searched-program rows) of an ambiguous diagnosis."""
    a: Ambiguity = d.ambiguity  # type: ignore[assignment]  # an ambiguous diagnosis has one
    cands = []
    for c in (a.leader, a.runner):
        pars = ", ".join(f"{k} {v:.4g} +- {e:.2g} {u}" for k, (v, e, u) in
                         c.effect.reported(*c.result.params_of(len(c.result.effects) - 1)).items())
        cands.append([c.key, f"{c.d_fit:.1f}", f"{c.d_held:.1f}", f"{c.score:.1f}", pars])
    progs = []
    if a.proposal is not None:
        for o in a.proposal.options:
            dur = f"{o.duration:.0f}" if math.isfinite(o.duration) else "-"
            progs.append([o.program.describe(), f"{o.lam_design[0]:.1f}", f"{o.lam_design[1]:.1f}", dur])
    return cands, progs


def ambiguity_markdown(d: Diagnosis) -> list[str]:
    if d.ambiguity is None:
        return []
    a = d.ambiguity
    cands, progs = ambiguity_rows(d)
    out = ["", "## Ambiguity: two terms fit equally", "",
           f"chi2 difference {a.delta:.2f} (likelihood ratio {a.likelihood_ratio:.3g}); decisive from "
           f"{a.odds:.0f}:1, a difference of {a.threshold:.2f}.", "",
           "| term | chi2 drop fit | held-out | score | parameters |", "|---|---|---|---|---|"]
    out += ["| " + " | ".join(r) + " |" for r in cands]
    p = a.proposal
    if p is not None:
        out += ["", f"Proposed run: {p.phrase()}. Expected separation on this recording: "
                f"{p.on_recording[0]:.1f} / {p.on_recording[1]:.1f} (observed {a.delta:.1f}).", "",
                f"| program | expected separation, {p.leader} true ({DESIGN_S:g} s) | {p.runner} true | "
                "required duration, s |", "|---|---|---|---|"]
        out += ["| " + " | ".join(r) + " |" for r in progs]
    return out


def write_html(d: Diagnosis, folder: str) -> str:
    """``index.html``: summary, verdict, ambiguity and proposed run, fit table, figures."""
    from ..util.htmlreport import Report

    r = Report(folder, "Model-mismatch diagnosis")
    r.paragraph(f"Recording: {d.problem.rec.source}")
    r.preformatted(d.summary)
    r.paragraph(f"Verdict: {d.verdict}")
    if d.ambiguity is not None:
        cands, progs = ambiguity_rows(d)
        r.heading("Two terms fit equally")
        r.table(["term", "chi2 drop fit", "held-out", "score", "parameters"], cands)
        if progs:
            r.heading("Proposed run to separate them")
            r.paragraph(d.ambiguity.proposal.phrase())  # type: ignore[union-attr]  # programs: a proposal
            r.table(["program", f"expected separation, leader true ({DESIGN_S:g} s)", "runner-up true",
                     "required duration, s"], progs)
    r.heading("Fit before and after")
    r.table(["channel", "NRMSE fit before", "after", "held-out before", "after", "noise floor"],
            [[x["channel"]] + [f"{100 * x[k]:.3f} %" for k in ("fit_before", "fit_after", "held_before",
                                                              "held_after", "noise_floor_held")]
             for x in nrmse_table(d)])
    r.heading("Figures")
    for name, cap in (("overlay", "overlay"), ("residual_state", "residual against state"),
                      ("residual_spectrum", "residual spectrum")):
        if os.path.exists(os.path.join(folder, name + ".png")):
            r.image(name, cap)
    return r.write()


def write_report(d: Diagnosis, folder: str) -> list[str]:
    os.makedirs(folder, exist_ok=True)
    files = []
    for name, fn in (("overlay.png", fig_overlay), ("residual_state.png", fig_state),
                     ("residual_spectrum.png", fig_spectrum)):
        p = os.path.join(folder, name)
        fn(d, p)
        files.append(p)
    p = os.path.join(folder, "report.md")
    with open(p, "w") as fh:
        fh.write(markdown(d))
    files.append(p)
    p = os.path.join(folder, "diagnosis.json")
    write_json(d, p)
    files.append(p)
    files.append(write_html(d, folder))
    return files

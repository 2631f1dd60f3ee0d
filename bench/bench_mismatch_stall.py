"""Benchmark of the mismatch tool on the dynamic-stall suite (``store_rig.mismatch.suite_stall``).

Limit-cycle recordings of the flutter configuration (coupled, theta0 = 10 and 12.5 deg above
the critical speed, ONERA non-linear part on, released from a 12 deg pitch deflection, one
with an airspeed ramp on the conditions topic) diagnosed against a nominal model with the stall
removed (``linear``) or with the lift-stall curve moved (``off``).  Per case: the verdict, the
stall parameters (nominal curve + estimated change, +- standard error, against the rig's), and
the pitch limit cycle of the nominal model, the fitted model and the recording -- on the record
(last seconds, driven by the measured gust from the measured start) and steady (gust off,
120 s, the rig's own limit cycle as "recorded").

Writes ``<out>.md`` and ``<out>.json`` headed by the command.

    python bench/bench_mismatch_stall.py
    python bench/bench_mismatch_stall.py --cases lco12p5_linear
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import tempfile
import time

from store_rig.mismatch import suite_stall as SS


def _pm(v, e, scale=1.0, digits=4):
    return f"{v * scale:.{digits}g} +- {e * scale:.2g}"


def _lco(d):
    a, f = d["amplitude_deg"], d["frequency_hz"]
    return f"{a:.2f} deg / {f:.3f} Hz" if math.isfinite(a) else "diverged"


def markdown(rows, cmd, elapsed) -> str:
    out = ["# Mismatch discovery: dynamic-stall suite", "", f"Command: `{cmd}`", "",
           f"Machine: {platform.node()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; "
           f"{elapsed:.0f} s wall.", "",
           "## Verdicts", "", "| case | theta0 | airspeed | nominal | named first | findings | correct | time |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c = r["case_def"]
        sched = f"{c['airspeed']:g}" + (f" -> {c['schedule'][0][1]:g} (ramp)" if c["schedule"] else "")
        out.append(f"| {r['case']} | {c['theta0_deg']:g} deg | {sched} m/s | {c['nominal']} | {r['named']} | "
                   f"{', '.join(r['findings'])} | {'yes' if r['correct'] else 'NO'} | {r['time']:.0f} s |")
    out += ["", "## Stall parameters (nominal curve + estimated change)", "",
            "| case | coefficient | k_stall truth | k_stall nominal | k_stall estimate | alpha_s truth [deg] | "
            "alpha_s nominal | alpha_s estimate [deg] | k error | error / stderr (k, alpha_s) |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        for p in r["parameters"]:
            kn, an = r["nominal_curve"][p["coef"]]
            out.append(f"| {r['case']} | {p['coef']} | {p['truth_k_stall']:g} | {kn:g} | {_pm(*p['k_stall'])} | "
                       f"{math.degrees(p['truth_alpha_s']):.3g} | {math.degrees(an):.3g} | "
                       f"{_pm(*p['alpha_s'], scale=180 / math.pi)} | "
                       f"{100 * abs(p['k_stall'][0] / p['truth_k_stall'] - 1):.1f} % | "
                       f"{abs(p['k_stall'][0] - p['truth_k_stall']) / p['k_stall'][1]:.1f}, "
                       f"{abs(p['alpha_s'][0] - p['truth_alpha_s']) / p['alpha_s'][1]:.1f} |")
    out += ["", "## Pitch limit cycle: amplitude (half peak-to-peak) / frequency", "",
            "| case | on the record: nominal | fitted | recorded | steady (gust off): nominal | fitted | rig |",
            "|---|---|---|---|---|---|---|"]
    for r in rows:
        t, s = r["lco"]["record"], r["lco"]["steady"]
        out.append(f"| {r['case']} | {_lco(t['nominal'])} | {_lco(t['fitted'])} | {_lco(t['recorded'])} | "
                   f"{_lco(s['nominal'])} | {_lco(s['fitted'])} | {_lco(s['recorded'])} |")
    out += ["", "On the record: the last 4 s of the pitch RVDT against each model driven by the measured "
            "gust and airspeed from the measured start.  Steady: each model's own gust-free limit cycle "
            "at the record's final airspeed after a 12 deg release (120 s, last 20 s); *rig* is the "
            "configuration that made the recording, which the tool never sees.  Seed 000 Sec. V "
            "(unsteady, theta0 = 10 deg): a nearly constant LCO above the jump at 1.63 Hz with a "
            "2.2 Hz component; ours (docs/flutter.md): 15.6-16.1 deg at 1.64 Hz -- trends, not digits.", ""]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="", help="comma-separated case names (default: all of FULL)")
    ap.add_argument("--out", default="bench/results/mismatch_stall", help="output path without extension")
    a = ap.parse_args(argv)
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0])] + (argv if argv is not None else sys.argv[1:]))
    cases = [c for c in SS.FULL + SS.REDUCED if not a.cases or c.name in a.cases.split(",")]
    rows = []
    t_all = time.time()
    with tempfile.TemporaryDirectory() as wd:
        for c in cases:
            t = time.time()
            gen, d, sc = SS.run_case(c, os.path.join(wd, c.name))
            sc["time"] = time.time() - t
            sc["case_def"] = c.__dict__
            sc["nominal_curve"] = {k: (v[1], v[0]) for k, v in gen.truth["nominal"].items()}
            sc["final_note"] = d.final.note if d.final else ""
            rows.append(sc)
            print(f"{c.name}: {sc['named']} correct={sc['correct']} ({sc['time']:.0f} s)", flush=True)
    elapsed = time.time() - t_all
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out + ".md", "w") as fh:
        fh.write(markdown(rows, cmd, elapsed))
    with open(a.out + ".json", "w") as fh:
        json.dump({"command": cmd, "rows": rows}, fh, indent=1, default=str)
    print(f"wrote {a.out}.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())

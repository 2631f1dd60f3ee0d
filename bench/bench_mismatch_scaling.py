"""Cost of ``diagnose`` against record length: wall time, CPU time and peak memory.

Recordings come from the concealed-effect suite's generator (``store_rig.mismatch.suite``,
case ``plunge_damping``: a plunge damping error 0.8 % concealed below the noise, RK4) at
12 s (the identification runs' one-frequency gust), 24 s (the stepped-frequency diagnostic
program, 8 steps of 3 s from 0.80 to 1.12 f_n), 60 s and 600 s (the same program, repeated).
Each is made twice: with the suite's sensor chain, and with a quiet chain (RVDT noise / 10,
accelerometer noise / 10, no anti-alias filters, no quantization, no probe lag) whose probe
noise dominates the accelerometer up to the probe conditioning's 150 Hz -- the wide joint
whitening block that made a 12 s diagnosis take minutes and gigabytes.

Every diagnosis runs in its own child process, which generates the recording, resets its
peak-RSS mark (/proc/self/clear_refs) and diagnoses; the child reports the diagnosis's wall
and CPU time (resource.getrusage) and its peak RSS (VmHWM), the parent the child's whole
peak RSS (RUSAGE_CHILDREN).  Writes ``<out>.md`` with the command and a cProfile summary of
the 60 s quiet-chain diagnosis.

    nice -n 10 python bench/bench_mismatch_scaling.py
    nice -n 10 python bench/bench_mismatch_scaling.py --lengths 12,24 --no-profile
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time

CASE = "plunge_damping"
QUIET = {"rvdt_plunge": {"quantization": 0.0, "noise_std": 2e-7},
         "rvdt_pitch": {"quantization": 0.0, "noise_std": 2e-5},
         "accel_plunge": {"lowpass_hz": 0.0, "noise_std": 2e-3},
         "accel_pitch": {"lowpass_hz": 0.0, "noise_std": 0.05},
         "gust_probe": {"lag": 0.0}}


@contextlib.contextmanager
def quiet_chain(SU):
    """The suite's generator with the quiet sensor chain written into the nominal model
    (and so into the rig that makes the recording)."""
    orig = SU.model_yaml

    def doc(*a, **k):
        d = orig(*a, **k)
        d["sensors"] = {c: dict(v) for c, v in QUIET.items()}
        return d

    SU.model_yaml = doc
    try:
        yield
    finally:
        SU.model_yaml = orig


def child(length: float, chain: str, profile: bool) -> dict:
    """Generate one recording, diagnose it, report cost and outcome (runs in the child)."""
    import cProfile
    import gc
    import pstats

    from store_rig.mismatch import suite as SU
    from store_rig.mismatch.diagnose import diagnose
    from store_rig.model.config import load_run

    gust = "identification" if length <= 12 else "diagnostic"
    c = SU.variant(SU.case(CASE), duration=length, gust=gust)
    wd = tempfile.mkdtemp(prefix="scaling_")
    with quiet_chain(SU) if chain == "quiet" else contextlib.nullcontext():
        gen = SU.generate(c, wd)
    cfg = load_run(gen.model_path)
    gc.collect()
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")                              # reset the peak-RSS mark
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    prof = cProfile.Profile() if profile else None
    if prof:
        prof.enable()
    d = diagnose(gen.recording, cfg)
    if prof:
        prof.disable()
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    hwm = next(int(l.split()[1]) for l in open("/proc/self/status") if l.startswith("VmHWM"))
    s = SU.score(gen, d)
    pb = d.problem
    blocks = {nm: [b.pos.size * len(pb.channels) for b in seg.whitener.blocks] for nm, seg in pb.segments.items()}
    out = {"length_s": length, "chain": chain, "gust": gust, "wall_s": wall,
           "cpu_s": (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime), "diag_peak_rss_mb": hwm / 1024,
           "status": d.status, "named": s["named"], "relative_error": s.get("relative_error"),
           "block_rows": blocks, "samples": gen.recording.n}
    if prof:
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(25)
        out["profile"] = buf.getvalue()
    return out


def run_child(length: float, chain: str, profile: bool, timeout: float) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    cmd = [sys.executable, os.path.abspath(__file__), "--child", f"{length}:{chain}:{int(profile)}"]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"length_s": length, "chain": chain, "error": f"not done in {timeout:.0f} s"}
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if p.returncode != 0:
        return {"length_s": length, "chain": chain, "error": p.stderr.strip().splitlines()[-1:]}
    res = json.loads(p.stdout.strip().splitlines()[-1])
    # ru_maxrss of the children is the largest so far: a new maximum is this child's
    res["child_peak_rss_mb"] = peak / 1024 if peak > before else None
    return res


def table(rows: list) -> list:
    out = ["| length s | chain | gust | wall s | CPU s | wall / length | CPU / length | peak RSS of diagnose MB | joint-block rows (fit / held / all) | status | named | rel. error |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            out.append(f"| {r['length_s']:g} | {r['chain']} | | | | | | | | {r['error']} | | |")
            continue
        b = r["block_rows"]
        bl = " / ".join("+".join(str(x) for x in b[k]) or "0" for k in ("fit", "held", "all"))
        re = "-" if r["relative_error"] is None else f"{100 * r['relative_error']:.1f} %"
        out.append(f"| {r['length_s']:g} | {r['chain']} | {r['gust']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                   f"{r['wall_s'] / r['length_s']:.2f} | {r['cpu_s'] / r['length_s']:.3f} | {r['diag_peak_rss_mb']:.0f} | {bl} | {r['status']} | "
                   f"{r['named']} | {re} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lengths", default="12,24,60,600", help="record lengths, s")
    ap.add_argument("--chains", default="suite,quiet", help="sensor chains: suite, quiet")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile of the 60 s quiet diagnosis")
    ap.add_argument("--timeout", type=float, default=900.0, help="s per diagnosis")
    ap.add_argument("--out", default="bench/results/mismatch_scaling", help="output path without extension")
    ap.add_argument("--from-log", default="", help="write the tables from the JSON lines a run printed "
                    "(rows of a run stopped before its end; profile not included)")
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        length, chain, prof = a.child.split(":")
        print(json.dumps(child(float(length), chain, prof == "1")))
        return
    rows = []
    if a.from_log:
        rows = [json.loads(l) for l in open(a.from_log) if l.startswith("{")]
    for length in [] if a.from_log else [float(x) for x in a.lengths.split(",")]:
        for chain in a.chains.split(","):
            prof = not a.no_profile and chain == "quiet" and length == 60
            r = run_child(length, chain, prof, a.timeout)
            print(json.dumps({k: v for k, v in r.items() if k != "profile"}), flush=True)
            rows.append(r)
    cmd = "nice -n 10 python " + " ".join([os.path.relpath(__file__)] + sys.argv[1:])
    md = ["# diagnose: cost against record length", "", f"Command: `{cmd}`", "",
          f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, shared with other "
          f"work while it ran (load average at the end {os.getloadavg()[0]:.1f}); Python {platform.python_version()}.",
          "", "Case `plunge_damping` of the suite at each length; *wall / length* below 1 is faster than the tunnel "
          "records; on a shared machine the CPU time (all threads of the diagnosing process) is the figure that "
          "does not depend on the other jobs. Peak RSS: the diagnosis alone (the child's VmHWM after generating the recording and resetting "
          "the mark); the child's whole peak (generation included) is in the JSON.", ""]
    md += table(rows)
    for r in rows:
        if r.get("profile"):
            md += ["", f"## Profile: {r['length_s']:g} s, {r['chain']} chain (cProfile, cumulative)", "", "```",
                   r["profile"].strip(), "```"]
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out + ".md", "w") as fh:
        fh.write("\n".join(md) + "\n")
    with open(a.out + ".json", "w") as fh:
        json.dump({"command": cmd, "rows": rows}, fh, indent=1)
    print(f"wrote {a.out}.md")


if __name__ == "__main__":
    main()

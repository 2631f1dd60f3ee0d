#!/usr/bin/env python
"""Write docs/examples/pitch_daq.csv (+ .yaml sidecar): a DAQ export of the pitch-only run
with the concealed pitch-bearing friction of the mismatch suite, 8 s at 800 Hz, for the
commands of docs/mismatch.md (``store-rig import-csv``, then ``store-rig diagnose``).

Run from the repository root after ``source scripts/env.sh``:  python scripts/make_example_csv.py
"""
from __future__ import annotations

import os
import tempfile

from store_rig.mismatch import suite as SU

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "docs", "examples")


def main() -> None:
    with tempfile.TemporaryDirectory() as work:
        gen = SU.generate(SU.variant(SU.case("pitch_friction"), duration=8.0), work)
    rec = gen.recording
    q = 0.5 * 1.225 * rec.conditions["airspeed"] ** 2
    alpha_g = rec.channels["gust_probe"] / (2.0 * q)         # probe_gain 2.0 of the rig file
    rows = zip(rec.t, rec.channels["rvdt_pitch"], rec.channels["accel_pitch"], alpha_g)
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "pitch_daq.csv"), "w", encoding="utf-8") as fh:
        fh.write("t,phi,phi_ddot,alpha_g\n")
        fh.writelines(f"{t:.6f},{p:.6e},{a:.6e},{g:.6e}\n" for t, p, a, g in rows)
    with open(os.path.join(OUT, "pitch_daq.yaml"), "w", encoding="utf-8") as fh:
        fh.write(f"airspeed: {rec.conditions['airspeed']:g}\ntheta0: 0\nmode: pitch\n")


if __name__ == "__main__":
    main()

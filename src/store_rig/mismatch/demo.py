"""The diagnosis step of the main job: a recording with the bearing friction the seed
mentions ("a small amount of dry friction", seed 000 Sec. II), concealed, diagnosed.

:func:`run` writes the recording as a bag (sensor streams and conditions only) and its
nominal model file into ``folder``, diagnoses it from those two files alone, prints the
ten-second summary and writes the report (``folder/report``).  For ``make demo``::

    from store_rig.mismatch.demo import run
    run("bags/demo_mismatch")
"""
from __future__ import annotations

import os

from ..config import load_run
from . import report, suite
from .bagio import read_recording
from .diagnose import diagnose

CASE = "pitch_friction"      # pitch-bearing Coulomb friction 1.5e-4 N m, below the RVDT noise


def run(folder: str, progress: bool = True, out=print) -> dict:
    bag, model, gen = suite.write_case(suite.case(CASE), folder)
    d = diagnose(read_recording(bag), load_run(model), progress=progress)
    rep = os.path.join(folder, "report")
    report.write_report(d, rep)
    out(f"diagnosis of {bag} against {model}:")
    out(d.summary)
    out(f"(concealed: friction torque {gen.truth['value']:.2e} N m, its contribution "
        f"{max(c['ratio'] for c in gen.concealment.values()):.2f} x the noise RMS; report: {rep}/report.md)")
    return {"bag": bag, "model": model, "report": rep, "verdict": d.verdict, "json": report.to_json(d)}

"""Record the committed reference bags (``bags/reference/``) through the real node suite.

Each bag is a sim-time lockstep run of ``store-rig launch`` (plant, sensor emulator, gust
generator, recorder) with the live ``online_identifier`` and/or ``lco_detector`` switched on
(``--identifier`` / ``--detector``), so the bag holds the sensor streams *and* the results
the nodes published live.  ``tests/test_reference_bags.py`` re-reads them with the independent
``mcap`` reader and re-analyses them with ``store-rig analyze``.

The recorder writes log times in non-decreasing file order and its host's fingerprint
(``store_rig.recording_host``), so ``store-rig analyze`` compares these bags exactly on a
machine like the recording one and with the cross-machine tolerance elsewhere.

Re-record after a deliberate change of the identifier's or detector's numerics (the tests
then say the live results in the old bags no longer equal the new offline ones):

    source scripts/env.sh && python scripts/record_reference_bags.py [NAME ...]

DDS stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set); the domain id is
ROS_DOMAIN_ID or 42.
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "bags" / "reference"

#: live node -> its store-rig launch switch
SWITCH = {"online_identifier": "identifier", "lco_detector": "detector"}


@dataclass
class Reference:
    name: str
    run_file: str                     # relative to config/runs
    duration: float                   # s of sim time
    nodes: tuple
    run: dict = field(default_factory=dict)   # run-section overrides (chosen for the reference)
    rig: dict = field(default_factory=dict)   # rig overrides


REFERENCES = (
    Reference("identification_lift", "identification_lift.yaml", 10.0, ("online_identifier",)),
    Reference("identification_moment", "identification_moment.yaml", 10.0, ("online_identifier", "lco_detector")),
    # above the theta0 = 10 deg flutter speed (27.1 m/s linear), started 12 deg off the
    # equilibrium so that the limit cycle (about 15.6 deg at 1.5 Hz) is reached within the record
    Reference("flutter_lco_theta10", "flutter_ramp_theta10.yaml", 30.0, ("lco_detector",),
              run={"airspeed": 29.0, "airspeed_schedule": [], "initial_perturbation": {"h": 0.002, "phi_deg": 12.0}}),
)


def _run_file(ref: Reference, folder: Path, duration: float | None = None) -> Path:
    src = REPO / "config" / "runs" / ref.run_file
    doc = yaml.safe_load(src.read_text())
    doc["rig"] = str((src.parent / doc["rig"]).resolve())
    doc["run"].update({"name": f"reference_{ref.name}", "duration": duration or ref.duration, **ref.run})
    if ref.rig:
        doc["overrides"] = {"rig": ref.rig}
    path = folder / "run.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def record(ref: Reference, env: dict, out: Path = OUT, duration: float | None = None) -> Path:
    """Record ``ref`` into ``out``/NAME (replaced only once the new bag is complete);
    ``duration``: s of sim time instead of the reference's (tests record shorter ones)."""
    bag = out / ref.name
    with tempfile.TemporaryDirectory(prefix=f"ref_{ref.name}_") as tmp:
        tmp = Path(tmp)
        run_file = _run_file(ref, tmp, duration)
        staged = tmp / ref.name          # the recorder names the .mcap after its folder
        switches = [f"--{s}" if n in ref.nodes else f"--no-{s}" for n, s in SWITCH.items()]
        r = subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), *switches,
                            "--namespace", "/",   # the committed bags' topics are in the root namespace
                            "--bag", str(staged), "--run-dir", str(tmp / "rundir"), "--no-progress"], env=env)
        if r.returncode != 0:
            raise SystemExit(f"store-rig launch failed for {ref.name} (exit {r.returncode})")
        # replace the old bag only once the new one is complete
        if bag.exists():
            shutil.rmtree(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)
        shutil.copytree(staged, bag)
    return bag


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"which (default all: {', '.join(r.name for r in REFERENCES)})")
    args = ap.parse_args(argv)
    known = {r.name: r for r in REFERENCES}
    unknown = [n for n in args.names if n not in known]
    if unknown:
        ap.error(f"unknown reference bag(s) {', '.join(unknown)}; known: {', '.join(known)}")
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", "42")
    env["PYTHONUNBUFFERED"] = "1"
    for name in args.names or list(known):
        t0 = time.monotonic()
        bag = record(known[name], env)
        size = sum(f.stat().st_size for f in bag.iterdir()) / 2 ** 20
        print(f"{name}: {bag.relative_to(REPO)} ({size:.1f} MiB) in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Record the committed reference bags (``bags/reference/``) through the real node suite.

Each bag is a sim-time lockstep run of ``store-rig launch`` (plant, sensor emulator, gust
generator, recorder) with the live ``online_identifier`` and/or ``lco_detector`` started as
extra lockstep participants, so the bag holds the sensor streams *and* the results the
nodes published live.  ``tests/test_reference_bags.py`` re-reads them with the independent
``mcap`` reader and re-analyses them with ``store-rig analyze``.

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
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
OUT = REPO / "bags" / "reference"

#: node module -> the log line that says it is subscribed and ready
READY = {"online_identifier": "identifying", "lco_detector": "classifying"}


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


def _run_file(ref: Reference, folder: Path) -> Path:
    src = REPO / "config" / "runs" / ref.run_file
    doc = yaml.safe_load(src.read_text())
    doc["rig"] = str((src.parent / doc["rig"]).resolve())
    doc["run"].update({"name": f"reference_{ref.name}", "duration": ref.duration, **ref.run})
    if ref.rig:
        doc["overrides"] = {"rig": ref.rig}
    path = folder / "run.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _start(node: str, params: Path, log: Path, env: dict) -> subprocess.Popen:
    out = open(log, "wb")
    p = subprocess.Popen([sys.executable, "-m", f"store_rig.nodes.{node}", "--ros-args", "--params-file", str(params)],
                         env=env, stdout=out, stderr=subprocess.STDOUT)
    end = time.monotonic() + 120
    while time.monotonic() < end:
        if READY[node] in log.read_text(errors="replace"):
            return p
        if p.poll() is not None:
            raise SystemExit(f"{node} exited with {p.returncode}:\n{log.read_text(errors='replace')}")
        time.sleep(0.2)
    p.kill()
    raise SystemExit(f"{node} did not report ready within 120 s:\n{log.read_text(errors='replace')}")


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def record(ref: Reference, env: dict) -> Path:
    bag = OUT / ref.name
    with tempfile.TemporaryDirectory(prefix=f"ref_{ref.name}_") as tmp:
        tmp = Path(tmp)
        run_file = _run_file(ref, tmp)
        params = tmp / "nodes.yaml"
        params.write_text(yaml.safe_dump({f"/{n}": {"ros__parameters": {"run_config": str(run_file),
                                                                          "use_sim_time": True}}
                                          for n in ref.nodes}))
        staged = tmp / ref.name          # the recorder names the .mcap after its folder
        procs = []
        try:
            for n in ref.nodes:
                procs.append(_start(n, params, tmp / f"{n}.log", env))
            extra = sum((["--participant", f"/{n}"] for n in ref.nodes), [])
            # the root namespace, where the extra nodes above run (and the committed bags' topics are)
            r = subprocess.run([sys.executable, "-m", "store_rig.cli", "launch", str(run_file), "--namespace", "/", *extra,
                                "--bag", str(staged), "--run-dir", str(tmp / "rundir"), "--no-progress"], env=env)
            if r.returncode != 0:
                raise SystemExit(f"store-rig launch failed for {ref.name} (exit {r.returncode})")
        finally:
            for p in procs:
                _stop(p)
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

"""What the recorder's durable acknowledgement costs: sim-time throughput of the suite with the
recorder acknowledging lockstep blocks on reception (``durability: received``, the former
behaviour: the master may run up to ``flush_period`` ahead of the file), once their chunk is
in the file (``file``, the default: survives a kill of any process) and once it is forced to
the device (``fsync``: survives a power loss).

    source scripts/env.sh; python bench/recorder_durability.py [--duration 20] [--repeats 3]

The variants alternate within each repeat, so load drifts of this shared machine hit them
alike.  Factor = simulated s / wall s from the first block to the last acknowledgement (as
``bench/bench_simtime.py`` measures it); chunks = MCAP chunks in the bag.

Kills: per variant, ``--kills`` times, a recorder process fed by the lockstep master of
``tests/test_recorder.py`` (as fast as the acknowledgements allow) is SIGKILLed once it has
acknowledged >= 300 blocks; lost = acknowledged blocks not in the bag it left (read to its
last complete chunk).  The promise of ``file`` and ``fsync``: 0.

Writer CPU: the part of the cost that does not drown in this shared machine's load -- CPU
time (process_time) of :class:`store_rig.bag.BagWriter` writing 200 s of the suite's 7
streams (real message sizes), closing a chunk every 4 blocks (``file``, the default
``ack_blocks``; ``fsync`` adds a device flush each time) or, as ``received`` does, only at
``chunk_size`` and every 0.5 s of wall time at 17x real time (85 blocks).

Writes bench/results/recorder_durability.md with this command line.
"""
from __future__ import annotations

import argparse
import io
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]

from store_rig.bag import BagReader  # noqa: E402
from store_rig.suite import runner  # noqa: E402

VARIANTS = ("received", "file", "fsync")


def one(run_file: str, duration: float, durability: str, tmp: Path, tag: str) -> tuple[float, int, int]:
    """(x real time, chunks, messages) of one recorded sim-time run."""
    bag = tmp / f"bag_{tag}"
    plan = runner.plan_run(run_file, duration=duration, mode="sim_time", record=True, bag=str(bag),
                           run_dir=str(tmp / f"run_{tag}"))
    (rec,) = [n for n in plan.nodes if n.role == "recorder"]
    rec.params["durability"] = durability
    res = runner.launch(plan, progress=False, out=io.StringIO())
    if res.exit_code != 0 or not res.run_wall_s:
        raise SystemExit(f"run {tag} failed (exit {res.exit_code}); logs in {res.run_dir}")
    reader = BagReader(bag)
    chunks = len(reader.scan().chunks)
    return duration / res.run_wall_s, chunks, reader.message_count


def kill_trial(durability: str, tmp: Path, tag: str) -> tuple[int, int]:
    """(blocks acknowledged, blocks in the bag) after a SIGKILL of the recorder (see above)."""
    sys.path.insert(0, str(REPO / "tests"))
    from test_recorder import ACK_MASTER

    bag = tmp / f"kill_{tag}"
    script = tmp / "ack_master.py"
    script.write_text(ACK_MASTER)
    rec = subprocess.Popen([sys.executable, "-m", "store_rig.nodes.recorder", "--ros-args", "-p", f"bag:={bag}",
                            "-p", "mode:=sim_time", "-p", "topics:=['/test/stream']",
                            "-p", "lockstep_topics:=['/test/stream']", "-p", f"durability:={durability}"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    master = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    acked = 0
    try:
        for line in master.stdout:
            m = re.match(r"ACK (\d+)$", line.strip())
            acked = max(acked, int(m.group(1))) if m else acked
            if acked >= 300:
                break
        rec.kill()
        rec.wait(10)
        time.sleep(0.5)
        master.kill()
        rest = master.communicate(timeout=10)[0]
        acked = max([acked] + [int(x) for x in re.findall(r"^ACK (\d+)$", rest, re.M)])
    finally:
        for p in (rec, master):
            if p.poll() is None:
                p.kill()
                p.wait(10)
    return acked, sum(1 for _ in BagReader(bag).messages(topics=["/test/stream"]))


#: bytes of one block of each of the suite's 7 stream topics (GustState, PlantState, 5 x SensorSamples)
STREAM_BYTES = (1030, 5640, 420, 420, 420, 420, 420)


def writer_cpu(tmp: Path, tag: str, every: int, fsync: bool, blocks: int = 4000) -> float:
    """CPU ms per simulated second (20 blocks) of writing ``blocks`` blocks, closing the chunk every ``every``."""
    from store_rig.bag import BagWriter

    payload = [os.urandom(n) for n in STREAM_BYTES]
    t0 = time.process_time()
    with BagWriter(tmp / f"cpu_{tag}", fsync=fsync) as w:
        for i in range(len(payload)):
            w.add_topic(f"/s{i}", "std_msgs/msg/String")
        for k in range(blocks):
            for i, data in enumerate(payload):
                w.write(f"/s{i}", data, k * 50_000_000)
            if (k + 1) % every == 0:
                w.flush()
    return (time.process_time() - t0) * 1e3 / (blocks / 20)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-file", default=str(REPO / "config/runs/identification_lift.yaml"))
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kills", type=int, default=3, help="SIGKILL trials per variant")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "recorder_durability.md"))
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_durability_"))
    got: dict = {v: [] for v in VARIANTS}
    try:
        for i in range(a.repeats):
            for v in VARIANTS:
                got[v].append(one(a.run_file, a.duration, v, tmp, f"{v}_{i}"))
                print(f"{v}: {got[v][-1][0]:.1f}x, {got[v][-1][1]} chunks", flush=True)
        cpu = {"received": writer_cpu(tmp, "received", 85, False), "file": writer_cpu(tmp, "file", 4, False),
               "fsync": writer_cpu(tmp, "fsync", 4, True)}
        kills: dict = {v: [] for v in VARIANTS}
        for i in range(a.kills):
            for v in VARIANTS:
                kills[v].append(kill_trial(v, tmp, f"{v}_{i}"))
                print(f"{v}: kill: {kills[v][-1][0]} acknowledged, {kills[v][-1][1]} in the bag", flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()[0]
    med = {v: float(np.median([g[0] for g in got[v]])) for v in VARIANTS}
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0], REPO)] + sys.argv[1:])
    lines = [
        "# Recorder durability: cost of acknowledging only what is in the file",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}; host: {platform.node()}, {os.cpu_count()} CPUs (shared), "
        f"1-min load average {load0:.2f} at start, {load1:.2f} at end",
        "",
        f"Run: `{os.path.relpath(a.run_file, REPO)}` in sim time through `store-rig launch` (processes), "
        f"{a.duration:g} s of samples ({int(a.duration * 20)} blocks per stream), {a.repeats} repeats, the "
        "variants alternating within each.  Factor = simulated s / wall s from the first block to the last "
        "acknowledgement; ratio = median factor / median factor of `received`.",
        "",
        "| durability | what survives | x real time (median) | min | max | ratio | chunks (median) |",
        "|---|---|---|---|---|---|---|",
    ]
    what = {"received": "nothing promised: the master may run up to flush_period (0.5 s) ahead of the file",
            "file": "every acknowledged block, against a kill of any process",
            "fsync": "every acknowledged block, also against a power loss"}
    for v in VARIANTS:
        f = [g[0] for g in got[v]]
        lines.append(f"| {v} | {what[v]} | {med[v]:.1f} | {min(f):.1f} | {max(f):.1f} | "
                     f"{med[v] / med['received']:.2f} | {int(np.median([g[1] for g in got[v]]))} |")
    lines += ["", f"Default `file`: {med['file'] / med['received']:.2f} of the throughput without the promise, "
              f"`fsync` {med['fsync'] / med['received']:.2f}.", "",
              "## Writer CPU per simulated second (200 s of the 7 streams)", "",
              "| durability | chunk closed every | CPU ms per simulated s | of which over `received` |", "|---|---|---|---|"]
    for v, every in (("received", 85), ("file", 4), ("fsync", 4)):
        lines.append(f"| {v} | {every} blocks | {cpu[v]:.2f} | {cpu[v] - cpu['received']:+.2f} |")
    lines += ["", "(fsync's device flushes are mostly waiting, not CPU: its cost shows in the wall-time table.)", "",
              f"## SIGKILL of the recorder after >= 300 acknowledged blocks ({a.kills} trials per variant)", "",
              "| durability | acknowledged blocks (each trial) | in the bag left behind | acknowledged but lost (max) |",
              "|---|---|---|---|"]
    for v in VARIANTS:
        k = kills[v]
        lines.append(f"| {v} | {', '.join(str(x) for x, _ in k)} | {', '.join(str(y) for _, y in k)} | "
                     f"{max(max(x - y, 0) for x, y in k)} |")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

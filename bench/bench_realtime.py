"""Real-time mode: does the suite hold 800 Hz on the wall clock without missing a sample?

    source scripts/env.sh; python bench/bench_realtime.py [--duration 60]

Runs ``store-rig launch --mode real_time`` (gust_generator, store_plant, sensor_emulator as
processes, no recorder unless --record) while a listener in this process subscribes to every
stream with the real-time (sensor-data) QoS.  Measured:

- lateness of each block = its publish time minus its deadline (the time of its last
  sample, t_start + (k0 + n - 1) / 800 s), from the time master's per-block log
  (``--timing-log``): p50 / p99 / max, and the number of blocks later than 1 ms;
- the spread of the publish period (interval between consecutive blocks minus 50 ms);
- missed samples: on every stream the blocks must arrive complete and contiguous
  (first_sample = 40 i), none lost, none repeated;
- stamps: every block's header stamp minus the run's first stamp must equal
  k0 / 800 s exactly (integer nanoseconds), and plant and sensor blocks carry the stamp of
  the gust block they were computed from.

Writes bench/results/realtime.md with this command line.  Target (issue 2): 60 s with no
missed sample and p99 lateness < 1 ms.
"""
from __future__ import annotations

import argparse
import csv
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from store_rig_msgs.msg import GustState, PlantState, SensorSamples

REPO = Path(__file__).resolve().parents[1]

from store_rig.nodes.common import deserialize, reader_qos, sample_ns  # noqa: E402
from store_rig.ros import topics  # noqa: E402
from store_rig.ros.lockstep import LockstepParticipant  # noqa: E402

STREAMS = {topics.GUST: GustState, topics.PLANT_STATE: PlantState,
           **{topics.sensor_topic(c): SensorSamples for c in topics.SENSOR_CHANNELS}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-file", default=str(REPO / "config/runs/identification_lift.yaml"))
    ap.add_argument("--duration", type=float, default=60.0, help="seconds of real time")
    ap.add_argument("--record", action="store_true", help="also run the recorder")
    ap.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                    help="SCHED_FIFO priority for the gust generator's pacing (0: normal scheduling)")
    ap.add_argument("--live", action="store_true",
                    help="also the live view, with a WebSocket client on the layout's channels (bench_live_view.Viewer)")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "realtime.md"))
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    tmp = Path(tempfile.mkdtemp(prefix="bench_rt_"))
    timing = tmp / "timing.csv"
    load0 = os.getloadavg()[0]

    rclpy.init()
    node = Node("bench_listener")
    got: dict[str, list] = {t: [] for t in STREAMS}
    rx_wall: list[float] = []

    def cb_for(topic, cls):
        def cb(data):
            m = deserialize(cls, data)
            got[topic].append((int(m["first_sample"]), m["header"][0], int(m[_array_field(cls)].size)))
            if topic == topics.GUST:
                rx_wall.append(time.perf_counter())
        return cb

    subs = [node.create_subscription(cls, t, cb_for(t, cls), reader_qos(False), raw=True)
            for t, cls in STREAMS.items()]
    participant = None             # the master waits for this listener before block 0
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    cmd = [sys.executable, "-m", "store_rig.cli", "launch", a.run_file, "--mode", "real_time",
           "--duration", str(a.duration), "--no-progress", "--namespace", "/", "--participant", "/bench_listener",
           "--no-identifier", "--no-detector",          # the suite its results were measured with
           "--timing-log", str(timing), "--run-dir", str(tmp / "run")]
    cmd += ["--bag", str(tmp / "bag")] if a.record else ["--no-record"]
    viewer = None
    if a.live:
        from bench_live_view import GATE_DELAY_S, Viewer, layout_topics

        cmd += ["--live", "--live-port", "0"]      # the node logs the port it took
        viewer = Viewer(tmp / "run", layout_topics())      # its log: the sensor emulator's, which hosts it
        viewer.start()
    t_subscribed = None            # the client subscribed: the live view reads its streams soon after
    if a.realtime_priority:
        cmd += ["--realtime-priority", str(a.realtime_priority)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    while proc.poll() is None:
        ex.spin_once(timeout_sec=0.01)
        if viewer is not None and t_subscribed is None and viewer.subscribed.is_set():
            t_subscribed = time.monotonic()
        viewing = viewer is None or (t_subscribed is not None and time.monotonic() - t_subscribed >= GATE_DELAY_S)
        if participant is None and viewing and all(sb.get_publisher_count() > 0 for sb in subs):
            participant = LockstepParticipant(node)    # ready: every stream is connected (and the client)
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    out = proc.stdout.read()
    if viewer is not None:
        viewer.stop.set()
        viewer.join(5)
    node.destroy_node()
    rclpy.shutdown()
    if proc.returncode != 0:
        print(out)
        raise SystemExit(f"store-rig launch failed ({proc.returncode})")

    with open(timing, newline="") as fh:
        rows = list(csv.DictReader(fh))
    late = np.array([float(r["lateness_s"]) for r in rows])
    pub = np.array([float(r["publish_s"]) for r in rows])
    call = np.array([float(r["publish_call_s"]) for r in rows])
    fs, bs = 800.0, 40
    nb = int(round(a.duration * fs)) // bs
    period = bs / fs
    dper = np.diff(pub) - period
    problems = []
    if len(rows) != nb:
        problems.append(f"master published {len(rows)} blocks, expected {nb}")
    base = got[topics.GUST][0][1] if got[topics.GUST] else 0
    gust_stamps = {k0: st for k0, st, _ in got[topics.GUST]}
    per_topic = []
    for t in STREAMS:
        blocks = got[t]
        firsts = [k0 for k0, _, _ in blocks]
        expect = [i * bs for i in range(nb)]
        missing = sorted(set(expect) - set(firsts))
        dup = len(firsts) - len(set(firsts))
        samples = sum(n for _, _, n in blocks)
        stamp_bad = sum(1 for k0, st, _ in blocks if st - base != sample_ns(k0, fs))
        src_bad = sum(1 for k0, st, _ in blocks if gust_stamps.get(k0, st) != st)
        in_order = firsts == sorted(firsts)
        per_topic.append((t, len(blocks), samples, len(missing), dup, stamp_bad, src_bad, in_order))
        if missing or dup or stamp_bad or src_bad or not in_order or samples != nb * bs:
            problems.append(f"{t}: {len(missing)} blocks missing, {dup} repeated, {stamp_bad} stamps off, "
                            f"{src_bad} stamps differ from the gust block, in order {in_order}")
    p99 = float(np.percentile(late, 99)) if late.size else float("nan")
    ok = not problems and p99 < 1e-3
    load1 = os.getloadavg()[0]
    cmdline = "python " + " ".join([os.path.relpath(sys.argv[0], REPO)] + sys.argv[1:])
    ms = lambda v: f"{v * 1e3:.3f}"
    lines = [
        "# Real-time mode: 800 Hz on the wall clock",
        "",
        f"Command: `{cmdline}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}; host: {platform.node()}, {os.cpu_count()} CPUs (shared), "
        f"1-min load average {load0:.2f} at start, {load1:.2f} at end; recorder {'on' if a.record else 'off'}; "
        f"live view {'on, a client received %d messages' % sum(viewer.counts.values()) if viewer else 'off'}; "
        f"pacing scheduling: {'SCHED_FIFO priority %d' % a.realtime_priority if a.realtime_priority else 'normal (SCHED_OTHER)'}",
        "",
        f"Run: `{os.path.relpath(a.run_file, REPO)}` in real_time mode for {a.duration:g} s: {nb} blocks of {bs} "
        f"samples ({nb * bs} samples per stream, {len(STREAMS)} streams). Lateness = publish time - deadline, "
        "deadline = time of the block's last sample on the master's monotonic clock, publish time = when the "
        "publish call is made (its duration is the last column).",
        "",
        "| lateness | p50 ms | p99 ms | max ms | blocks > 1 ms | period - 50 ms, p1 / p99 ms | publish call p50 / p99 ms |",
        "|---|---|---|---|---|---|---|",
        f"| gust_generator publish | {ms(np.percentile(late, 50))} | {ms(p99)} | {ms(late.max())} | "
        f"{int(np.sum(late > 1e-3))} of {late.size} | {ms(np.percentile(dper, 1))} / {ms(np.percentile(dper, 99))} | "
        f"{ms(np.percentile(call, 50))} / {ms(np.percentile(call, 99))} |",
        "",
        "| stream | blocks received | samples | blocks missing | repeated | stamps != k0/800 s | stamp != gust block's | in order |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t, n, s, miss, dup, sb, srcb, order in per_topic:
        lines.append(f"| {t} | {n} | {s} | {miss} | {dup} | {sb} | {srcb} | {order} |")
    lines += ["", "Result: " + ("met: no sample missed on any stream, stamps exact, p99 lateness "
                                f"{ms(p99)} ms < 1 ms." if ok else "NOT met: " + "; ".join(problems or [f"p99 lateness {ms(p99)} ms"]))]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    if ok:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"per-block timing and node logs kept in {tmp}")
    return 0 if ok else 1


def _array_field(cls) -> str:
    return {GustState: "alpha_g", PlantState: "h", SensorSamples: "samples"}[cls]


if __name__ == "__main__":
    sys.exit(main())

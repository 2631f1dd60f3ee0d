"""Recorder throughput: what a recorder process sustains without loss.

A publisher process sends the suite's 7 stream topics (GustState, PlantState, 5 x
SensorSamples, blocks of 40 samples: the sizes the suite publishes) at ``20 x M`` Hz each
(M = 1 is the real-time suite: 800 Hz / 40), for a few seconds per step; a recorder process
(``store_rig.nodes.recorder``, the node as shipped) records them; the bag is then read and
compared with what was sent.  M is raised until messages are lost, or the publisher cannot
reach the requested rate.

Both processes share this machine's cores, so the numbers are lower bounds for a recorder on
its own core.

Usage (inside scripts/env.sh)::

    python bench/recorder_throughput.py --mode sim_time --seconds 5 \
        --multipliers 1 10 20 40 60 80 100 --out bench/recorder_throughput.md
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

PUBLISHER = r'''
import sys, time, rclpy
from rclpy.node import Node
from store_rig.ros import topics as T
from store_rig_msgs.msg import GustState, PlantState, SensorSamples
hz, seconds, deterministic = float(sys.argv[1]), float(sys.argv[2]), sys.argv[3] == "sim_time"
rclpy.init()
node = Node("bench_publisher")
qos = T.stream_qos(deterministic)
n = 40
g = GustState(sample_period=1 / 800); g.alpha_g = [0.01] * n; g.alpha_g_dot = [0.1] * n; g.v_lateral = [0.2] * n
p = PlantState(sample_period=1 / 800)
for f in ("h", "h_dot", "h_ddot", "phi", "phi_dot", "phi_ddot", "alpha", "c_l", "c_m", "c_l1", "c_l2",
          "c_l2_dot", "c_m1", "c_m2", "c_m2_dot", "airspeed", "alpha_g"):
    setattr(p, f, [1e-3] * n)
msgs = {T.GUST: (node.create_publisher(GustState, T.GUST, qos), g),
        T.PLANT_STATE: (node.create_publisher(PlantState, T.PLANT_STATE, qos), p)}
for c in T.SENSOR_CHANNELS:
    s = SensorSamples(sample_period=1 / 800, channel=c, unit="rad"); s.samples = [1e-3] * n
    msgs[T.sensor_topic(c)] = (node.create_publisher(SensorSamples, T.sensor_topic(c), qos), s)
t0 = time.monotonic()
while any(pub.get_subscription_count() < 1 for pub, _ in msgs.values()):
    rclpy.spin_once(node, timeout_sec=0.02)
    if time.monotonic() - t0 > 60:
        print("NO SUBSCRIBER", flush=True); sys.exit(1)
time.sleep(1.0)
print("START", flush=True)
k = 0
t_start = time.monotonic()
n_blocks = int(round(hz * seconds))
while k < n_blocks:
    target = t_start + k / hz
    now = time.monotonic()
    if target > now:
        time.sleep(target - now)
    for pub, m in msgs.values():
        m.first_sample = k * n
        pub.publish(m)
    k += 1
elapsed = time.monotonic() - t_start
print(f"SENT {k} {elapsed:.6f}", flush=True)
time.sleep(1.0)
'''


def run_step(mult: float, seconds: float, mode: str, env: dict, work: Path) -> dict:
    from store_rig.bag import BagReader
    from store_rig.ros import topics as T

    hz = 20.0 * mult
    bag = work / f"bench_{mode}_{mult:g}"
    pub_py = work / "bench_pub.py"
    pub_py.write_text(textwrap.dedent(PUBLISHER))
    rec = subprocess.Popen([sys.executable, "-m", "store_rig.nodes.recorder", "--ros-args",
                            "-p", f"bag:={bag}", "-p", f"mode:={mode}",
                            "-p", "topics:=[" + ",".join(f"'{t}'" for t in T.STREAM_TOPICS) + "]",
                            "-p", "lockstep_start_timeout:=0.0"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    pub = subprocess.Popen([sys.executable, str(pub_py), str(hz), str(seconds), mode], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    sent_blocks = elapsed = None
    for line in pub.stdout:
        if line.startswith("SENT"):
            _, b, e = line.split()
            sent_blocks, elapsed = int(b), float(e)
            break
        if line.startswith("NO SUBSCRIBER"):
            break
    pub.wait(30)
    time.sleep(0.5)
    rec.send_signal(signal.SIGINT)
    rec.communicate(timeout=60)
    if sent_blocks is None:
        return {"mult": mult, "error": "publisher found no subscriber"}
    r = BagReader(bag)
    fq = ["/" + t for t in T.STREAM_TOPICS]       # the recorder in the root namespace
    counts = {t: r.topics[t].count if t in r.topics else 0 for t in fq}
    recorded = sum(counts.values())
    sent = sent_blocks * len(T.STREAM_TOPICS)
    size = sum(len(m.data) for m in r.messages())
    return {"mult": mult, "hz_per_topic": hz, "sent": sent, "recorded": recorded, "lost": sent - recorded,
            "elapsed": elapsed, "achieved_hz": sent_blocks / elapsed, "msgs_per_s": recorded / elapsed,
            "mb_per_s": size / elapsed / 1e6, "bytes": size, "bag_bytes": r.file_size,
            "min_topic": min(counts.values())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mode", choices=("sim_time", "real_time"), default="sim_time",
                    help="recorder mode: sim_time = reliable depth-1000 streams; real_time = sensor-data QoS")
    ap.add_argument("--seconds", type=float, default=5.0, help="publishing time per step")
    ap.add_argument("--multipliers", type=float, nargs="+", default=[1, 10, 20, 40, 60, 80, 100])
    ap.add_argument("--out", default="bench/recorder_throughput.md")
    args = ap.parse_args(argv)
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONUNBUFFERED"] = "1"
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for mult in args.multipliers:
            row = run_step(mult, args.seconds, args.mode, env, Path(tmp))
            rows.append(row)
            print(row, flush=True)
            if row.get("lost", 1) > 0 or row.get("achieved_hz", 0) < 0.95 * 20 * mult:
                break
    cmd = "python bench/recorder_throughput.py " + " ".join(sys.argv[1:] if argv is None else argv)
    lines = [f"# Recorder throughput ({args.mode})", "",
             f"Command (inside `source scripts/env.sh`): `{cmd}`", "",
             f"Machine: {platform.node()}, {os.cpu_count()} CPUs, Python {platform.python_version()}; "
             f"publisher and recorder share the CPUs; 1-min load average {load0:.1f} before and "
             f"{os.getloadavg()[0]:.1f} after the sweep (other jobs were running). "
             f"{time.strftime('%Y-%m-%d %H:%M')}", "",
             "7 stream topics (GustState ~1 KB, PlantState ~5.6 KB, 5 x SensorSamples ~0.4 KB; "
             "blocks of 40 samples); each topic at 20 x M Hz (M = 1: the real-time suite, 800 Hz / 40).",
             "", "| M | Hz per topic (achieved) | msgs sent | recorded | lost | msgs/s | MB/s (payload) |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['mult']:g} | error: {r['error']} | | | | | |")
            continue
        lines.append(f"| {r['mult']:g} | {r['hz_per_topic']:g} ({r['achieved_hz']:.1f}) | {r['sent']} | "
                     f"{r['recorded']} | {r['lost']} | {r['msgs_per_s']:.0f} | {r['mb_per_s']:.2f} |")
    ok = [r for r in rows if "error" not in r and r["lost"] == 0
          and r["achieved_hz"] >= 0.95 * r["hz_per_topic"]]
    bad = [r for r in rows if r not in ok]
    lines.append("")
    if ok:
        best = ok[-1]
        lines.append(f"Sustained without loss up to M = {best['mult']:g}: {best['msgs_per_s']:.0f} msgs/s, "
                     f"{best['mb_per_s']:.2f} MB/s of CDR payload ({best['mult']:g}x the real-time suite's "
                     f"{7 * 20} msgs/s).")
    if bad:
        b = bad[0]
        what = (f"{b['lost']} of {b['sent']} messages lost" if "lost" in b and b["lost"] > 0
                else "publisher below the requested rate" if "achieved_hz" in b else b.get("error", ""))
        lines.append(f"First step beyond: M = {b['mult']:g} ({what}); the recorder then took "
                     f"{b.get('msgs_per_s', 0):.0f} msgs/s.")
    lines.append("The bag of every step was read back (BagReader) and counted per topic.")
    Path(args.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())

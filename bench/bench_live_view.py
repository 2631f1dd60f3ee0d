"""Cost of the live view: the sim-time pipeline with ``live_view`` on and one WebSocket client
connected, against the same pipeline without it.

    source scripts/env.sh; python bench/bench_live_view.py [--duration 20] [--repeats 3]

Runs ``store-rig launch`` (gust_generator, store_plant, sensor_emulator as processes, no
recorder, as bench/bench_simtime.py) alternately without and with ``--live``; with it, a
client in this process (the ``websockets`` package) connects and subscribes to the channels
the committed layout (config/foxglove/store_rig.json) shows, and reads every frame.  The
factor is simulated s / wall s from the first block to the last acknowledgement (measured by
the gust generator); the ratio with/without compares medians of runs made alternately in the
same invocation, so machine load drifts alike on both.  Target (issue 13): ratio >= 0.90.
The real-time half (800 Hz, no extra lost block) is bench/bench_realtime.py --live.
Writes bench/results/live_view.md with this command line.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import platform
import shutil
import socket
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "config" / "foxglove" / "store_rig.json"

from store_rig import runner  # noqa: E402


def layout_topics() -> set[str]:
    """The topics the committed layout's panels read."""
    cfg = json.loads(LAYOUT.read_text())["configById"].values()
    paths = [p["value"] for c in cfg for p in c.get("paths", [])] + [c["topicPath"] for c in cfg if "topicPath" in c]
    return {p.split("{")[0].split(".")[0] for p in paths}


class Viewer(threading.Thread):
    """A client that subscribes to ``topics`` once advertised and reads every frame until
    ``stop``; ``counts[topic]`` = messages received."""

    def __init__(self, port: int, topics: set[str]):
        super().__init__(daemon=True)
        self.port, self.topics = port, topics
        self.counts: dict[str, int] = {}
        self.stop = threading.Event()
        self.error = None

    def run(self) -> None:
        from websockets.exceptions import ConnectionClosed
        from websockets.sync.client import connect

        try:
            while not self.stop.is_set():
                try:
                    ws = connect(f"ws://127.0.0.1:{self.port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
                    break
                except OSError:
                    time.sleep(0.05)
            else:
                return
            subs: dict[int, str] = {}
            while not self.stop.is_set():
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                except ConnectionClosed:         # the run ended and its server with it
                    return
                if isinstance(frame, bytes):
                    if frame[0] == 1:
                        t = subs[struct.unpack_from("<I", frame, 1)[0]]
                        self.counts[t] = self.counts.get(t, 0) + 1
                    continue
                m = json.loads(frame)
                if m["op"] == "advertise":
                    new = [{"id": c["id"], "channelId": c["id"]} for c in m["channels"] if c["topic"] in self.topics]
                    subs.update({c["id"]: c["topic"] for c in m["channels"] if c["topic"] in self.topics})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            ws.close()
        except Exception as exc:       # reported in the results, not hidden
            self.error = f"{type(exc).__name__}: {exc}"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one(run_file: str, duration: float, live: bool, tmp: Path, tag: str):
    port = free_port()
    plan = runner.plan_run(run_file, duration=duration, mode="sim_time", record=False, run_dir=str(tmp / f"run_{tag}"),
                           namespace="/", live=live, live_port=port)
    viewer = Viewer(port, layout_topics()) if live else None
    if viewer:
        viewer.start()
    try:
        res = runner.launch(plan, progress=False, out=io.StringIO())
    finally:
        if viewer:
            viewer.stop.set()
            viewer.join(5)
    if res.exit_code != 0 or not res.run_wall_s:
        raise SystemExit(f"run {tag} failed (exit {res.exit_code}); logs in {res.run_dir}")
    return duration / res.run_wall_s, viewer


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-file", default=str(REPO / "config/runs/identification_lift.yaml"))
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "live_view.md"))
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_live_"))
    off, on, received = [], [], []
    try:
        for i in range(a.repeats):
            f, _ = one(a.run_file, a.duration, False, tmp, f"off{i}")
            off.append(f)
            f, viewer = one(a.run_file, a.duration, True, tmp, f"on{i}")
            on.append(f)
            received.append((dict(viewer.counts), viewer.error))
            print(f"repeat {i}: without {off[-1]:.1f}x, with live view + client {on[-1]:.1f}x; "
                  f"client {sum(viewer.counts.values())} messages{', ' + viewer.error if viewer.error else ''}",
                  flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()[0]
    ratio = float(np.median(on) / np.median(off))
    nb = int(round(a.duration * 20))
    cmd = "python " + " ".join([os.path.relpath(sys.argv[0], REPO)] + sys.argv[1:])
    lines = [
        "# Live view: cost in the sim-time pipeline",
        "",
        f"Command: `{cmd}`  ",
        f"Date: {time.strftime('%Y-%m-%d %H:%M:%S')}; host: {platform.node()}, {os.cpu_count()} CPUs (shared), "
        f"1-min load average {load0:.2f} at start, {load1:.2f} at end",
        "",
        f"Run: `{os.path.relpath(a.run_file, REPO)}`, {a.duration:g} s of samples at 800 Hz ({nb} blocks per stream), "
        "gust_generator + store_plant + sensor_emulator as processes, no recorder; runs alternate without / with "
        "`--live` and a WebSocket client (this process) subscribed to the channels of "
        "config/foxglove/store_rig.json.  Factor = simulated s / wall s from the first block to the last "
        "acknowledgement (the gust generator's measurement).",
        "",
        "| variant | x real time, each run | median |",
        "|---|---|---|",
        f"| without live view | {', '.join(f'{v:.1f}' for v in off)} | {np.median(off):.1f} |",
        f"| live view + 1 client | {', '.join(f'{v:.1f}' for v in on)} | {np.median(on):.1f} |",
        "",
        "Messages the client received per run (of the layout's channels): "
        + "; ".join(f"{sum(c.values())}" + (f" ({e})" if e else "") for c, e in received) + ".  Per channel, last run: "
        + ", ".join(f"{t} {n}" for t, n in sorted(received[-1][0].items())) + ".",
        "",
        f"Result: ratio with / without = {ratio:.3f} "
        + ("(target >= 0.90 met)." if ratio >= 0.9 else "(target >= 0.90 NOT met)."),
    ]
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0 if ratio >= 0.9 else 1


if __name__ == "__main__":
    sys.exit(main())

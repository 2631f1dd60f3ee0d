"""Cost of the live view: the sim-time pipeline with ``live_view`` on and one WebSocket client
connected, against the same pipeline without it.

    source scripts/env.sh; python bench/bench_live_view.py [--duration 20] [--repeats 3] [--realtime 30]
                                                          [--realtime-repeats 3]

Runs ``store-rig launch`` (gust_generator, store_plant, sensor_emulator as processes, no
recorder, as bench/bench_simtime.py) alternately without and with ``--live``; with it, a
client in this process (:class:`Viewer`) connects and subscribes to the channels
the committed layout (config/foxglove/store_rig.json) shows, and reads every frame; a third
variant subscribes to the four block streams only (what forwarding the topics unchanged
costs, without the derived channels).  The
factor is simulated s / wall s from the first block to the last acknowledgement (measured by
the gust generator); the ratio with/without compares medians of runs made alternately in the
same invocation, so machine load drifts alike on both.  Target (issue 13): ratio >= 0.90.
With ``--realtime S`` (default 30; 0: none), also S-second real-time runs of bench/bench_realtime.py without and
with ``--live`` (and its client), alternately: 800 Hz must hold with no more lost blocks with
the live view than without.  Writes bench/results/live_view.md with this command line.
"""
from __future__ import annotations

import argparse
import base64
import io
import json
import os
import platform
import re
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

from store_rig.suite import runner  # noqa: E402


def served(log_dir: Path) -> re.Match | None:
    """The live view's "serving" line (port in group 1) in a log of ``log_dir``, if written."""
    for log in sorted(log_dir.glob("*.log")):
        m = re.search(r"live_view: serving ws://[\d.]+:(\d+)", log.read_text(errors="replace"))
        if m:
            return m
    return None


def layout_topics() -> set[str]:
    """The topics the committed layout's panels read."""
    cfg = json.loads(LAYOUT.read_text())["configById"].values()
    paths = [p["value"] for c in cfg for p in c.get("paths", [])] + [c["topicPath"] for c in cfg if "topicPath" in c]
    return {p.split("{")[0].split(".")[0] for p in paths}


class Viewer(threading.Thread):
    """A client that subscribes to ``topics`` once advertised and takes every frame until
    ``stop``; ``counts[topic]`` = messages received.

    It speaks the WebSocket framing itself on a plain socket (handshake, one masked text
    frame per subscription, header-only parsing of the server's frames), so that the client's
    own CPU, which a viewer on another machine would not take from the rig, stays small
    beside the server's."""

    def __init__(self, log_dir: Path, topics: set[str]):
        super().__init__(daemon=True)
        self.log_dir, self.topics = log_dir, topics
        self.port: int | None = None
        self.subscribed = threading.Event()     # every topic of ``topics`` subscribed
        self.counts: dict[str, int] = {}
        self.stop = threading.Event()
        self.error = None

    def run(self) -> None:
        try:
            sock = self._connect()
            if sock is not None:
                self._read(sock)
        except Exception as exc:       # reported in the results, not hidden
            self.error = f"{type(exc).__name__}: {exc}"
        self.cpu_thread = time.thread_time()

    def _connect(self):
        """Connect once the live view logged its port (port 0: it takes a free one) in a log of
        ``log_dir`` (its own, or its host process's)."""
        while not self.stop.is_set():
            m = served(self.log_dir)
            if m:
                self.port = int(m.group(1))
                try:
                    sock = socket.create_connection(("127.0.0.1", self.port))
                    break
                except OSError:
                    pass
            time.sleep(0.05)
        else:
            return None
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall((f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{self.port}\r\nUpgrade: websocket\r\n"
                      f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
                      "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            head += sock.recv(4096)
        if b" 101 " not in head.split(b"\r\n", 1)[0]:
            raise RuntimeError(head.split(b"\r\n", 1)[0].decode())
        self._buf = head.split(b"\r\n\r\n", 1)[1]
        sock.settimeout(0.2)
        return sock

    def _send_text(self, sock, text: str) -> None:
        """One masked text frame (a client must mask; the subscriptions are < 64 KiB)."""
        data, mask = text.encode(), os.urandom(4)
        n = len(data)
        length = bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
        sock.sendall(b"\x81" + length + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))

    def _read(self, sock) -> None:
        subs: dict[int, str] = {}
        buf = self._buf
        while not self.stop.is_set():
            o = 0                                      # parse by offset: no copy per frame
            while len(buf) - o >= 2:                   # one complete server frame (unmasked)
                n, h = buf[o + 1] & 0x7F, o + 2
                if n == 126:
                    n, h = (struct.unpack_from(">H", buf, o + 2)[0], o + 4) if len(buf) - o >= 4 else (None, 0)
                elif n == 127:
                    n, h = (struct.unpack_from(">Q", buf, o + 2)[0], o + 10) if len(buf) - o >= 10 else (None, 0)
                if n is None or len(buf) < h + n:
                    break
                op = buf[o] & 0x0F
                if op == 2 and buf[h] == 0x01:
                    t = subs[struct.unpack_from("<I", buf, h + 1)[0]]
                    self.counts[t] = self.counts.get(t, 0) + 1
                elif op == 1:
                    m = json.loads(bytes(buf[h:h + n]))
                    if m["op"] == "advertise":
                        new = {c["id"]: c["topic"] for c in m["channels"] if c["topic"] in self.topics}
                        subs.update(new)
                        self._send_text(sock, json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": i, "channelId": i} for i in new]}))
                        if set(subs.values()) >= self.topics:
                            self.subscribed.set()
                elif op == 8:                          # close: the run ended and its server with it
                    return
                o = h + n
            buf = buf[o:]
            try:
                chunk = sock.recv(1 << 20)
            except socket.timeout:
                continue
            if not chunk:
                return
            buf += chunk
        sock.close()


#: what the client subscribes to (the committed layout's channels, or only the four block
#: streams /live/response is made of: forwarded unchanged, no derived channel), and where the
#: live view runs: in the sensor emulator's process (``store-rig launch --live``) or in a
#: process of its own (``--live-process``, as ``ros2 run store_rig live_view`` beside the suite)
VARIANTS = {"layout": "live view + 1 client (the layout's channels)",
            "streams": "live view + 1 client (the 4 block streams only)",
            "layout_process": "live view in its own process + 1 client (the layout's channels)"}
STREAMS_ONLY = {"/gust_generator/gust", "/sensors/rvdt_plunge", "/sensors/rvdt_pitch", "/sensors/gust_probe"}


GATE = "/bench_start_gate"
#: s after the client subscribed before the gate lets the run start: the live view follows the
#: clients' subscriptions every 0.1 s, and its new stream readers are matched before the first block
GATE_DELAY_S = 1.0


class StartGate(threading.Thread):
    """A lockstep participant in this process (``GATE``) that holds the run's start until
    ``ready()`` is true (+ GATE_DELAY_S), then acknowledges every block at once: so the client
    is subscribed before the first block, in every variant alike (without a client: at once)."""

    def __init__(self, ready, n_blocks: int):
        super().__init__(daemon=True)
        self.ready, self.n_blocks = ready, n_blocks
        self.done = threading.Event()

    def run(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from store_rig.ros.lockstep import LockstepParticipant

        ctx = rclpy.Context()
        rclpy.init(context=ctx)
        node = rclpy.create_node(GATE.lstrip("/"), context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        t_ready, t0 = None, time.monotonic()
        self.timed_out = False
        participant = None
        try:
            while not self.done.is_set():
                ex.spin_once(timeout_sec=0.05)
                if t_ready is None and (self.ready() or time.monotonic() - t0 > 60):
                    self.timed_out = not self.ready()      # the run goes on; its result is refused
                    t_ready = time.monotonic()
                if participant is None and t_ready is not None and time.monotonic() - t_ready >= GATE_DELAY_S:
                    participant = LockstepParticipant(node)
                    participant.done(self.n_blocks)
        finally:
            node.destroy_node()
            rclpy.shutdown(context=ctx)


def one(run_file: str, duration: float, variant: str | None, tmp: Path, tag: str):
    """One sim-time run; ``variant``: None (no live view) or a key of VARIANTS."""
    run_dir = tmp / f"run_{tag}"
    plan = runner.plan_run(run_file, duration=duration, mode="sim_time", record=False, run_dir=str(run_dir),
                           namespace="/", live=variant is not None, live_port=0, extra_participants=[GATE],
                           live_process=variant == "layout_process")
    topics = STREAMS_ONLY if variant == "streams" else layout_topics()
    viewer = Viewer(run_dir, topics) if variant else None
    gate = StartGate(viewer.subscribed.is_set if viewer else lambda: True, int(round(duration * 20)))
    gate.start()
    if viewer:
        viewer.start()
    try:
        res = runner.launch(plan, progress=False, out=io.StringIO())
    finally:
        gate.done.set()
        gate.join(5)
        if viewer:
            viewer.stop.set()
            viewer.join(5)
    run_wall = res.run_wall_s or master_wall(Path(res.run_dir))
    if gate.timed_out:
        raise SystemExit(f"run {tag}: the client had not subscribed to {sorted(topics)} 60 s after the start")
    if res.exit_code != 0 or not run_wall:
        raise SystemExit(f"run {tag} failed (exit {res.exit_code}); logs in {res.run_dir}")
    if viewer:
        m = re.search(r"([\d.]+) s of CPU from the first block \(([\d.]+) s of it in its batches\)",
                      plan.log_path(runner.LIVE_VIEW).read_text())
        viewer.cpu_s, viewer.cpu_batches = (float(m.group(1)), float(m.group(2))) if m else (float("nan"),) * 2
    return duration / run_wall, run_wall, viewer


def master_wall(run_dir: Path) -> float | None:
    """The gust generator's own measurement from its log ("... in 0.79 s wall"), for a run
    whose launcher missed the master's report (it happens on a loaded machine)."""
    log = run_dir / "gust_generator.log"
    m = re.search(r"run complete: .* in ([\d.]+) s wall", log.read_text()) if log.exists() else None
    return float(m.group(1)) if m else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run-file", default=str(REPO / "config/runs/identification_lift.yaml"))
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--realtime", type=float, default=30.0, metavar="S",
                    help="also compare S-second real-time runs (bench_realtime.py) without / with the live view "
                         "(0: none)")
    ap.add_argument("--realtime-repeats", type=int, default=3, metavar="N", help="real-time runs per variant")
    ap.add_argument("--out", default=str(REPO / "bench" / "results" / "live_view.md"))
    a = ap.parse_args()
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load0 = os.getloadavg()[0]
    tmp = Path(tempfile.mkdtemp(prefix="bench_live_"))
    factors: dict[str | None, list[float]] = {None: [], **{v: [] for v in VARIANTS}}
    # (counts, error, CPU s of the live view's process and of its batches, client CPU s, wall s)
    seen: dict[str, list] = {v: [] for v in VARIANTS}
    try:
        for i in range(a.repeats):
            for variant in (None, *VARIANTS):
                f, wall, viewer = one(a.run_file, a.duration, variant, tmp, f"{variant}{i}")
                factors[variant].append(f)
                if viewer is not None:
                    seen[variant].append((dict(viewer.counts), viewer.error, viewer.cpu_s, viewer.cpu_batches,
                                          getattr(viewer, "cpu_thread", float("nan")), wall))
            print(f"repeat {i}: " + ", ".join(f"{v or 'without'} {factors[v][-1]:.1f}x" for v in factors), flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load1 = os.getloadavg()[0]
    base = float(np.median(factors[None]))
    ratios = {v: float(np.median(factors[v])) / base for v in VARIANTS}
    ratio = ratios["layout"]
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
        "gust_generator + store_plant + sensor_emulator as processes, no recorder; runs alternate without the live "
        "view and with `--live` (the live view in the sensor emulator's process, as `store-rig launch --live` runs "
        "it, or with `--live-process` in a process of its own) and a WebSocket client (a thread of this process, "
        "WebSocket framing on a plain socket, frames parsed by their headers only, so that it costs little) "
        "subscribed to the channels of config/foxglove/store_rig.json, or to the four block streams alone.  "
        "Factor = simulated s / wall s from the first block to the last acknowledgement (the gust generator's "
        "measurement).",
        "",
        "| variant | x real time, each run | median | ratio to without |",
        "|---|---|---|---|",
        f"| without live view | {', '.join(f'{v:.1f}' for v in factors[None])} | {base:.1f} | 1 |",
        *(f"| {VARIANTS[v]} | {', '.join(f'{x:.1f}' for x in factors[v])} | {np.median(factors[v]):.1f} | "
          f"{ratios[v]:.3f} |" for v in VARIANTS),
        "",
    ]
    for v in VARIANTS:
        runs = seen[v]
        lines += [
            f"{VARIANTS[v]}: messages the client received per run "
            + "; ".join(f"{sum(c.values())}" + (f" ({e})" if e else "") for c, e, *_ in runs) + " (last run: "
            + ", ".join(f"{t} {n}" for t, n in sorted(runs[-1][0].items())) + ").  CPU of the live view's "
            "process (with the sensor emulator in it unless in its own) from the first block the view took to its "
            "end (its own figure): " + "; ".join(f"{c:.2f} s" for _, _, c, *_ in runs)
            + "; of the view's batches in it (thread time): " + "; ".join(f"{b:.2f} s" for _, _, _, b, *_ in runs)
            + "; of the client thread: " + "; ".join(f"{k:.2f} s" for *_, k, _ in runs) + "; run wall times "
            + "; ".join(f"{w:.2f} s" for *_, w in runs) + ".",
            "",
        ]
    lines += [f"Result: ratio with / without (the layout's channels) = {ratio:.3f} "
              + ("(target >= 0.90 met)." if ratio >= 0.9 else "(target >= 0.90 NOT met).")]
    ok = ratio >= 0.9
    if a.realtime:
        folder = Path(tempfile.mkdtemp(prefix="bench_live_rt_"))
        try:
            rt_lines, rt_ok = realtime(a.realtime, a.realtime_repeats, folder)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        lines += ["", *rt_lines]
        ok = ok and rt_ok
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))
    return 0 if ok else 1


def _realtime_run(seconds: float, live: bool, out: Path) -> tuple[int, str]:
    """One bench_realtime.py run; (blocks missing over all streams, its result line)."""
    import re
    import subprocess

    cmd = [sys.executable, str(REPO / "bench" / "bench_realtime.py"), "--duration", str(seconds), "--out", str(out)]
    subprocess.run(cmd + (["--live"] if live else []), stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    text = out.read_text()
    rows = [r for r in text.splitlines() if r.startswith("| /")]
    missing = sum(int(r.split("|")[4]) for r in rows)
    p99 = re.search(r"\| gust_generator publish \| [\d.]+ \| ([\d.]+) \|", text)
    client = re.search(r"a client received (\d+) messages", text)
    return missing, f"p99 lateness {p99.group(1) if p99 else '?'} ms" + (f", client {client.group(1)} messages"
                                                                          if client else "")


def realtime(seconds: float, repeats: int, folder: Path) -> tuple[list[str], bool]:
    """Real-time runs without / with the live view, alternately: blocks lost and lateness."""
    runs = {False: [], True: []}
    for i in range(repeats):
        for live in (False, True):
            runs[live].append(_realtime_run(seconds, live, folder / f"bench_live_rt_{i}_{int(live)}.md"))
            print(f"real time {'with' if live else 'without'} live view: {runs[live][-1]}", flush=True)
    fmt = lambda rs: "; ".join(f"{m} blocks lost, {t}" for m, t in rs)
    lost_off = sum(m for m, _ in runs[False])
    lost_on = sum(m for m, _ in runs[True])
    ok = lost_on <= lost_off
    return ([f"## Real time: {seconds:g} s runs of bench/bench_realtime.py, alternately without / with `--live`",
             "",
             "| variant | per run (blocks lost over the 7 streams, lateness of the master) |",
             "|---|---|",
             f"| without live view | {fmt(runs[False])} |",
             f"| live view + 1 client | {fmt(runs[True])} |",
             "",
             f"Result: {lost_on} blocks lost with the live view, {lost_off} without: "
             + ("no extra lost block." if ok else "MORE blocks lost with the live view.")], ok)


if __name__ == "__main__":
    sys.exit(main())

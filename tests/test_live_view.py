"""The live view (``store-rig launch --live``, ``store-rig play --live``) seen by a real
Foxglove-protocol WebSocket client (the ``websockets`` package, speaking the protocol's JSON
and binary frames itself):

- during a sim-time run the client receives every message of the channels it subscribed
  to, byte for byte what DDS carried, with the type's full ros2msg schema (decoded here by
  the independent ``mcap_ros2`` decoder from the advertised schema text alone);
- a parameter set from the client changes the gust frequency at the next blocks, the bag
  records the command; ``back_off`` reaches the plant (its airspeed ramps down);
- bad clients (a malformed frame, an unknown channel id, a client that stops reading) are
  answered or dropped by the server while the good client and the run lose nothing;
- ``play --live`` serves a reference bag: every message, in order, with the bag's schemas;
- the core pieces (decimation, steering limits) and the committed layout.
"""
from __future__ import annotations

import contextlib
import json
import math
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")
from websockets.sync.client import connect  # noqa: E402

from store_rig.monitor import live_view as core  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / "config" / "foxglove" / "store_rig.json"
SUBPROTOCOL = "foxglove.sdk.v1"
STREAMS = ("/gust_generator/gust", "/store_plant/state", "/sensors/rvdt_plunge", "/sensors/gust_probe")


def served_port(read_line, what: str, timeout: float = 120.0) -> int:
    """The port a server started with port 0 took, from the line it prints once it listens
    ("... serving ws://127.0.0.1:PORT"): no port is chosen here and then taken by another
    process before the server binds it.  ``read_line()``: the next line of its output ("" for
    none yet)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = re.search(r"serving (?:.* on )?ws://127\.0\.0\.1:(\d+)", read_line())
        if m:
            return int(m.group(1))
    raise TimeoutError(f"{what}: no 'serving ws://...' line within {timeout:g} s")


def log_lines(path: Path):
    """``read_line`` over a log file another process is writing (waits for it to appear)."""
    state = {"fh": None}

    def read_line() -> str:
        if state["fh"] is None:
            if not path.exists():
                time.sleep(0.05)
                return ""
            state["fh"] = open(path, encoding="utf-8", errors="replace")
        line = state["fh"].readline()
        if not line:
            time.sleep(0.05)
        return line
    return read_line


class Client:
    """A Foxglove WebSocket client: a thread takes every frame into ``data[topic]`` (payload
    bytes, log time), ``status`` and ``params``; ``rcvbuf`` shrinks the socket's receive
    buffer and ``read=False`` never reads (a client that stops reading)."""

    def __init__(self, port: int, timeout: float = 120.0, rcvbuf: int | None = None):
        end = time.monotonic() + timeout
        while True:
            sock = socket.socket()
            if rcvbuf:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            try:
                sock.connect(("127.0.0.1", port))
                break
            except OSError:
                sock.close()
                if time.monotonic() > end:
                    raise
                time.sleep(0.1)
        self._stack = contextlib.ExitStack()      # connect() is a context manager (websockets >= 14)
        self.ws = self._stack.enter_context(connect(f"ws://127.0.0.1:{port}", sock=sock, subprotocols=[SUBPROTOCOL],
                                                    max_size=None))
        self.info = json.loads(self.ws.recv(timeout=10))
        self.channels: dict[int, dict] = {}
        self.subs: dict[int, dict] = {}
        self.data: dict[str, list] = {}
        self.status: list[dict] = []
        self.params: dict[str, list] = {}
        self.closed = False
        self.lock = threading.Lock()
        self.thread = None

    def advertised(self, topics, timeout: float = 60.0) -> None:
        """Read until every topic of ``topics`` is advertised."""
        end = time.monotonic() + timeout
        while not set(topics) <= {c["topic"] for c in self.channels.values()}:
            self._take(self.ws.recv(timeout=max(end - time.monotonic(), 0.01)))

    def subscribe(self, topics) -> None:
        subs = [{"id": cid, "channelId": cid} for cid, c in self.channels.items() if c["topic"] in topics]
        for s in subs:
            self.subs[s["id"]] = self.channels[s["channelId"]]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        self.request_parameters("sync")          # answered after the subscription is in force

    def request_parameters(self, rid: str) -> None:
        self.ws.send(json.dumps({"op": "getParameters", "parameterNames": [], "id": rid}))

    def set_parameters(self, rid: str, **values) -> None:
        params = [{"name": k.replace("__", "."), "value": v} for k, v in values.items()]
        self.ws.send(json.dumps({"op": "setParameters", "parameters": params, "id": rid}))

    def wait_reply(self, rid: str, timeout: float = 30.0) -> list:
        end = time.monotonic() + timeout
        while rid not in self.params:
            if self.thread is None:
                self._take(self.ws.recv(timeout=max(end - time.monotonic(), 0.01)))
            elif time.monotonic() > end:
                raise TimeoutError(rid)
            else:
                time.sleep(0.01)
        return self.params[rid]

    def start(self) -> None:
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        try:
            for frame in self.ws:
                self._take(frame)
        except websockets.ConnectionClosed:
            pass
        self.closed = True

    def _take(self, frame) -> None:
        if isinstance(frame, bytes):
            if frame[0] == 0x01:                     # message data: sub id, log time, payload
                sid, log_time = struct.unpack_from("<IQ", frame, 1)
                with self.lock:
                    self.data.setdefault(self.subs[sid]["topic"], []).append((frame[13:], log_time))
            return
        m = json.loads(frame)
        if m["op"] == "advertise":
            self.channels.update({c["id"]: c for c in m["channels"]})
        elif m["op"] == "status":
            self.status.append(m)
        elif m["op"] == "parameterValues":
            self.params[m.get("id", "")] = m["parameters"]

    def payloads(self, topic: str) -> list[bytes]:
        with self.lock:
            return [d for d, _ in self.data.get(topic, [])]

    def rows(self, topic: str) -> list[dict]:
        """The messages of ``topic`` as dicts: JSON parsed, CDR decoded with the channel's
        advertised ros2msg schema by mcap_ros2's decoder (NaN as None)."""
        chan = next(c for c in self.channels.values() if c["topic"] == topic)
        if chan["encoding"] == "json":
            return [json.loads(d) for d in self.payloads(topic)]
        return [cdr_fields(chan["schemaName"], chan["schema"], d) for d in self.payloads(topic)]

    def close(self) -> None:
        self._stack.close()


# -- a sim-time run with the live view --------------------------------------------------
def _run(run_file, ros_env, tmp_path, duration: float, extra=()):
    sys.path.insert(0, str(Path(__file__).parent))
    from test_nodes_integration import Collector  # the DDS reference: a lockstep participant

    path = run_file(name="lv_sim", run={"duration": duration, "mode": "sim_time", "seed": 3, "dof_mode": "plunge_only"},
                    gust={"frequency": 4.29, "amplitude_deg": 1.0})
    bag = tmp_path / "bag"
    col = Collector("test_viewer", deterministic=True)
    cmd = [sys.executable, "-m", "store_rig.cli", "launch", str(path), "--no-progress", "--namespace", "/",
           "--run-dir", str(tmp_path / "rundir"), "--bag", str(bag), "--live", "--live-port", "0",
           "--participant", "/test_viewer", *extra]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return col, proc, bag


def _spin(col, proc, ready, tick, timeout: float = 300.0) -> str:
    """Spin the DDS reference until the run ends; it joins the lockstep (so the master starts)
    only once ``ready()``: the WebSocket clients are subscribed."""
    end = time.monotonic() + timeout
    while proc.poll() is None:
        assert time.monotonic() < end, "the run did not finish"
        col.ex.spin_once(timeout_sec=0.02)
        if ready():
            col.gate.ready()
        tick()
    for _ in range(15):
        col.ex.spin_once(timeout_sec=0.02)
    return proc.stdout.read()


def test_live_run_every_message_schema_steering_and_bad_clients(run_file, ros_env, tmp_path):
    from mcap_ros2._dynamic import generate_dynamic

    from store_rig.bag.schema import msg_definition

    col, proc, bag = _run(run_file, ros_env, tmp_path, duration=4.0)
    from test_nodes_integration import STREAMS as REFERENCE_STREAMS  # what the reference acknowledges

    clients = []
    try:
        # port 0: the node takes a free port and logs it (the launcher writes its output here)
        port = served_port(log_lines(tmp_path / "rundir" / "sensor_emulator.log"), "live_view")   # its host process
        good = Client(port)
        clients.append(good)
        everything = list(STREAMS) + ["/store_plant/conditions", "/gust_generator/command",
                                      "/store_plant/airspeed_command", core.RESPONSE]
        good.advertised(everything)
        good.subscribe(everything)
        good.wait_reply("sync")
        good.start()
        # bad clients: malformed frames, an unknown channel id, one that stops reading
        bad = Client(port)
        clients.append(bad)
        bad.ws.send("{not json")
        bad.ws.send(b"\xff\x00\x01")
        bad.ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 987654}]}))
        bad.request_parameters("after")
        bad.wait_reply("after")
        stalled = Client(port, rcvbuf=2048)
        clients.append(stalled)
        stalled.advertised(everything)
        stalled.subscribe(everything)
        stalled.wait_reply("sync")          # from here on it never reads
        sent = {}

        def tick():
            n = len(good.payloads("/gust_generator/gust"))
            if n >= 20 and "freq" not in sent:
                # the client's count, and the DDS reference's (a lockstep participant, so the
                # master is at most lockstep_window blocks past it); the viewer forwards in
                # batches, so the client may be behind the reference
                sent["freq"], sent["freq_ref"] = n, min(len(col.raw[t]) for t in REFERENCE_STREAMS)
                good.set_parameters("freq", gust__frequency=5.5)
            if n >= 40 and "back" not in sent:
                sent["back"] = n
                good.set_parameters("back", back_off=True)

        out = _spin(col, proc, lambda: True, tick)
        assert proc.returncode == 0, out
        time.sleep(0.5)                      # the last frames in flight
    finally:
        col.close()
        for c in clients:
            c.close()

    # every message of the subscribed streams, unchanged, in order, as DDS delivered it
    for topic in STREAMS:
        assert good.payloads(topic) == col.raw[topic.lstrip("/")], f"{topic}: differs from DDS"
    assert len(good.payloads("/gust_generator/gust")) == 80          # 4 s at 800 Hz in blocks of 40
    # the schema: full ros2msg text; the mcap_ros2 decoder reads the payloads with it alone
    chans = {c["topic"]: c for c in good.channels.values()}
    for topic, type_name in (("/store_plant/state", "store_rig_msgs/msg/PlantState"),
                             ("/gust_generator/gust", "store_rig_msgs/msg/GustState")):
        c = chans[topic]
        assert (c["encoding"], c["schemaEncoding"], c["schemaName"]) == ("cdr", "ros2msg", type_name)
        assert c["schema"] == msg_definition(type_name) and "MSG: std_msgs/Header" in c["schema"]
        decode = generate_dynamic(type_name, c["schema"])[type_name]
        first = decode(good.payloads(topic)[0])
        assert first.first_sample == 0 and len(first.alpha_g) == 40
    # /live/response: every 4th sample (200 Hz of 800 Hz) of h and the gust, at its sample time
    rows = good.rows(core.RESPONSE)
    h = np.concatenate([np.asarray(generate_dynamic("store_rig_msgs/msg/SensorSamples",
                        chans["/sensors/rvdt_plunge"]["schema"])["store_rig_msgs/msg/SensorSamples"](b).samples)
                        for b in good.payloads("/sensors/rvdt_plunge")])
    assert len(rows) == h.size // 4
    assert [r["h"] for r in rows] == h[::4].tolist()
    assert [r["t"] for r in rows] == pytest.approx(np.arange(0, 4.0, 1 / 200.0).tolist(), abs=1e-9)

    # steering: the frequency changed at one block boundary, soon after the command
    gust = [generate_dynamic("store_rig_msgs/msg/GustState", chans["/gust_generator/gust"]["schema"])
            ["store_rig_msgs/msg/GustState"](b) for b in good.payloads("/gust_generator/gust")]
    fcmd = [g.frequency_cmd for g in gust]
    switch = fcmd.index(5.5)
    assert set(fcmd[:switch]) == {4.29} and set(fcmd[switch:]) == {5.5}
    # sent when the client had 20 blocks (all before the switch); the master runs at most
    # lockstep_window (8) blocks ahead of the slowest participant, the DDS reference at most,
    # so the next block computed is at most 8 + 1 after the reference's count
    assert sent["freq"] <= switch <= sent["freq_ref"] + 9
    assert any(p["name"] == core.GUST_FREQUENCY and p["value"] == 5.5 for p in good.params["freq"])
    # back-off: the plant's airspeed ramps to the campaign's back-off at its rate
    from store_rig.monitor.campaign import CampaignSettings

    back = CampaignSettings.from_dict({})
    decode = generate_dynamic("store_rig_msgs/msg/RunConditions", chans["/store_plant/conditions"]["schema"])
    cond = [decode["store_rig_msgs/msg/RunConditions"](b) for b in good.payloads("/store_plant/conditions")]
    assert any(c.airspeed_target == back.backoff_to and c.airspeed_rate == back.backoff_rate for c in cond)
    state = [generate_dynamic("store_rig_msgs/msg/PlantState", chans["/store_plant/state"]["schema"])
             ["store_rig_msgs/msg/PlantState"](b) for b in good.payloads("/store_plant/state")]
    u = np.concatenate([s.airspeed for s in state])
    assert u[0] == 25.7 and u[-1] < 25.7
    down = np.diff(u)[np.diff(u) < 0]
    assert np.allclose(down, -back.backoff_rate / 800.0)          # the ramp rate, per sample

    # the bag records what the viewer did, on the command topics
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    cmds = {}
    with open(next(bag.glob("*.mcap")), "rb") as fh:
        for _, channel, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/gust_generator/command", "/store_plant/airspeed_command"]):
            cmds.setdefault(channel.topic, []).append(msg)
    assert [m.frequency for m in cmds["/gust_generator/command"]] == [5.5]
    # stamped in the run's time: the viewer's clock follows /clock (taken in its batches)
    for m in cmds["/gust_generator/command"] + cmds["/store_plant/airspeed_command"]:
        assert 0.0 < m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec <= 4.0, m.header
    assert [(m.target, m.rate) for m in cmds["/store_plant/airspeed_command"]] == \
        [(back.backoff_to, back.backoff_rate)]
    from store_rig.bag import BagReader

    counts = {t: i.count for t, i in BagReader(str(bag)).topics.items()}
    assert all(counts[t] == 80 for t in STREAMS), counts              # the run lost nothing
    assert "sequence gaps 0" in (tmp_path / "rundir" / "recorder.log").read_text()

    # bad clients: each malformed frame and the unknown channel answered with an error status
    errors = [s["message"] for s in bad.status if s["level"] == 2]
    assert any("Invalid message" in e for e in errors) and any("987654" in e for e in errors), errors
    # the stalled client: dropped messages (or the connection) instead of holding anything up
    stalled.start()
    time.sleep(2.0)
    total = sum(len(good.payloads(t)) for t in everything)
    got = sum(len(stalled.payloads(t)) for t in everything)
    print(f"stalled client: {got} of {total} messages, closed={stalled.closed}")
    assert stalled.closed or got < total


def test_play_live_serves_every_bag_message(ros_env, tmp_path):
    from store_rig.bag import BagReader

    bag = REPO / "bags" / "reference" / "identification_lift"
    reader = BagReader(str(bag))
    # 5x the recorded timing (about 1900 messages a second), not --fast: a client that falls a
    # backlog (1024 messages) behind loses the oldest by design (the stalled client of the run test), and
    # this test's Python client on a loaded 2-core machine could fall that far behind --fast
    proc = subprocess.Popen([sys.executable, "-m", "store_rig.cli", "play", str(bag), "--live", "--live-port", "0",
                             "--rate", "5", "--wait-subscribers", "1"], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    client = None
    head = []
    try:
        def read_line() -> str:
            line = proc.stdout.readline()
            head.append(line)
            if not line and proc.poll() is not None:
                raise AssertionError("play --live ended before serving: " + "".join(head))
            return line
        port = served_port(read_line, "play --live")
        client = Client(port)
        served = [t for t in reader.topics if t not in ("/clock", "/lockstep/ack")]
        client.advertised(served + [core.RESPONSE])
        client.subscribe(served + [core.RESPONSE])
        client.start()
        out = proc.communicate(timeout=120)[0]
        time.sleep(0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
        if client is not None:
            client.close()
    assert proc.returncode == 0, "".join(head) + out
    chans = {c["topic"]: c for c in client.channels.values()}
    for topic in served:
        assert client.payloads(topic) == [m.data for m in reader.messages([topic])], topic
        assert chans[topic]["schema"] == reader.topics[topic].schema_text
    n_gust = sum(len(m.data) > 0 for m in reader.messages(["/gust_generator/gust"]))
    assert len(client.rows(core.RESPONSE)) == n_gust * 40 // 4


def test_play_live_keeps_the_recorded_timing_scaled_by_rate():
    from store_rig.bag import BagReader
    from store_rig.offline.live_replay import SKIPPED, serve_bag

    reader = BagReader(str(REPO / "bags" / "reference" / "identification_lift"))
    times = [m.log_time for m in reader.messages() if m.topic not in SKIPPED]   # what is served
    span = (max(times) - min(times)) * 1e-9
    live = core.LiveServer(port=0)
    try:
        t0 = time.monotonic()
        n = serve_bag(reader, live, rate=8.0)
        wall = time.monotonic() - t0
    finally:
        live.stop()
    assert n > 0
    # paced on the recorded log times / 8: never early; late by at most the serving work
    # itself (about 1500 messages, well under a second here even on a loaded machine)
    assert span / 8.0 <= wall < span / 8.0 + 2.0, (span, wall)


def test_play_live_refuses_a_busy_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "store_rig.cli", "play", str(REPO / "bags/reference/identification_lift"),
                            "--live", "--live-port", str(port)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert f"cannot listen on 127.0.0.1:{port}" in r.stderr


# -- the core pieces ------------------------------------------------------------------------
def _outward_address() -> str | None:
    """This machine's address on its outward interface, if it has one (no packet is sent)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("10.255.255.255", 1))
            addr = s.getsockname()[0]
        except OSError:
            return None
    return None if addr.startswith("127.") else addr


def test_a_client_subscribing_later_gets_the_run_conditions_in_force():
    """RunConditions are latched in ROS (they change rarely): a client that subscribes after
    they were sent gets the latest, once, and a client subscribed before gets each as sent."""
    from store_rig.bag.schema import msg_definition

    topic, type_name = "/store_plant/conditions", "store_rig_msgs/msg/RunConditions"
    live = core.LiveServer("127.0.0.1", 0, topics=[(topic, type_name, msg_definition(type_name))])
    clients = []
    try:
        def subscribed() -> Client:
            c = Client(live.port)
            clients.append(c)
            c.advertised([topic])
            n = live.subscribers
            c.subscribe([topic])
            c.start()
            end = time.monotonic() + 10
            while live.subscribers == n and time.monotonic() < end:     # the server took the subscription
                time.sleep(0.01)
            return c

        early = subscribed()
        log = live.logger(topic, type_name, msg_definition(type_name))
        first, second = b"\x00\x01\x00\x00first", b"\x00\x01\x00\x00second"
        log(first, 1)
        log(second, 2)
        late = subscribed()
        end = time.monotonic() + 10
        while (len(late.payloads(topic)) < 1 or len(early.payloads(topic)) < 2) and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.3)                                   # nothing more comes
        assert late.payloads(topic) == [second]
        assert early.payloads(topic) == [first, second]
    finally:
        for c in clients:
            c.close()
        live.stop()


def test_server_listens_on_loopback_only_by_default():
    live = core.LiveServer(port=0)
    try:
        assert live.url == f"ws://127.0.0.1:{live.port}"
        Client(live.port, timeout=10).close()                       # reachable on loopback
        addr = _outward_address()
        if addr is None:
            pytest.skip("no outward interface to try")
        with pytest.raises(OSError):
            socket.create_connection((addr, live.port), timeout=2).close()
    finally:
        live.stop()


def cdr_fields(type_name: str, schema: str, data: bytes) -> dict:
    """A CDR message's fields, decoded by mcap_ros2 from the ros2msg schema alone (NaN: None)."""
    from mcap_ros2._dynamic import generate_dynamic

    msg = generate_dynamic(type_name, schema)[type_name](data)
    return {f: (None if math.isnan(v) else v) for f, v in ((f, getattr(msg, f)) for f in msg.__slots__)}


def rowsof(out):
    """(log time, row) of ResponseSeries output, each row decoded with the advertised schema."""
    return [(ns, cdr_fields(core.RESPONSE_TYPE, core.RESPONSE_SCHEMA, data)) for ns, data in out]


def test_response_series_decimates_and_joins():
    s = core.ResponseSeries(("h", "gust"), rate=200.0)
    dt = 1 / 800.0
    x = np.arange(30, dtype=float)
    t10 = round(10 * dt * 1e9)
    # blocks of 10 samples: the kept samples are the run's multiples of 4, across blocks
    assert s.add("h", 0, 0, dt, x[:10]) == []                          # waits for the gust block
    rows = rowsof(s.add("gust", 0, 0, dt, -x[:10]))
    assert [(r["h"], r["gust"], r["phi"]) for _, r in rows] == [(0.0, -0.0, None), (4.0, -4.0, None), (8.0, -8.0, None)]
    assert s.add("gust", t10, 10, dt, -x[10:20]) == []
    rows = rowsof(s.add("h", t10, 10, dt, x[10:20]))
    assert [(r["h"], r["gust"]) for _, r in rows] == [(12.0, -12.0), (16.0, -16.0)]
    assert [ns for ns, _ in rows] == [round(12 * dt * 1e9), round(16 * dt * 1e9)]
    assert s.add("h", 0, 0, dt, x[:10]) == []                          # a block already out: dropped
    # a lost gust block: the h rows go out once HOLD_BLOCKS later blocks wait, with null
    late = []
    for b in range(2, 3 + core.HOLD_BLOCKS):
        late += rowsof(s.add("h", round(b * 10 * dt * 1e9), b * 10, dt, np.ones(10)))
    assert late and [r["gust"] for _, r in late] == [None] * len(late)
    assert late[0][1]["t"] == pytest.approx(20 * dt)
    # non-finite samples are NaN (a gap in a plot), infinities too
    s2 = core.ResponseSeries(("h",), rate=200.0)
    assert [r["h"] for _, r in rowsof(s2.add("h", 0, 0, dt, [math.nan, 0, 0, 0, math.inf, 0, 0, 0]))] == [None, None]
    # every signal there: each value exactly, and the message is what decode_response reads
    s4 = core.ResponseSeries(rate=200.0)
    vals = {f: np.linspace(0.1, 0.9, 8) * (i + 1) / 3 for i, f in enumerate(core.ResponseSeries.FIELDS)}
    out = []
    for f, v in vals.items():
        out = s4.add(f, 0, 0, dt, v)
    want = [{"t": k * dt, **{f: float(v[k]) for f, v in vals.items()}} for k in (0, 4)]
    assert [r for _, r in rowsof(out)] == want
    assert [core.decode_response(data) for _, data in out] == want
    with pytest.raises(ValueError, match="LiveResponse"):
        core.decode_response(out[0][1][:-1])


def test_steering_commands_and_refusals():
    sent = []
    cfg = {"gust": {"frequency": 4.29, "amplitude_deg": 1.0, "enabled": True}, "run": {"airspeed": 25.7}}
    st = core.Steering(cfg, lambda *a: sent.append(("gust",) + a), lambda *a: sent.append(("air",) + a), 15.0, 2.0)
    assert st.set({core.GUST_FREQUENCY: 6.2}) == []
    assert sent[-1][:3] == ("gust", True, 6.2) and math.isnan(sent[-1][3])
    assert st.set({core.GUST_AMPLITUDE: 0.5}) == [] and sent[-1][3] == pytest.approx(math.radians(0.5))
    assert st.set({core.BACK_OFF: True}) == [] and sent[-1] == ("air", 15.0, 2.0)
    st.airspeed = 12.0                            # already below the back-off speed: hold, never climb
    assert st.set({core.BACK_OFF: True}) == [] and sent[-1] == ("air", 12.0, 2.0)
    n = len(sent)
    for bad in ({core.GUST_FREQUENCY: 0.0}, {core.GUST_FREQUENCY: 51.0}, {core.AIRSPEED_TARGET: -1.0},
                {core.GUST_ENABLED: 1}, {"gust.phase": 1.0}, {core.AIRSPEED_RATE: math.nan}):
        errors = st.set(bad)
        assert len(errors) == 1 and "\n" not in errors[0], bad
    assert len(sent) == n                         # nothing refused was sent


def test_result_rows_from_the_live_messages():
    from types import SimpleNamespace as NS

    stamp = NS(header=NS(stamp=NS(sec=12, nanosec=500_000_000)))
    lco = NS(**vars(stamp), cycle=7, label="limit_cycle", classification=3, amplitude_peak=0.02,
             amplitude_rms=0.014, frequencies=[2.5, 5.0], growth_rate=0.0, airspeed=27.0,
             flutter_speed_predicted=28.0, flutter_speed_stderr=0.25)
    row = core.lco_row(lco)
    assert (row["t"], row["cycle"], row["label"], row["alarm"], row["frequency"]) == (12.5, 7, "limit_cycle", True, 2.5)
    assert core.lco_row(NS(**{**vars(lco), "label": "forced", "frequencies": []}))["alarm"] is False
    f = core.flutter_row(lco)
    assert (f["flutter_speed"], f["band_low"], f["band_high"], f["airspeed"]) == (28.0, 27.5, 28.5, 27.0)
    none = core.flutter_row(NS(**{**vars(lco), "flutter_speed_predicted": math.nan, "flutter_speed_stderr": math.nan}))
    assert none["flutter_speed"] is None and none["band_low"] is None        # JSON has no NaN
    json.dumps(none, allow_nan=False)
    cfg_coeff = {"L": {"lambda": 0.195, "delta": 1.615, "s": 2.51}}
    coef = NS(**vars(stamp), cycle=3, coefficient="L", method="output_error", valid=True, airspeed=25.7,
              names=["lambda", "delta", "s"], values=[0.2, 1.6, 2.5], stderr=[0.01, 0.1, 0.2])
    c = core.coefficient_row(coef, cfg_coeff)
    assert c["identified"] == {"lambda": 0.2, "delta": 1.6, "s": 2.5} and c["configured"] == cfg_coeff["L"]


def test_relative_names():
    assert core.relative("/rig1/lco/status", "/rig1") == "/lco/status"
    assert core.relative("/lco/status", "/") == "/lco/status"
    assert core.relative("/diagnostics", "/rig1") == "/diagnostics"
    assert core.relative("/rig10/lco/status", "/rig1") == "/rig10/lco/status"


def test_layout_paths_exist_live_and_in_the_bags():
    """Every message path of the committed layout names a derived channel field or a field of
    a topic the reference bags hold (so the layout opens a recorded bag too)."""
    from store_rig.bag import BagReader

    layout = json.loads(LAYOUT.read_text())
    assert {"configById", "layout", "globalVariables", "userNodes"} <= set(layout)
    schemas = {}
    for b in sorted((REPO / "bags" / "reference").iterdir()):
        for name, info in BagReader(str(b)).topics.items():
            schemas[name] = info.schema_text
    paths = []
    for cfg in layout["configById"].values():
        paths += [p["value"] for p in cfg.get("paths", [])]
        if "topicPath" in cfg:
            paths.append(cfg["topicPath"])
    assert len(paths) > 20
    for path in paths:
        topic = path.split("{")[0].split(".")[0]
        field = path[len(topic):].lstrip(".").split("{")[-1].split("}")[-1].lstrip(".").split(".")[0].split("[")[0]
        if topic in core.SCHEMAS:
            assert not field or field in core.SCHEMAS[topic]["properties"], path
        elif topic == core.RESPONSE:
            assert not field or field in {line.split()[1] for line in core.RESPONSE_SCHEMA.splitlines()
                                          if line.strip() and not line.startswith("#")}, path
        else:
            assert topic in schemas, path
            fields = {line.split()[1] for line in schemas[topic].split("=" * 80)[0].splitlines()
                      if line.strip() and not line.startswith("#") and len(line.split()) > 1}
            assert not field or field in fields, path
    # the layout's panels sit in its tree, each once
    text = json.dumps(layout["layout"])
    assert all(text.count(f'"{k}"') == 1 for k in layout["configById"])

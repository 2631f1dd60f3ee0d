"""The live view of a run: what a Foxglove WebSocket client sees, and how it steers (no ROS).

A :class:`LiveServer` (the ``foxglove-sdk`` server, Foxglove WebSocket protocol) is fed
messages by the ``live_view`` node (live run) or by ``store-rig play --live`` (a bag):

- the run's topics, under their names relative to the run's namespace made absolute
  (``/<run id>/store_plant/state`` is served as ``/store_plant/state``, so one layout fits
  every run), each with its full ``ros2msg`` schema and the CDR bytes unchanged;
- derived channels that plot directly (:class:`Derived`): ``/live/response`` (h, phi,
  gust angle and probe decimated to about ``SERIES_RATE`` Hz, one message per kept sample,
  CDR with a ros2msg schema: 5 doubles need no text), and, in JSON, ``/live/lco`` (class,
  amplitude, frequency per cycle), ``/live/coefficients`` (identified coefficients per cycle
  beside the configured ones) and ``/live/flutter`` (the predicted flutter speed with its
  2-sigma band against the airspeed).

Steering (:class:`Steering`) maps the parameters a client sets (Foxglove parameter
protocol) to the commands of the run's command topics: gust set-points (frequency in Hz,
amplitude in deg, on/off) as GustCommand, the airspeed target/rate as AirspeedCommand, and
``back_off`` as the airspeed command the campaign sends on an alarm (to ``backoff_to`` at
``backoff_rate``, :class:`store_rig.monitor.campaign.CampaignSettings`).  The node publishes them,
so the bag records what the viewer did.

A slow client is the server's problem, not the run's: the SDK keeps a bounded queue per
client (``backlog`` messages; the oldest data message is dropped when it is full, a client
whose control queue fills is disconnected) and logging never waits for a client.
"""
from __future__ import annotations

import bisect
import json
import math
import struct
import threading
from typing import TYPE_CHECKING, Any, cast

import foxglove
import numpy as np
from foxglove.websocket import Capability, Parameter, ServerListener, StatusLevel

from ..errors import UserError
from ..ros import names

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from foxglove.websocket import ChannelView, Client

# Imported where first used, not here: the CDR decoders (store_rig.offline.replay, which brings
# the identification: numba, about 0.7 s), the gust generator's and the tunnel's limits
# (store_rig.model.gust brings scipy.signal, about 1 s) and the LCO classes.  Serving a bag
# (``store-rig play --live``) needs none of them before it serves.

SERIES_RATE = 200.0      # Hz, rate of the decimated time series
#: blocks a response row waits for a missing signal before it goes out without it, in real
#: time (20 blocks/s: a lost block delays the rows by 1 s).  In sim time nothing is lost, but
#: the viewer's executor may take one stream's blocks well after another's (seen: more than
#: 20 behind under load), so there the node waits up to the streams' reader depth
#: (topics.LOCKSTEP_DEPTH), beyond which DDS would have skipped the block anyway
HOLD_BLOCKS = 20
DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
DEFAULT_BACKLOG = 1024   # messages queued per client (the SDK's default)

RESPONSE, LCO, COEFFICIENTS, FLUTTER = "/live/response", "/live/lco", "/live/coefficients", "/live/flutter"
#: topics whose latest message a client gets when it subscribes (latched in ROS: the run
#: conditions change rarely, and a viewer connecting mid-run should show those in force)
LATCHED = frozenset({"/" + names.CONDITIONS})

#: relative topic -> field of /live/response (h, phi and the probe as measured, the gust angle as generated)
SERIES_SOURCES = {names.SENSOR_PREFIX + "rvdt_plunge": "h", names.SENSOR_PREFIX + "rvdt_pitch": "phi",
                  names.GUST: "gust", names.SENSOR_PREFIX + "gust_probe": "probe"}

#: /live/response: one kept sample, CDR (little endian) of this ros2msg type
RESPONSE_TYPE = "store_rig/msg/LiveResponse"
RESPONSE_SCHEMA = """\
# One sample of the run's response, decimated to about 200 Hz (series_rate).
# NaN: the run lacks the signal, or its block was still missing when the row went out.
float64 t      # s, run time of the sample
float64 h      # m, plunge (rvdt_plunge)
float64 phi    # rad, pitch (rvdt_pitch)
float64 gust   # rad, gust angle alpha_G (gust_generator)
float64 probe  # Pa, gust probe (gust_probe)
"""
_CDR_LE = b"\x00\x01\x00\x00"        # CDR encapsulation: plain CDR, little endian
_ROW_BYTES = 5 * 8

_NUM = {"type": ["number", "null"]}
#: the JSON schemas of the other derived channels
SCHEMAS = {
    LCO: {"type": "object", "title": "store_rig.LiveLco", "properties": {
        "t": {"type": "number"}, "cycle": {"type": "integer"}, "label": {"type": "string"},
        "classification": {"type": "integer"}, "alarm": {"type": "boolean"},
        "amplitude_peak": _NUM, "amplitude_rms": _NUM, "frequency": {**_NUM, "description": "Hz, dominant"},
        "growth_rate": _NUM, "airspeed": _NUM}},
    COEFFICIENTS: {"type": "object", "title": "store_rig.LiveCoefficients", "properties": {
        "t": {"type": "number"}, "cycle": {"type": "integer"}, "coefficient": {"type": "string"},
        "method": {"type": "string"}, "valid": {"type": "boolean"}, "airspeed": _NUM,
        "identified": {"type": "object"}, "stderr": {"type": "object"}, "configured": {"type": "object"}}},
    FLUTTER: {"type": "object", "title": "store_rig.LiveFlutter", "properties": {
        "t": {"type": "number"}, "airspeed": {**_NUM, "description": "m/s, tunnel"},
        "flutter_speed": {**_NUM, "description": "m/s, predicted (Zimmerman-Weissenburger)"},
        "band_low": _NUM, "band_high": _NUM}},
}



def relative(topic: str, namespace: str) -> str:
    """``topic`` with the run's ``namespace`` stripped ("/rig1/lco/status" -> "/lco/status");
    topics outside it (``/diagnostics``) stay as they are."""
    ns = namespace.rstrip("/")
    return topic[len(ns):] if ns and topic.startswith(ns + "/") else topic


def _num(v: float) -> float | None:
    """JSON-safe number: NaN and infinities become null (JSON has no NaN)."""
    v = float(v)
    return v if math.isfinite(v) else None


def decode_gust_block(data: bytes) -> tuple[int, int, float, np.ndarray]:
    """(stamp ns, first sample, sample period s, alpha_G rad) of a GustState's CDR bytes."""
    if len(data) >= 40 and data[1] == 0x01 and data[12:17] == b"\x01\x00\x00\x00\x00":
        # the layout every block has (empty frame_id): stamp at 4, k0 and dt at 20, then
        # alpha_g's count at 36 and its doubles at 44 (8-aligned counted from the offset 4)
        sec, nsec = struct.unpack_from("<iI", data, 4)
        k0, dt, n = struct.unpack_from("<QdI", data, 20)
        x = np.frombuffer(data, dtype="<f8", count=n, offset=44) if n else np.zeros(0)
        return sec * 10 ** 9 + nsec, k0, dt, x
    from ..bag.decode import CdrReader

    r = CdrReader(data)
    h = r.header()
    k0, dt = r.u64(), r.f64()
    return h.stamp.sec * 10 ** 9 + h.stamp.nanosec, k0, dt, r.f64_seq()


def _sensor_decoder() -> Callable[[bytes], tuple[int, int, float, np.ndarray]]:
    """``f(SensorSamples CDR bytes) -> (stamp ns, first sample, sample period s, samples)``."""
    from ..bag.decode import decode_sensor_samples

    def decode(data: bytes) -> tuple[int, int, float, np.ndarray]:
        b = decode_sensor_samples(data)
        return b.stamp_ns, b.first_sample, b.sample_period, b.samples
    return decode


class ResponseSeries:
    """Joins the decimated h, phi, gust and probe blocks into rows of ``/live/response``.

    Sample k is kept when k is a multiple of ``round(fs / rate)`` (800 Hz -> every 4th, 200 Hz),
    so the kept samples of all signals coincide.  ``fields``: the signals the run has.  A
    block's rows go out once each of them delivered that block, or, when one is missing (a
    lost real-time block), once ``hold`` later blocks wait: then with null for it.  A
    block older than rows already out is dropped (each sample time goes out once).

    Per block, not per sample: the kept samples are one slice of the block, the sample
    times one array, and the rows' bytes are one array's when the block goes out."""

    FIELDS = ("h", "phi", "gust", "probe")

    def __init__(self, fields: Iterable[str] = FIELDS, rate: float = SERIES_RATE, hold: int = HOLD_BLOCKS):
        self.rate = float(rate)
        self.hold = int(hold)
        self.fields = set(fields)
        self.pending: dict[int, dict] = {}     # first sample -> {"t": ns array, "n": samples, field: values}
        self.order: list[int] = []             # the first samples of ``pending``, ascending
        self.next_k = 0                        # blocks before this first sample are out
        self._steps: dict[float, int] = {}     # sample period -> decimation step

    def add(self, field: str, stamp_ns: int, k0: int, dt: float, samples: np.ndarray) -> list[tuple[int, bytes]]:
        """One block of ``field``; returns the rows now complete as (log time ns, CDR bytes)."""
        if k0 < self.next_k:
            return []
        step = self._steps.get(dt)
        if step is None:
            step = self._steps[dt] = max(1, int(round(1.0 / (dt * self.rate))))
        i0 = (-k0) % step
        entry = self.pending.get(k0)
        if entry is None:
            n = len(samples)
            t = stamp_ns + np.round((np.arange(len(range(i0, n, step))) * step + i0) * dt * 1e9)
            entry = self.pending[k0] = {"t": t, "n": n, "have": set()}
            bisect.insort(self.order, k0)
        entry[field] = np.asarray(samples, dtype=float)[i0::step]
        entry["have"].add(field)
        out: list[tuple[int, bytes]] = []
        while self.order:
            k = self.order[0]
            entry = self.pending[k]
            if not self.fields <= entry["have"] and len(self.pending) <= self.hold:
                break
            del self.pending[k]
            self.order.pop(0)
            self.next_k = k + entry["n"]
            out.extend(self._rows(entry))
        return out

    def _rows(self, entry: dict) -> list[tuple[int, bytes]]:
        """Each kept sample as its CDR message (t and the FIELDS as doubles; NaN for a signal
        that is missing, and for infinities, which a plot cannot place either)."""
        t = entry["t"]
        table = np.full((t.size, 1 + len(self.FIELDS)), np.nan)
        table[:, 0] = t * 1e-9
        for j, f in enumerate(self.FIELDS, start=1):
            c = entry.get(f)
            if c is not None and c.size == t.size:
                table[:, j] = c
        table[np.isinf(table)] = np.nan
        raw = table.astype("<f8").tobytes()
        return list(zip(t.astype(np.int64).tolist(),
                        [_CDR_LE + raw[i:i + _ROW_BYTES] for i in range(0, len(raw), _ROW_BYTES)]))


def decode_response(data: bytes) -> dict:
    """A ``/live/response`` message as {"t", "h", "phi", "gust", "probe"} (NaN kept)."""
    if len(data) != 4 + _ROW_BYTES or data[:2] != _CDR_LE[:2]:
        raise ValueError(f"not a {RESPONSE_TYPE} message ({len(data)} bytes)")
    return dict(zip(("t", *ResponseSeries.FIELDS), struct.unpack_from("<5d", data, 4)))


def lco_row(m: Any) -> dict:
    """``/live/lco`` from a decoded LcoStatus."""
    from .lco.classes import ALARM_CLASSES

    f = np.asarray(m.frequencies, dtype=float)
    return {"t": _stamp_s(m), "cycle": int(m.cycle), "label": m.label, "classification": int(m.classification),
            "alarm": m.label in ALARM_CLASSES, "amplitude_peak": _num(m.amplitude_peak),
            "amplitude_rms": _num(m.amplitude_rms), "frequency": _num(f[0]) if f.size else None,
            "growth_rate": _num(m.growth_rate), "airspeed": _num(m.airspeed)}


def flutter_row(m: Any) -> dict:
    """``/live/flutter`` from a decoded LcoStatus: the prediction and its band of two standard
    deviations (about 95 %) beside the airspeed of the report."""
    u, s = float(m.flutter_speed_predicted), float(m.flutter_speed_stderr)
    return {"t": _stamp_s(m), "airspeed": _num(m.airspeed), "flutter_speed": _num(u),
            "band_low": _num(u - 2 * s), "band_high": _num(u + 2 * s)}


def coefficient_row(m: Any, configured: dict) -> dict:
    """``/live/coefficients`` from a decoded AeroCoefficients; ``configured``: coefficient
    ("L"/"M") -> {name: value of the run's rig}."""
    ident = dict(zip(m.names, map(_num, m.values))) if m.valid else {}
    err = dict(zip(m.names, map(_num, m.stderr))) if m.valid else {}
    conf = configured.get(m.coefficient, {})
    return {"t": _stamp_s(m), "cycle": int(m.cycle), "coefficient": m.coefficient, "method": m.method,
            "valid": bool(m.valid), "airspeed": _num(m.airspeed), "identified": ident, "stderr": err,
            "configured": dict(conf)}


def configured_coefficients(cfg: dict | None) -> dict:
    """The run's ONERA coefficients (lambda, delta, s of lift and moment), as the rig is built
    with them: {"L": {...}, "M": {...}}; empty without a configuration."""
    if not cfg:
        return {}
    from ..model.params import rig_params

    rp = rig_params(cfg)
    return {z: {n: float(getattr(rp, f"{n}_{z}")) for n in ("lambda", "delta", "s")} for z in ("L", "M")}


def _json(row: dict) -> bytes:
    return json.dumps(row, allow_nan=False).encode()


def _stamp_s(m: Any) -> float:
    return (int(m.header.stamp.sec) * 10 ** 9 + int(m.header.stamp.nanosec)) * 1e-9


def series_fields(topics: Iterable[str]) -> list[str]:
    """The /live/response fields whose source topics (relative names) the run has."""
    have = {t.lstrip("/") for t in topics}
    return [f for src, f in SERIES_SOURCES.items() if src in have]


class Derived:
    """The derived channels of one run: fed (relative topic, type, CDR bytes), returns
    ``[(channel, log time ns, payload bytes)]`` (CDR for /live/response, JSON text for the
    others); ``fields``: :func:`series_fields` of the run.
    ``wanted(channel)`` says whether any client listens, so nothing is decoded for channels
    no one subscribed to.  :meth:`handler` gives the work for one topic once (the node calls
    it per message without looking the topic up again)."""

    def __init__(self, fields: Iterable[str], cfg: dict | None = None, rate: float = SERIES_RATE,
                 wanted: Callable[[str], bool] = lambda ch: True, hold: int = HOLD_BLOCKS):
        self.series = ResponseSeries(fields, rate, hold)
        self.configured = configured_coefficients(cfg)
        self.wanted = wanted
        self._handlers: dict[tuple[str, str], Callable[[bytes], list[tuple[str, int, bytes]]]] = {}

    def feed(self, rel: str, type_name: str, data: bytes) -> list[tuple[str, int, bytes]]:
        h = self._handlers.get((rel, type_name))
        if h is None:
            h = self._handlers[(rel, type_name)] = self.handler(rel, type_name)
        return h(data)

    def handler(self, rel: str, type_name: str) -> Callable[[bytes], list[tuple[str, int, bytes]]]:
        """``f(CDR bytes) -> [(channel, log time ns, payload)]`` for messages of ``rel``."""
        field = SERIES_SOURCES.get(rel.lstrip("/"))
        if field is not None:
            decode = decode_gust_block if field == "gust" else _sensor_decoder()
            add, wanted = self.series.add, self.wanted

            def series(data: bytes):
                if not wanted(RESPONSE):
                    return []
                rows = add(field, *decode(data))
                return [(RESPONSE, ns, row) for ns, row in rows] if rows else rows
            return series
        if type_name == "store_rig_msgs/msg/LcoStatus":
            return self._lco
        if type_name == "store_rig_msgs/msg/AeroCoefficients":
            return self._coefficients
        return _nothing

    def _lco(self, data: bytes) -> list[tuple[str, int, bytes]]:
        if not (self.wanted(LCO) or self.wanted(FLUTTER)):
            return []
        from ..bag.decode import decode_lco_status

        m = decode_lco_status(data)
        ns = int(round(_stamp_s(m) * 1e9))
        return [(LCO, ns, _json(lco_row(m))), (FLUTTER, ns, _json(flutter_row(m)))]

    def _coefficients(self, data: bytes) -> list[tuple[str, int, bytes]]:
        if not self.wanted(COEFFICIENTS):
            return []
        from ..bag.decode import decode_aero_coefficients

        m = decode_aero_coefficients(data)
        return [(COEFFICIENTS, int(round(_stamp_s(m) * 1e9)), _json(coefficient_row(m, self.configured)))]


def _nothing(data: bytes) -> list:
    return []


# -- steering ------------------------------------------------------------------------------
GUST_FREQUENCY, GUST_AMPLITUDE, GUST_ENABLED = "gust.frequency", "gust.amplitude_deg", "gust.enabled"
AIRSPEED_TARGET, AIRSPEED_RATE, BACK_OFF = "airspeed_target", "airspeed_rate", "back_off"


class Steering:
    """The set-points a client may set, and the commands each change sends.

    ``send_gust(enabled, frequency Hz, amplitude rad)`` and ``send_airspeed(target m/s, rate
    m/s^2)`` publish on the run's command topics (NaN leaves a gust value unchanged, as
    GustCommand defines).  ``back_off`` set to true sends the campaign's back-off (airspeed to
    ``backoff_to`` at ``backoff_rate``; the present airspeed, from RunConditions, when that is
    lower already: down, never up) and reads false again (an action, not a state)."""

    def __init__(self, cfg: dict, send_gust: Callable[[bool, float, float], None],
                 send_airspeed: Callable[[float, float], None], backoff_to: float, backoff_rate: float):
        g = cfg["gust"]
        self.values = {GUST_FREQUENCY: float(g["frequency"]), GUST_AMPLITUDE: float(g["amplitude_deg"]),
                       GUST_ENABLED: bool(g.get("enabled", True)), AIRSPEED_TARGET: float(cfg["run"]["airspeed"]),
                       AIRSPEED_RATE: 0.0, BACK_OFF: False}
        self.send_gust, self.send_airspeed = send_gust, send_airspeed
        self.backoff = (float(backoff_to), float(backoff_rate))
        self.airspeed = float(cfg["run"]["airspeed"])     # m/s, the latest RunConditions

    def check(self, name: str, value: Any) -> str | None:
        """Why ``value`` cannot be set on ``name`` (None if it can)."""
        if name not in self.values:
            return f"unknown parameter {name!r} (known: {', '.join(self.values)})"
        want = type(self.values[name])
        if want is bool and not isinstance(value, bool):
            return f"{name} must be true or false, got {value!r}"
        if want is float and (isinstance(value, bool) or not isinstance(value, (int, float))
                              or not math.isfinite(value)):
            return f"{name} must be a number, got {value!r}"
        from ..model.airspeed import MAX_AIRSPEED
        from ..model.gust import MAX_FREQUENCY

        limits = {GUST_FREQUENCY: (0.0, MAX_FREQUENCY, "Hz"), GUST_AMPLITUDE: (0.0, 10.0, "deg"),
                  AIRSPEED_TARGET: (0.0, MAX_AIRSPEED, "m/s"), AIRSPEED_RATE: (0.0, 100.0, "m/s^2")}
        if name in limits:
            lo, hi, unit = limits[name]
            if not (lo < value <= hi if name == GUST_FREQUENCY else lo <= value <= hi):
                return f"{name} = {value} outside {'(' if name == GUST_FREQUENCY else '['}{lo:g}, {hi:g}] {unit}"
        return None

    def set(self, changes: dict) -> list[str]:
        """Apply ``changes`` ({name: value}); sends the commands; returns the refusals (one line each)."""
        errors = [e for e in (self.check(n, v) for n, v in changes.items()) if e]
        if errors:
            return errors
        gust = {n: changes[n] for n in (GUST_FREQUENCY, GUST_AMPLITUDE, GUST_ENABLED) if n in changes}
        if gust:
            self.values.update(gust)
            a = gust.get(GUST_AMPLITUDE)
            self.send_gust(bool(self.values[GUST_ENABLED]), float(gust.get(GUST_FREQUENCY, math.nan)),
                           math.nan if a is None else math.radians(a))
        if changes.get(BACK_OFF):
            # down, never up: a tunnel already below backoff_to holds its airspeed
            target = min(self.backoff[0], self.airspeed)
            self.values[AIRSPEED_TARGET], self.values[AIRSPEED_RATE] = target, self.backoff[1]
            self.send_airspeed(target, self.backoff[1])
        elif AIRSPEED_TARGET in changes or AIRSPEED_RATE in changes:
            self.values.update({n: float(changes[n]) for n in (AIRSPEED_TARGET, AIRSPEED_RATE) if n in changes})
            self.send_airspeed(self.values[AIRSPEED_TARGET], self.values[AIRSPEED_RATE])
        return []

    def observe(self, type_name: str, data: bytes) -> bool:
        """Follow the command topics (another client, ``ros2 param set``, the campaign): the
        parameters show the set-points in force.  True when a value changed."""
        from ..bag.decode import CdrReader, decode_run_conditions

        if type_name == "store_rig_msgs/msg/GustCommand":
            r = CdrReader(data)
            r.header()
            enabled = bool(r.u8())
            f, a = r.f64(), r.f64()
            new = {GUST_ENABLED: enabled, **({GUST_FREQUENCY: f} if math.isfinite(f) else {}),
                   **({GUST_AMPLITUDE: math.degrees(a)} if math.isfinite(a) else {})}
        elif type_name == "store_rig_msgs/msg/RunConditions":
            self.airspeed = float(cast(Any, decode_run_conditions(data)).airspeed)
            return False
        elif type_name == "store_rig_msgs/msg/AirspeedCommand":
            r = CdrReader(data)
            r.header()
            new = {AIRSPEED_TARGET: r.f64(), AIRSPEED_RATE: max(r.f64(), 0.0)}
        else:
            return False
        changed = any(self.values.get(k) != v for k, v in new.items())
        self.values.update(new)
        return changed


# -- the server ----------------------------------------------------------------------------
class LiveServer:
    """A Foxglove WebSocket server (own SDK context, so several can live in one process).

    ``steering``: a :class:`Steering` whose values are the server's parameters (capability
    Parameters); None for a replay.  ``topics``: (topic, type, ros2msg schema text) of the
    forwarded channels, advertised from the start.  ``host``/``port``: where it listens (port 0: any free
    port, see :attr:`port`).  Raises :class:`store_rig.errors.UserError` when it cannot listen."""

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, name: str = "store_rig",
                 steering: Steering | None = None, backlog: int = DEFAULT_BACKLOG,
                 on_status: Callable[[str], None] | None = None, topics: Iterable[tuple[str, str, str]] = ()):
        self.ctx = foxglove.Context()
        self.steering = steering
        self._latest: dict[str, tuple[bytes, int]] = {}     # LATCHED topic -> its latest (payload, log time)
        self._latch_lock = threading.Lock()
        self.subscribers = 0                  # subscriptions made by clients so far
        self.channels: dict[str, foxglove.Channel] = {}
        # every channel known before the server starts is in the advertisement a client gets
        # on connecting (one made while a client connects could miss both that and a later one)
        response = foxglove.Schema(name=RESPONSE_TYPE, encoding="ros2msg", data=RESPONSE_SCHEMA.encode())
        self.derived_channels = {RESPONSE: foxglove.Channel(RESPONSE, schema=response, message_encoding="cdr",
                                                            context=self.ctx),
                                 **{t: foxglove.Channel(t, schema=s, context=self.ctx) for t, s in SCHEMAS.items()}}
        self._derived_logs = {t: _raw_log(ch) for t, ch in self.derived_channels.items()}
        for topic, type_name, schema_text in topics:
            self.advertise(topic, type_name, schema_text)
        caps = [Capability.Time] + ([Capability.Parameters] if steering is not None else [])
        try:
            self.server = foxglove.start_server(name=name, host=host, port=int(port), capabilities=caps,
                                                server_listener=_Listener(self, on_status), context=self.ctx,
                                                message_backlog_size=int(backlog))
        except Exception as exc:      # the SDK raises its own error type for a busy or bad address
            raise UserError(f"live view: cannot listen on {host}:{port}: {exc}") from None
        self.host = host

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def wanted(self, topic: str) -> bool:
        """Whether a client subscribes to the derived channel ``topic``."""
        return self.derived_channels[topic].has_sinks()

    def has_sinks(self, topic: str) -> bool:
        """Whether a client subscribes to the forwarded topic ``topic``."""
        ch = self.channels.get(topic)
        return ch is not None and ch.has_sinks()

    def advertise(self, topic: str, type_name: str, schema_text: str) -> foxglove.Channel:
        """The channel of ``topic`` (made on first use; advertised to clients from then on)."""
        ch = self.channels.get(topic)
        if ch is None:
            schema = foxglove.Schema(name=type_name, encoding="ros2msg", data=schema_text.encode("utf-8"))
            ch = self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                         context=self.ctx)
        return ch

    def forward(self, topic: str, type_name: str, schema_text: str, data: bytes, log_time: int) -> None:
        """Log one ROS message (CDR bytes, unchanged) on ``topic`` with its ros2msg schema."""
        self.logger(topic, type_name, schema_text)(bytes(data), int(log_time))

    def logger(self, topic: str, type_name: str, schema_text: str) -> Callable[[bytes, int], None]:
        """``log(CDR bytes, log time ns)`` of ``topic``'s channel, for one call per message
        (a LATCHED topic's latest message is kept for the clients that subscribe later)."""
        log = _raw_log(self.advertise(topic, type_name, schema_text))
        if topic not in LATCHED:
            return log

        def latched(data: bytes, log_time: int) -> None:
            with self._latch_lock:
                self._latest[topic] = (data, log_time)
                log(data, log_time)
        return latched

    def send_latest(self, client_id: int, topic: str) -> None:
        """To one client that just subscribed to ``topic``: its latest message, if LATCHED
        (under the lock the logger takes, so the client ends with the latest either way)."""
        with self._latch_lock:
            latest = self._latest.get(topic)
            if latest is not None:
                self.channels[topic].log(latest[0], log_time=latest[1], sink_id=client_id)

    def emit(self, rows: Iterable[tuple[str, int, bytes]]) -> None:
        """Log derived rows ``[(channel, log time ns, payload bytes)]``."""
        logs = self._derived_logs
        for topic, ns, payload in rows:
            logs[topic](payload, ns)

    def time(self, ns: int) -> None:
        """The run's time (ns) for the clients' clock."""
        self.server.broadcast_time(int(ns))

    def publish_parameters(self) -> None:
        if self.steering is not None:
            self.server.publish_parameter_values(self._parameters())

    def _parameters(self, only: set[str] | None = None) -> list[Parameter]:
        assert self.steering is not None        # its callers check
        return [Parameter(n, value=v) for n, v in self.steering.values.items() if not only or n in only]

    def stop(self) -> None:
        self.server.stop()


def _raw_log(channel: foxglove.Channel) -> Callable[[bytes, int], None]:
    """``log(bytes, log time ns)`` of a foxglove Channel: its native channel's log when the SDK
    has one (what ``Channel.log`` calls after its type checks; bytes need none), else that."""
    base = getattr(channel, "base", None)
    if base is not None and callable(getattr(base, "log", None)):
        return base.log
    return lambda data, log_time: channel.log(data, log_time=log_time)


class _Listener(ServerListener):
    """The SDK's callbacks (from its own thread): subscriptions counted, parameters get/set."""

    def __init__(self, live: LiveServer, on_status: Callable[[str], None] | None):
        self.live = live
        self.on_status = on_status or (lambda text: None)

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.live.subscribers += 1
        self.live.send_latest(client.id, channel.topic)

    def on_get_parameters(self, client: Client, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        if self.live.steering is None:
            return []
        return self.live._parameters(set(param_names))

    def on_set_parameters(self, client: Client, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        st = self.live.steering
        if st is None:
            return []
        changes = {p.name: p.get_value() for p in parameters}
        errors = st.set(changes)
        for e in errors:
            self.on_status(f"parameter refused: {e}")
            self.live.server.publish_status(f"parameter refused: {e}", StatusLevel.Warning)
        if not errors and changes.get(BACK_OFF):
            self.on_status(f"back-off: airspeed to {st.backoff[0]:g} m/s at {st.backoff[1]:g} m/s^2")
        return self.live._parameters()

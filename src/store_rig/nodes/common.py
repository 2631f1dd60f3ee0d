"""Plumbing shared by the store_rig nodes: configuration, parameters, diagnostics, spin loop,
block <-> message conversion.

Every node reads the run file named by its parameter ``run_config`` (a path, or the name of
a run file installed in ``share/store_rig/config/runs``; plus ``overrides``, a YAML mapping
merged over it, as :func:`store_rig.model.config.load_run` takes it).  The run's scalar settings
are ROS parameters too (:func:`declare_run_parameters`: ``run.duration``, ``run.mode``,
``gust.frequency``, ``sensors.rvdt_pitch.noise_std``, ..., with the schema's description and
range), declared with the run file's values, so a ``--params-file`` (``/**: ros__parameters:``)
or ``-p run.duration:=5.0`` sets them over the file.  The node builds the core stages with
:func:`store_rig.model.pipeline.build_rig` and keeps the one stage it runs, so the numbers it
publishes are those of :func:`store_rig.model.pipeline.simulate_run`.  Settings the stages are
built from are read-only; set-points that may change during a run (gust, airspeed) are
declared writable by the node that owns them.

Time: sample k of a run is stamped ``base + k / sample_rate`` (integer nanoseconds); the base
is 0 in the sim-time mode (the run's own clock, published on /clock by the gust generator)
and the wall-clock time of the first block in the real-time mode.  Only the gust generator
chooses the base; the other nodes copy the stamp of the block they process.
"""
from __future__ import annotations

import copy
import math
import os
import re
import signal
import struct
import sys
import threading
import time
from typing import TYPE_CHECKING, Any, Callable, Collection, Iterable, Sequence

import numpy as np
import rclpy
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from store_rig_msgs.msg import GustState, PlantState, SensorSamples

from ..model.config import ConfigError, Field, load_run, walk_schema
from ..model.pipeline import build_rig
from ..model.plant import OUTPUT_FIELDS
from ..model.run_files import resolve_run_file
from ..ros import topics
from ..ros.clock import follow_run_mode
from ..ros.host import process_setup
from ..util import yamlio
from ..util.cdr import CdrWriter

if TYPE_CHECKING:
    from types import FrameType

    import numpy.typing as npt
    from numpy.typing import NDArray
    from rclpy.context import Context
    from rclpy.executors import Executor

    from ..model.pipeline import Rig
    from ..ros.crosstalk import InputGuard

EXIT_OK = 0
EXIT_FAILED = 1      # the run broke (lost block in lockstep, internal error)
EXIT_CONFIG = 2      # the configuration was refused; nothing ran

#: PlantState array fields, in message order (plant outputs plus the gust input)
STATE_FIELDS = OUTPUT_FIELDS + ("alpha_g",)


# -- configuration -------------------------------------------------------------------------
def yaml_mapping(text: str, key: str) -> dict:
    """A string parameter holding YAML text of a mapping; errors name the parameter ``key``."""
    if not text or not text.strip():
        return {}
    try:
        data = yamlio.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(key, f"not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(key, f"must be a mapping, got {data!r}")
    return data


def parse_overrides(text: str) -> dict:
    """The ``overrides`` parameter: YAML text of a mapping laid out like a run file."""
    return yaml_mapping(text, "overrides")


def load_rig(path: str, overrides: dict | None = None) -> tuple[dict, Rig]:
    """Validated configuration and built stages: ``(cfg, rig)`` of the run file ``path`` (a
    path or an installed run's name, :func:`store_rig.model.run_files.resolve_run_file`).

    Raises :class:`ConfigError` naming the offending key: schema errors, an unstable time
    step (``run.sample_rate``), a sensor filter above Nyquist.  Nothing is started here,
    so the runner calls this before it launches any process.
    """
    cfg = load_run(resolve_run_file(path), overrides)
    return cfg, build_stages(cfg, path)


def build_stages(cfg: dict, path: str = "") -> Rig:
    """:func:`store_rig.model.pipeline.build_rig` of a validated ``cfg``; a stage's refusal as a
    :class:`ConfigError` naming the key."""
    try:
        rig = build_rig(cfg, check=True)
    except ConfigError:
        raise
    except ValueError as exc:      # raised by a stage constructor; its text names the key
        msg = str(exc)
        key = msg.split(" ", 1)[0] if msg.startswith(("sensors.", "gust.", "run.", "rig.")) else "configuration"
        raise ConfigError(key, msg.split(" ", 1)[1] if key != "configuration" else msg, path or None) from None
    return rig


def stream_qos(deterministic: bool) -> QoSProfile:
    """QoS of the block streams (and /clock) as the nodes offer and read them.

    Real time: :func:`store_rig.ros.topics.stream_qos` (sensor-data profile).  Lockstep:
    reliable, keep-last ``LOCKSTEP_DEPTH`` as there, but TRANSIENT_LOCAL: a reader whose
    endpoint is discovered only after the first blocks went out (endpoint discovery can lag
    the lockstep acknowledgement that lets the master start) still receives them from the
    writer's history instead of stalling the run.  Volatile readers stay compatible.
    """
    if not deterministic:
        return topics.stream_qos(False)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topics.LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def reader_qos(deterministic: bool) -> QoSProfile:
    """QoS for reading a block stream: :func:`stream_qos`, except that in real time the
    (best-effort) reader keeps 100 blocks, not the sensor-data profile's 5, so the burst of
    blocks the master sends to catch up after a stall is not overwritten before it is taken."""
    if deterministic:
        return stream_qos(True)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


#: Reading RunConditions.  The plant offers them latched (topics.LATCHED: transient local,
#: depth 1, so a late joiner such as ``ros2 topic echo`` gets the conditions in force, not a
#: history); a reader keeps up to 100, so changes that arrive together are all taken in order.
#: Every participant of a run is matched before its first block (the lockstep gate), so the
#: recorder and the live nodes receive every change as it is published.
CONDITIONS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: Reading /lockstep/ack: topics.LATCHED has depth 1, and on a keyless topic a reader's
#: keep-last history is shared by all writers, so when two participants acknowledge at
#: nearly the same time the earlier ack is overwritten before it is taken and the master
#: waits for the periodic re-send (0.5 s).  A deep reader queue keeps every ack.
ACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=topics.LOCKSTEP_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def n_blocks(cfg: dict, n_samples: int) -> int:
    bs = cfg["run"]["block_size"]
    return (n_samples + bs - 1) // bs


# -- parameters ----------------------------------------------------------------------------
_INT64 = 2 ** 63 - 1


def describe(description: str, *, low: float | None = None, high: float | None = None, step: float | None = None,
             read_only: bool = False,
             integer: bool = False, additional: str = "") -> ParameterDescriptor:
    """ParameterDescriptor with an optional range (float or integer; one bound alone leaves the
    other open)."""
    d = ParameterDescriptor(description=description, read_only=read_only,
                            additional_constraints=additional)
    if low is not None or high is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=-_INT64 if low is None else int(low),
                                            to_value=_INT64 if high is None else int(high), step=int(step or 1))]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=-math.inf if low is None else float(low),
                                                         to_value=math.inf if high is None else float(high),
                                                         step=float(step or 0.0))]
    return d


def declare(node: Node, name: str, default: Any, description: str, **kw) -> Any:
    """Declare ``name`` with ``default`` and a descriptor; return its (possibly overridden) value.

    A value of the wrong type or out of range (from a params file or ``-p``) raises
    :class:`ConfigError` naming the parameter."""
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    try:
        return node.declare_parameter(name, default, describe(description, **kw)).value
    except InvalidParameterTypeException as exc:
        m = re.search(r" to '(.*)' of type '(\w+)'", str(exc))
        got = f"{m.group(1)} ({m.group(2).lower()})" if m else "another type"
        hint = " (a float needs a decimal point, e.g. 5.0)" if isinstance(default, float) and m and \
            m.group(2) == "INTEGER" else ""
        raise ConfigError(name, f"expected {type(default).__name__} like {default!r}, got {got}{hint}") from None
    except InvalidParameterValueException as exc:
        raise ConfigError(name, str(exc)) from None


def declare_string_array(node: Node, name: str, default: list, description: str, read_only: bool = True) -> list:
    d = describe(description, read_only=read_only)
    d.type = ParameterType.PARAMETER_STRING_ARRAY
    return list(node.declare_parameter(name, list(default), d).value)


#: sections of the run configuration whose scalar keys every node declares as parameters
RUN_PARAMETER_SECTIONS = ("run", "plant", "gust", "sensors")
#: the constraint text of a run parameter the stages are built from
FIXED_AT_START = "fixed at start (the run is built from it): give it in a params file or with -p"


def run_fields() -> list[tuple[str, Field]]:
    """``(dotted key, Field)`` of the run configuration's scalar settings that are parameters
    (lists such as ``run.airspeed_schedule`` stay in the run file or ``overrides``)."""
    out: list[tuple[str, Field]] = []

    def visit(key: str, f: Field) -> None:
        if key.split(".", 1)[0] in RUN_PARAMETER_SECTIONS and f.kind in (str, float, int, bool):
            out.append((key, f))

    walk_schema(visit)
    return out


def _get(tree: dict, key: str):
    for part in key.split("."):
        tree = tree[part]
    return tree


def _put(tree: dict, key: str, value: object) -> None:
    *parents, last = key.split(".")
    for part in parents:
        tree = tree.setdefault(part, {})
    tree[last] = value


def declare_run_parameters(node: Node, writable: Collection[str] = ()) -> dict:
    """Declare ``run_config``, ``overrides`` and the run's settings (:func:`run_fields`) on
    ``node``; return the validated configuration with the parameters' values applied.

    Each setting is declared with the value of the run file (after ``overrides``) as its
    default, so one that a params file or ``-p`` sets differently is merged over the file.
    All are read-only except the names in ``writable`` (set-points the node changes during the
    run; it installs their callbacks).  Raises :class:`ConfigError` naming the key."""
    path = declare(node, "run_config", "", "run file (YAML), or the name of an installed one, e.g. "
                   "identification_lift (share/store_rig/config/runs)", read_only=True)
    text = declare(node, "overrides", "", "YAML mapping merged over the run file, e.g. '{run: {airspeed_schedule: "
                   "[...]}}'; scalar settings are parameters of their own (run.duration, ...)", read_only=True)
    return run_settings(node, path, parse_overrides(text), writable)


def run_settings(node: Node, path: str, overrides: dict, writable: Collection[str] = ()) -> dict:
    """The part of :func:`declare_run_parameters` after ``run_config`` and ``overrides``: declare
    the run's settings with the values of the run file ``path`` (after ``overrides``), return
    the validated configuration with the parameters' values applied."""
    path = resolve_run_file(path)
    base = load_run(path, overrides)
    merged = copy.deepcopy(overrides)
    changed = False
    for key, f in run_fields():
        value = _get(base, key)
        extra = [c for c in ("> 0" if f.positive else "",
                             f"one of {', '.join(map(str, f.choices))}" if f.choices else "") if c]
        got = declare(node, key, value, f.doc or key, low=f.low, high=f.high, integer=f.kind is int,
                      read_only=key not in writable,
                      additional="; ".join(extra + ([] if key in writable else [FIXED_AT_START])))
        if got != value:
            _put(merged, key, got)
            changed = True
    return load_run(path, merged) if changed else base


class RigNode(Node):
    """A node of the suite: loads the run configuration (:func:`declare_run_parameters`) and
    builds the core stages.

    Attributes: ``cfg`` (validated tree), ``rig`` (:class:`store_rig.model.pipeline.Rig`),
    ``deterministic`` (sim-time lockstep mode), ``dt`` (s), ``fs`` (Hz), ``n_samples`` and
    ``n_blocks`` of the run, ``stream_qos`` (offer) and ``reader_qos`` (read) of the streams,
    ``run_id``.  ``finished`` / ``exit_code`` end :func:`spin`.  ``use_sim_time`` follows
    ``run.mode`` unless given (:func:`store_rig.ros.clock.follow_run_mode`).
    """

    #: the node runs correctly on rclpy's EventsExecutor (see :func:`make_executor`)
    EVENTS_EXECUTOR_OK = False
    #: run parameters (:func:`run_fields`) this node lets change during the run
    SETPOINTS: tuple = ()

    def destroy_node(self) -> None:
        """rclpy's teardown of the node; in a node process (:func:`run_node`) not forever: rclpy
        can block in it (a handle still "in use", ros2/rclpy#456), after the node's own final
        work is done, so the process then exits with its code after TEARDOWN_TIMEOUT_S."""
        done = threading.Event()
        if _own_process:
            code = int(getattr(self, "exit_code", 0) or 0)
            threading.Thread(target=_exit_unless, args=(done, self.get_name(), code), daemon=True).start()
        try:
            super().destroy_node()
        finally:
            done.set()

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_run_parameters(self, self.SETPOINTS)
        self.rig = build_stages(self.cfg, self.cfg["source"]["run_file"])
        run = self.cfg["run"]
        self.deterministic = run["mode"] == "sim_time"
        follow_run_mode(self, self.deterministic)
        self.run_id = declare(self, "run_id", "", "id of the run this node belongs to (store-rig launch sets it; "
                              "empty: the plant makes one, the others take the first heard)", read_only=True)
        self.dt = self.rig.dt
        self.fs = float(run["sample_rate"])
        self.block_size = int(run["block_size"])
        self.n_samples = self.rig.n_samples
        self.n_blocks = n_blocks(self.cfg, self.n_samples)
        self.stream_qos = stream_qos(self.deterministic)
        self.reader_qos = reader_qos(self.deterministic)
        self.finished = False
        self.exit_code = EXIT_OK

    def poll(self) -> float | None:
        """Work that is not a callback; returns seconds until it wants to be called again."""
        return None

    def fail(self, message: str) -> None:
        self.get_logger().error(message)
        self.exit_code = EXIT_FAILED
        self.finished = True


# -- time ----------------------------------------------------------------------------------
def sample_ns(k: int, fs: float) -> int:
    """Time of sample ``k`` after the run's start, integer ns (exact for integer ``fs``)."""
    if float(fs).is_integer():
        f = int(fs)
        return (2 * k * 10 ** 9 + f) // (2 * f)
    return int(round(k * 1e9 / fs))


def to_time(ns: int) -> Time:
    return Time(sec=int(ns // 10 ** 9), nanosec=int(ns % 10 ** 9))


def from_time(t: Time) -> int:
    return int(t.sec) * 10 ** 9 + int(t.nanosec)


# -- block <-> message ---------------------------------------------------------------------
# The stream messages are serialized here, not by the middleware: Fast CDR leaves the
# alignment padding of a buffer uninitialised, and its payload pool reuses buffers, so a
# block whose layout differs from the previous one (the short last block of a run) would
# carry stale bytes in its padding, differing from run to run.  This writer emits the same
# little-endian CDR (encapsulation CDR_LE, XCDR1 alignment: each primitive aligned to its
# size counted from the end of the 4-byte encapsulation header; string = uint32 length with
# the terminating NUL, then the bytes; sequence = uint32 count, then the elements) with zero
# padding, so equal values give equal bytes.  ``publisher.publish(bytes)`` sends it as is.
_PRIM = {"double": ("d", 8), "float": ("f", 4), "uint64": ("Q", 8), "int64": ("q", 8), "uint32": ("I", 4),
         "int32": ("i", 4), "uint16": ("H", 2), "int16": ("h", 2), "uint8": ("B", 1), "int8": ("b", 1),
         "octet": ("B", 1), "boolean": ("?", 1)}

def serialize(msg_type: Any, values: dict) -> bytes:
    """CDR bytes of a ``msg_type`` message with field ``values`` (every field given).

    Supported field types: std_msgs/Header (value: stamp in integer ns, or
    ``(stamp_ns, frame_id)``), string, primitives, sequence<double> (any array-like).
    """
    w = CdrWriter()
    for name, typ in msg_type.get_fields_and_field_types().items():
        v = values[name]
        if typ == "std_msgs/Header":
            ns, frame = (v, "") if isinstance(v, int) else v
            w.header(ns, frame)
        elif typ == "string":
            w.string(v)
        elif typ == "sequence<double>":
            w.f64_sequence(v)
        elif typ in _PRIM:
            w.prim(*_PRIM[typ], v)
        else:
            raise TypeError(f"{msg_type.__name__}.{name}: field type {typ} not supported")
    return w.data()


def deserialize(msg_type: Any, data: bytes) -> dict:
    """Field values of a CDR (little-endian) ``msg_type`` message: the inverse of
    :func:`serialize` for the same field types; sequences come back as float64 numpy
    arrays, the header as ``(stamp_ns, frame_id)``."""
    if data[:2] != b"\x00\x01":
        raise ValueError(f"{msg_type.__name__}: not little-endian CDR (encapsulation {bytes(data[:2]).hex()})")
    pos = 4
    out: dict[str, Any] = {}

    def align(a: int) -> int:
        return pos + (-(pos - 4)) % a

    def string() -> str:
        nonlocal pos
        pos = align(4)
        (n,) = struct.unpack_from("<I", data, pos)
        pos += 4
        text = bytes(data[pos:pos + n - 1]).decode("utf-8")
        pos += n
        return text

    for name, typ in msg_type.get_fields_and_field_types().items():
        if typ == "std_msgs/Header":
            pos = align(4)
            sec, nsec = struct.unpack_from("<iI", data, pos)
            pos += 8
            out[name] = (sec * 10 ** 9 + nsec, string())
        elif typ == "string":
            out[name] = string()
        elif typ == "sequence<double>":
            pos = align(4)
            (n,) = struct.unpack_from("<I", data, pos)
            pos += 4
            if n:
                pos = align(8)
            out[name] = np.frombuffer(data, dtype="<f8", count=n, offset=pos).astype(np.float64)
            pos += 8 * n
        elif typ in _PRIM:
            fmt, size = _PRIM[typ]
            pos = align(size)
            (out[name],) = struct.unpack_from("<" + fmt, data, pos)
            pos += size
        else:
            raise TypeError(f"{msg_type.__name__}.{name}: field type {typ} not supported")
    return out


def gust_cdr(g: dict, k0: int, dt: float, stamp_ns: int, airspeed: float | NDArray[np.float64]) -> bytes:
    """GustState for one block of :meth:`store_rig.model.gust.GustGenerator.block`.

    ``airspeed`` (m/s, per sample) gives the lateral velocity u_y = alpha_G u (seed 000 Eq. 5).
    """
    ag = np.asarray(g["alpha_g"], dtype=float)
    return serialize(GustState, {
        "header": int(stamp_ns), "first_sample": int(k0), "sample_period": float(dt), "alpha_g": ag,
        "alpha_g_dot": g["alpha_g_dot"], "v_lateral": ag * np.asarray(airspeed, dtype=float),
        "frequency_cmd": float(g["frequency_cmd"]), "amplitude_cmd": float(g["amplitude_cmd"])})


def state_cdr(st: dict, k0: int, dt: float, stamp_ns: int, theta0: float, h_bar: float, phi_bar: float) -> bytes:
    """PlantState from ``{field: array}`` of :func:`store_rig.model.pipeline.rows_to_dict`."""
    values = {name: st[name] for name in STATE_FIELDS}
    values.update(header=int(stamp_ns), first_sample=int(k0), sample_period=float(dt), theta0=float(theta0),
                  h_bar=float(h_bar), phi_bar=float(phi_bar))
    return serialize(PlantState, values)


def sensor_cdr(channel: str, unit: str, samples: npt.ArrayLike, k0: int, dt: float, stamp_ns: int, noise_std: float,
               quantization: float) -> bytes:
    return serialize(SensorSamples, {
        "header": int(stamp_ns), "first_sample": int(k0), "sample_period": float(dt), "channel": channel,
        "unit": unit, "samples": samples, "noise_std": float(noise_std), "quantization_step": float(quantization)})


# -- stream publisher that never speaks before its readers listen ---------------------------
class StreamPublisher:
    """Publisher of a block stream that holds messages until every subscriber the ROS graph
    knows of is matched, so a lockstep reader that has just joined loses nothing.
    After the first message is out it publishes straight through."""

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile | int):
        self.node = node
        self.pub = node.create_publisher(msg_type, topic, qos)
        self.held: list = []
        self.open = False
        self.count = 0

    def matched(self) -> bool:
        return self.pub.get_subscription_count() >= self.node.count_subscribers(self.pub.topic_name)

    def publish(self, msg: object) -> None:
        if not self.open:
            self.held.append(msg)
            self.flush()
            return
        self.pub.publish(msg)
        self.count += 1

    def flush(self) -> bool:
        """Send held messages if the readers are matched; True when nothing is held."""
        if self.held and (self.open or self.matched()):
            self.open = True
            for m in self.held:
                self.pub.publish(m)
                self.count += 1
            self.held.clear()
        return not self.held


# -- diagnostics ---------------------------------------------------------------------------
class Diagnostics:
    """DiagnosticArray on /diagnostics about once a second (steady clock, so also while a
    sim-time run stands still).  ``status()`` returns ``(level, message, {key: value})``;
    ``guard`` (:class:`store_rig.ros.crosstalk.InputGuard`) raises it to ERROR while another
    run's data reaches the node's inputs."""

    OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR

    def __init__(self, node: Node, status: Callable[[], tuple[Any, str, dict]], period: float = 1.0,
                 guard: InputGuard | None = None):
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.status = status
        self.guard = guard
        self.pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.RELIABLE)
        self.timer = node.create_timer(period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        level, message, values = self.status()
        if self.guard is not None:
            level, message = self.guard.status(level, message)
        st = DiagnosticStatus(level=level, name=self.node.get_fully_qualified_name(),
                              message=message, hardware_id="store_rig")
        st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.node.get_clock().now().to_msg()
        arr.status = [st]
        self.pub.publish(arr)


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


# -- spin loop -----------------------------------------------------------------------------
#: below this wait the loop sleeps instead of waiting in the executor (finer timing)
_SLEEP_BELOW = 0.002


def make_executor(deterministic: bool = True, context: Context | None = None) -> Executor:
    """The executor of a node process.

    Sim time (throughput): rclpy's EventsExecutor, which hands callbacks over without
    rebuilding a wait set each turn (about 0.8 ms of CPU per block for the three nodes,
    against 2 ms with the SingleThreadedExecutor).  Real time (timing): the
    SingleThreadedExecutor — the EventsExecutor's own thread competes for the GIL, which
    delayed the paced publish calls by milliseconds.  STORE_RIG_EXECUTOR=single or =events
    forces one.  Both are driven by :func:`spin`'s ``spin_once`` loop, which also makes
    SIGINT/SIGTERM work for either."""
    import os

    kw = {} if context is None else {"context": context}
    choice = os.environ.get("STORE_RIG_EXECUTOR") or ("events" if deterministic else "single")
    if choice == "events":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(**kw)
        except ImportError:
            pass
    return SingleThreadedExecutor(**kw)


def events_executor_ok(nodes: Iterable[Node]) -> bool:
    """Whether ``nodes`` may share an EventsExecutor: all in sim time and all declaring
    ``EVENTS_EXECUTOR_OK`` (checked with it: the suite's three stream nodes; a callback with
    message info, as the recorder's, is not supported by it)."""
    return all(getattr(n, "deterministic", False) and getattr(n, "EVENTS_EXECUTOR_OK", False) for n in nodes)


_stop_requested: list[str] = []


def _request_stop(signum: int, frame: FrameType | None) -> None:
    _stop_requested.append(signal.Signals(signum).name)


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM ask :func:`spin` to return (within one 0.1 s wait), so the nodes
    are destroyed and files closed.  (rclpy's own handlers, left out by :func:`run_node`,
    end the process on SIGTERM right after shutting the context down.)"""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _request_stop)


def poll_and_spin(executor: Executor, nodes: Sequence[Node]) -> bool:
    """One step of a composed run: poll the nodes (``poll()`` returns the seconds until a node
    next needs the CPU, or None), then spin the executor, or sleep when the wait is shorter than
    an executor wake-up (``_SLEEP_BELOW`` s).  True when a node has finished."""
    waits = [w for w in (n.poll() if hasattr(n, "poll") else None for n in nodes) if w is not None]
    if any(getattr(n, "finished", False) for n in nodes):
        return True
    wait = min(min(waits, default=0.1), 0.1)
    if wait <= 0:
        executor.spin_once(timeout_sec=0)
    elif wait < _SLEEP_BELOW:
        time.sleep(wait)
    else:
        executor.spin_once(timeout_sec=wait - _SLEEP_BELOW / 2)
    return False


def spin(nodes: Sequence[Node], executor: Executor | None = None) -> int:
    """Run ``nodes`` until Ctrl-C / SIGTERM or until one of them is ``finished``.

    ``while rclpy.ok(): executor.spin_once(timeout)`` with the timeout set by the nodes'
    :meth:`RigNode.poll` (a deadline-driven node is woken on time; callbacks run between).
    Returns the largest ``exit_code`` of the nodes.
    """
    own = executor is None
    executor = executor or make_executor(events_executor_ok(nodes))
    for n in nodes:
        executor.add_node(n)
    try:
        while rclpy.ok() and not _stop_requested:
            if any(getattr(n, "finished", False) for n in nodes) or poll_and_spin(executor, nodes):
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    for n in nodes:
        executor.remove_node(n)
    if own:         # now, not when collected after rclpy's shutdown (a traceback on stderr then)
        executor.shutdown()
    return max((getattr(n, "exit_code", 0) for n in nodes), default=0)


#: s: how long rclpy's teardown of the node may take in a node process before it exits anyway
#: (within the runner's STOP_TIMEOUT_S, so the run is not marked failed for it)
TEARDOWN_TIMEOUT_S = 5.0
_own_process = False        # run_nodes: this process runs nodes of the suite


def _exit_unless(done: threading.Event, name: str, code: int) -> None:
    if not done.wait(TEARDOWN_TIMEOUT_S):
        print(f"{name}: rclpy did not release the node within {TEARDOWN_TIMEOUT_S:g} s of its teardown "
              f"(its results were sent before); exiting with {code}", file=sys.stderr, flush=True)
        os._exit(code)


def run_node(cls: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """``main()`` of a node executable: :func:`run_nodes` with this one node."""
    return run_nodes([(name, cls)], args)


def run_nodes(nodes: Sequence[tuple[str, Callable[[], Node]]], args: list[str] | None = None) -> int:
    """Init (DDS on this host unless set), build each (name, class) of ``nodes`` in order
    (refusing a bad config, named by the node), spin them on one executor, destroy them in
    reverse order, shut down; the largest exit code."""
    global _own_process
    _own_process = True
    process_setup()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    install_stop_handlers()
    built: list[Node] = []
    try:
        for name, cls in nodes:
            try:
                built.append(cls())
            except ConfigError as exc:
                print(f"{name}: error: {exc}", file=sys.stderr)
                return EXIT_CONFIG
        return spin(built)
    finally:
        for node in reversed(built):
            node.destroy_node()
        rclpy.try_shutdown()


def percentile(values: Sequence[float] | np.ndarray, q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q)) if len(values) else math.nan

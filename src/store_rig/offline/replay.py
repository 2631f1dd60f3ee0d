"""Offline re-analysis of a recorded bag: the live identifier and LCO detector, no DDS.

:func:`analyze_bag` reads a bag (:class:`store_rig.bag.BagReader`), takes the run
configuration stored in it, and feeds the recorded sensor blocks in their recorded order to
the same :class:`~store_rig.ident.OnlineIdentifier` and :class:`store_rig.monitor.lco.LcoDetector`
the nodes run, with the run conditions applied at the samples their stamps name (exactly as
the ``online_identifier`` node does).  The results are compared with the messages the nodes
published live into the same bag (``/identification/*``, ``/lco/status``).

The messages are decoded from their CDR bytes by :mod:`store_rig.bag.decode` (numpy, no
ROS install needed); the results live in :mod:`.analysis`, the comparison with the live
messages in :mod:`.compare`.
"""
from __future__ import annotations

import heapq
import itertools
import math
import struct
import time
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import yaml

from ..bag.decode import SensorBlock, _sample_ns, _stamp_ns, decode_sensor_samples, reader_decode
from ..errors import UserError
from ..ident import IdentOptions, OnlineIdentifier
from ..ident.force_coefficients import CHANNELS, COEFFICIENT_FOR_DOF
from ..ident.live_tolerance import LiveTolerance
from ..model.airspeed import ConditionsAirspeed
from ..model.config import ConfigError, validate
from ..monitor.pairing import BlockPairer
from ..ros import names
from ..util import yamlio
from .analysis import NAMES, Analysis, _num
from .compare import (
    compare_identification,
    compare_lco,
    live_message_fields,
    live_tolerance_for,
    offline_message_fields,
)

if TYPE_CHECKING:
    import os
    from collections.abc import Callable, Iterable

    from ..bag.reader import BagMessage, BagReader
    from ..ident.streaming import CycleReport
    from ..monitor.flutter_margin import MarginMonitor
    from ..monitor.lco.detector import LcoDetector

#: s of log time a sensor block waits for RunConditions recorded after it but stamped before it
REORDER_S = 1.0
DOF_NAMES = {0: "plunge_only", 1: "pitch_only", 2: "coupled"}


# -- configuration ------------------------------------------------------------------------
def config_from_bag(reader: BagReader) -> dict:
    """The validated run configuration stored in the bag (``store_rig.run_config``)."""
    text = reader.run_config
    if not text:
        raise UserError(f"{reader.mcap_path}: the bag holds no run configuration (store_rig.run_config); "
                        "it was not recorded by the store_rig recorder with run_config set")
    try:
        raw = yamlio.safe_load(text)
    except yaml.YAMLError as exc:
        raise UserError(f"{reader.mcap_path}: stored run configuration is not valid YAML: {exc}") from None
    if not isinstance(raw, dict):
        raise UserError(f"{reader.mcap_path}: stored run configuration is not a mapping")
    raw.pop("source", None)
    try:
        return validate(raw, source=f"{reader.mcap_path} (stored run configuration)")
    except ConfigError as exc:
        raise UserError(str(exc)) from None


# -- the replay ---------------------------------------------------------------------------
@dataclass
class _Topics:
    """The run's topics in the bag (under its namespace) and the set the replay reads."""

    have: set
    sensor_prefix: str
    conditions: str
    lco_status: str
    ident: dict
    wanted: set = field(default_factory=set)

    @classmethod
    def of(cls, reader: BagReader, path: str | os.PathLike[str]) -> _Topics:
        bag = names.BagTopics.of(reader.topics, path)
        return cls(have={t for t, info in reader.topics.items() if info.count > 0},
                   sensor_prefix=bag.sensor_prefix, conditions=bag.name(names.CONDITIONS),
                   lco_status=bag.name(names.LCO_STATUS),
                   ident={"L": bag.name(names.IDENT_LIFT), "M": bag.name(names.IDENT_MOMENT)})


def _new_analysis(path: str | os.PathLike[str], reader: BagReader) -> Analysis:
    """The Analysis of ``path`` with its run configuration; a truncated bag is named in problems."""
    cfg = config_from_bag(reader)
    a = Analysis(str(path), cfg, COEFFICIENT_FOR_DOF.get(cfg["run"]["dof_mode"]))
    a.truncated = bool(reader.truncated)
    if a.truncated:
        where = "not indexed" if reader.truncated_at is None else f"truncated at byte {reader.truncated_at}"
        a.problems.append(f"bag {where} ({reader.problem}); the complete part was analysed")
    return a


def _identifier(a: Analysis, top: _Topics, options: IdentOptions | None) -> OnlineIdentifier | None:
    """The identifier of the run's coefficient, or None (and why, in ``a.problems``)."""
    cfg = a.cfg
    if a.coefficient is None:
        a.problems.append(f"no identification: DOF mode {cfg['run']['dof_mode']} (the lift needs plunge_only, "
                          "the moment pitch_only)")
        return None
    need = [top.sensor_prefix + c for c in CHANNELS[a.coefficient]]
    missing = [t for t in need if t not in top.have]
    if missing:
        a.problems.append(f"identification of the {NAMES[a.coefficient]} skipped: the bag has no messages on "
                          + ", ".join(missing))
        a.coefficient = None
        return None
    top.wanted.update(need)
    if top.ident[a.coefficient] in top.have:
        top.wanted.add(top.ident[a.coefficient])
    return OnlineIdentifier(cfg, a.coefficient, options)


def _lco_detector(a: Analysis, reader: BagReader, top: _Topics,
                  excitation: str | None) -> tuple[LcoDetector | None, str | None]:
    """The LCO detector as the lco_detector node sets it up (its channel: the one the live
    detector watched, else the configured one) and its excitation partner; (None, None) if
    the bag lacks the channel."""
    if top.lco_status in top.have:
        top.wanted.add(top.lco_status)
    try:
        from ..monitor.lco.detector import (
            LcoDetector,
            channel_for_config,
            excitation_for_config,
            thresholds_for_config,
        )
    except ImportError:
        a.problems.append("LCO detection skipped: store_rig.monitor.lco is not available")
        return None, None
    cfg, fs = a.cfg, float(a.cfg["run"]["sample_rate"])
    ch = channel_for_config(cfg)
    if top.lco_status in top.have:          # the channel the live detector watched
        for bm in reader.messages([top.lco_status]):
            m = reader_decode(reader, bm)
            if m is not None and m.channel:
                ch = m.channel
                break
    if top.sensor_prefix + ch not in top.have:
        a.problems.append(f"LCO detection skipped: the bag has no messages on {top.sensor_prefix + ch}")
        return None, None
    det = LcoDetector(1.0 / fs, channel=ch, **thresholds_for_config(cfg, ch))   # as the node does
    lco_excitation = excitation_for_config(cfg, ch, excitation)      # the partner, as the node takes it
    if lco_excitation is not None and top.sensor_prefix + lco_excitation not in top.have:
        lco_excitation = None
    if lco_excitation is not None:
        top.wanted.add(top.sensor_prefix + lco_excitation)
    a.lco_channel = ch
    top.wanted.add(top.sensor_prefix + ch)
    return det, lco_excitation


@dataclass
class _Margin:
    """The flutter-margin monitor, whether it reads the plunge RVDT, and whether the record is
    long enough to give it one usable step (else it is not fed)."""

    monitor: MarginMonitor
    plunge: bool
    useful: bool


def _margin_monitor(a: Analysis, reader: BagReader, top: _Topics) -> _Margin | None:
    """As the lco_detector node with its default parameters: the classified channel plus the
    plunge RVDT, airspeed only while the tunnel is steady."""
    try:
        from ..monitor.flutter_margin import FlutterMarginTracker, IdentSettings, MarginMonitor
    except ImportError:
        return None
    cfg, fs = a.cfg, float(a.cfg["run"]["sample_rate"])
    rho = float(cfg["rig"]["chosen"]["air_density"])
    margin = MarginMonitor(1.0 / fs, rho=rho, settle=30.0, min_duration=120.0, max_duration=600.0,
                           tracker=FlutterMarginTracker(rho=rho, settings=IdentSettings(f_band=(0.9, 3.0))))
    plunge = (cfg["sensors"]["rvdt_plunge"]["enabled"] and a.lco_channel != "rvdt_plunge"
              and top.sensor_prefix + "rvdt_plunge" in top.have)
    # a record shorter than one usable step (settle + min_duration) cannot give a
    # prediction: the monitor is then not fed, and its extra channel not read
    assert a.lco_channel is not None    # set by _lco_detector, which made the detector this monitors
    topic = top.sensor_prefix + a.lco_channel
    first = next(iter(reader.messages([topic])), None)
    try:
        per_block = decode_sensor_samples(first.data).samples.size if first is not None else 0
    except Exception:           # a damaged first block: judged by the block size configured
        per_block = int(cfg["run"]["block_size"])
    n_max = reader.topics[topic].count * per_block
    useful = n_max >= margin.settle_n + margin.min_n
    if plunge and useful:
        top.wanted.add(top.sensor_prefix + "rvdt_plunge")
    return _Margin(margin, plunge, useful)


class _Replay:
    """Feeds the recorded blocks, in recorded order, to the identifier, the LCO detector and
    the flutter-margin monitor, with the run conditions applied at the samples they name."""

    def __init__(self, a: Analysis, ident: OnlineIdentifier | None, det: LcoDetector | None,
                 lco_excitation: str | None, margin: _Margin | None) -> None:
        cfg = a.cfg
        self.a, self.ident, self.det, self.lco_excitation, self.margin = a, ident, det, lco_excitation, margin
        self.fs = float(cfg["run"]["sample_rate"])
        self.base_ns = 0 if cfg["run"]["mode"] == "sim_time" else None
        self.pending_cond: list = []
        self.live_ident: list[tuple] = []
        self.offline: list[tuple] = []
        self.airspeed = float(cfg["run"]["airspeed"])
        self.steady = not cfg["run"]["airspeed_schedule"]
        self.tunnel = ConditionsAirspeed(self.airspeed, self.fs)   # per-sample airspeed, as the lco_detector node
        self.k_last = 0
        # the LCO detector's reports do not depend on the block split: contiguous blocks are
        # joined into ~1 s batches (its per-call cost dominates otherwise), each sample with
        # the airspeed its block was given
        self.lco_buf: dict = {"k0": None, "parts": [], "exc": [], "u": [], "n": 0}
        # blocks of the classified channel and its excitation partner, paired by first sample
        # by the node's rule (store_rig.monitor.pairing)
        self.lco_need = {a.lco_channel} | ({lco_excitation} if lco_excitation else set())
        self.lco_pairs = BlockPairer(cast("set[str]", self.lco_need), cfg["run"]["mode"] == "sim_time")
        # the identifier's results do not depend on the block split either
        # (tests/test_ident_recovery): contiguous blocks of a channel are joined into ~0.5 s
        self.id_buf: dict = {}
        # flutter margin: blocks of the classified channel and the plunge RVDT, aligned by sample
        self.m_pending: dict = {}
        self.m_next = 0
        # RunConditions take effect by sample, not by where the recorder happened to write
        # them: a block waits until the log has moved REORDER_S past it, and the conditions
        # stamped at or before its first sample are applied first (messages of different
        # topics reach the recorder in either order; the results must not depend on it)
        self.held: deque = deque()
        self.cond_due: list = []          # heap of (sample, arrival number, msg): applied in sample order
        self.arrival = itertools.count()

    # -- run conditions
    def apply_cond(self, m: Any) -> None:
        assert self.base_ns is not None     # conditions are due only once the run start is known
        self.steady = float(m.airspeed_rate) == 0.0
        k = int(round((_stamp_ns(m) - self.base_ns) * self.fs / 1e9))
        ident_set = DOF_NAMES.get(int(m.dof_mode), "coupled")
        if self.ident is not None:
            self.ident.set_conditions(k, m.airspeed, m.theta0, m.air_density, ident_set, m.airspeed_rate)
        self.airspeed = float(m.airspeed)
        self.tunnel.update(m.airspeed, _stamp_ns(m), m.airspeed_target, m.airspeed_rate)

    def due(self, msg: Any) -> None:
        assert self.base_ns is not None     # called once the run start is known
        k = int(round((_stamp_ns(msg) - self.base_ns) * self.fs / 1e9))
        heapq.heappush(self.cond_due, (k, next(self.arrival), msg))

    # -- identification
    def take(self, reps: Iterable[CycleReport]) -> None:
        for rep in reps:
            self.a.reports.append(rep)
            stamp = (self.base_ns or 0) + _sample_ns(rep.k1, self.fs)
            for res in rep.methods.values():
                self.offline.append((stamp, offline_message_fields(rep, res)))

    def ident_flush(self, ch: str) -> None:
        b = self.id_buf.pop(ch, None)
        if b and b["parts"]:
            assert self.ident is not None   # blocks are buffered only for an identifier
            self.take(self.ident.feed(ch, b["k0"], np.concatenate(b["parts"]), b["noise"], b["q"]))

    def ident_feed(self, blk: SensorBlock) -> None:
        b = self.id_buf.get(blk.channel)
        if b is not None and (blk.first_sample != b["k0"] + b["n"] or blk.noise_std != b["noise"]
                              or blk.quantization != b["q"] or b["n"] >= int(self.fs / 2)):
            self.ident_flush(blk.channel)
            b = None
        if b is None:
            b = self.id_buf[blk.channel] = {"k0": blk.first_sample, "parts": [], "n": 0, "noise": blk.noise_std,
                                            "q": blk.quantization}
        b["parts"].append(blk.samples)
        b["n"] += blk.samples.size

    # -- LCO detection
    def lco_flush(self) -> None:
        buf = self.lco_buf
        if buf["parts"]:
            assert self.det is not None     # blocks are batched only for a detector
            x = np.concatenate(buf["parts"])
            e = np.concatenate(buf["exc"]) if self.lco_excitation else None
            try:
                self.a.lco_reports.extend(self.det.update(x, buf["k0"] / self.fs, np.concatenate(buf["u"]), e))
            except ValueError as exc:       # out-of-order block: the detector refuses it
                self.a.problems.append(str(exc))
        buf.update(k0=None, parts=[], exc=[], u=[], n=0)

    def lco_batch(self, k0: int, x: np.ndarray, e: np.ndarray | None) -> None:
        buf = self.lco_buf
        if buf["parts"] and (k0 != buf["k0"] + buf["n"] or buf["n"] >= int(self.fs)):
            self.lco_flush()
        if not buf["parts"]:
            buf["k0"] = k0
        buf["parts"].append(x)
        buf["exc"].append(e if e is not None and e.size == x.size else np.full(x.size, math.nan))
        buf["u"].append(np.broadcast_to(self.tunnel.block(k0, x.size, self.base_ns), x.shape))
        buf["n"] += x.size

    def lco_feed(self, blk: SensorBlock) -> None:
        ch, exc = self.a.lco_channel, self.lco_excitation
        for k0, got in self.lco_pairs.add(blk.first_sample, blk.channel, blk.samples):
            if ch in got:
                self.lco_batch(k0, got[ch], got.get(exc) if exc else None)

    # -- flutter margin
    def margin_feed(self, blk: SensorBlock) -> None:
        assert self.margin is not None      # fed only when there is a monitor
        plunge = self.margin.plunge
        need = {self.a.lco_channel} | ({"rvdt_plunge"} if plunge else set())
        if blk.channel not in need or blk.first_sample < self.m_next:
            return
        self.m_pending.setdefault(blk.first_sample, {})[blk.channel] = blk.samples
        for k0 in sorted(self.m_pending):
            got = self.m_pending[k0]
            if not need <= set(got):
                break
            del self.m_pending[k0]
            cols = [got[self.a.lco_channel]] + ([got["rvdt_plunge"]] if plunge else [])
            if len({c.size for c in cols}) == 1:
                self.margin.monitor.update(np.column_stack(cols), self.airspeed if self.steady else math.nan)
            self.m_next = k0 + cols[0].size

    # -- blocks in sample order
    def process(self, blk: SensorBlock) -> None:
        while self.cond_due and self.cond_due[0][0] <= blk.first_sample:
            self.apply_cond(heapq.heappop(self.cond_due)[2])
        if self.ident is not None and blk.channel in self.ident.channels:
            self.ident_feed(blk)
        if self.det is not None and blk.channel in self.lco_need:
            self.lco_feed(blk)
        if self.margin is not None and self.margin.useful:
            self.margin_feed(blk)

    def release(self, upto_ns: float) -> None:
        while self.held and self.held[0][0] <= upto_ns:
            self.process(self.held.popleft()[1])

    def sensor_block(self, bm: BagMessage) -> None:
        try:
            blk = decode_sensor_samples(bm.data)
        except (ValueError, struct.error, UnicodeDecodeError) as exc:
            self.a.problems.append(f"undecodable message on {bm.topic} at log time {bm.log_time} ns: {exc}")
            return
        if self.base_ns is None:
            self.base_ns = blk.stamp_ns - _sample_ns(blk.first_sample, self.fs)
            for m in self.pending_cond:
                self.due(m)
            self.pending_cond.clear()
        self.held.append((bm.log_time, blk))
        self.k_last = max(self.k_last, blk.first_sample + blk.samples.size)

    def sparse_message(self, reader: BagReader, bm: BagMessage, top: _Topics) -> None:
        msg = reader_decode(reader, bm)
        if msg is None:
            return
        if bm.topic == top.conditions:
            if self.base_ns is None:
                self.pending_cond.append(msg)
            else:
                self.due(msg)
        elif bm.topic in top.ident.values():
            self.live_ident.append((_stamp_ns(msg), live_message_fields(msg)))
        elif bm.topic == top.lco_status:
            self.a.live_lco.append(msg)

    def run(self, reader: BagReader, top: _Topics, progress: Callable[..., None] | None) -> None:
        """Every wanted message in log order, then what is still held or batched."""
        sensor_topics = {t for t in top.wanted if t.startswith(top.sensor_prefix)}
        for n_msgs, bm in enumerate(reader.messages(sorted(top.wanted)), start=1):
            if progress is not None and n_msgs % 200 == 0:
                progress(n_msgs)
            self.release(bm.log_time - int(REORDER_S * 1e9))
            if bm.topic in sensor_topics:
                self.sensor_block(bm)
            else:
                self.sparse_message(reader, bm, top)
        self.release(math.inf)
        while self.cond_due:                       # conditions after the last block (run end)
            self.apply_cond(heapq.heappop(self.cond_due)[2])
        if self.det is not None:
            self.lco_flush()
        if self.ident is not None:
            for ch in list(self.id_buf):
                self.ident_flush(ch)
            self.take(self.ident.finalize())


def _finish_identification(a: Analysis, ident: OnlineIdentifier, replay: _Replay, tolerance: LiveTolerance) -> None:
    a.summaries = ident.summaries
    a.ck = ident.ck_points
    a.events = ident.events
    if replay.live_ident:
        a.comparison = compare_identification(replay.live_ident, replay.offline, tolerance)


def _finish_lco(a: Analysis, base_ns: int | None, tolerance: LiveTolerance) -> None:
    """The live /lco/status against the offline reports, and the last flutter speed predicted live."""
    if a.live_lco:
        a.lco_comparison = compare_lco(a.live_lco, a.lco_reports, base_ns or 0, tolerance)
        fl = [m for m in a.live_lco if math.isfinite(m.flutter_speed_predicted)]
        if fl:
            m = fl[-1]
            a.flutter_live = {"value": m.flutter_speed_predicted, "stderr": _num(m.flutter_speed_stderr),
                              "source": "last finite prediction published live on /lco/status",
                              "t": _stamp_ns(m) / 1e9}
    if a.flutter_live is None:
        a.flutter_live = {"value": None, "stderr": None, "source": "no flutter-speed prediction in the bag"}


def _finish_margin(a: Analysis, margin: _Margin) -> None:
    monitor = margin.monitor
    p = monitor.prediction
    a.flutter_offline = {"value": _num(p.u_zw), "stderr": _num(p.u_zw_std), "p05": _num(p.u_zw_p05),
                         "p95": _num(p.u_zw_p95), "damping_extrapolation": _num(p.u_damping),
                         "damping_extrapolation_stderr": _num(p.u_damping_std), "steps": int(p.n_steps),
                         "rejected_steps": len(monitor.tracker.rejected),
                         "method": "Zimmerman-Weissenburger flutter margin over the sub-critical airspeed steps "
                                   "(store_rig.monitor.flutter_margin.MarginMonitor, lco_detector defaults)"}


def analyze_bag(path: str | os.PathLike[str], *, options: IdentOptions | None = None, lco: bool = True,
                tolerance: LiveTolerance | str = "auto", progress: Callable[..., None] | None = None,
                excitation: str | None = "gust_probe") -> Analysis:
    """Re-run identification (and LCO detection) over a bag; compare with its live results.

    ``tolerance`` of that comparison (:mod:`store_rig.ident.live_tolerance`); ``"auto"``:
    exact when the bag was recorded on a machine like this one
    (:func:`store_rig.bag.recording_host.same_machine`), cross-machine otherwise.

    ``excitation``: the sensor channel the detector takes as the measured excitation for
    its forced-response test (the ``lco_detector`` node's ``excitation_channel``; None: none).

    Raises :class:`UserError` when the bag cannot be read or holds no run configuration.
    Parts that cannot run (missing topics) are skipped and named in ``problems``.
    """
    from ..bag import BagReader

    t_cpu = time.process_time()
    reader = BagReader(path)
    a = _new_analysis(path, reader)
    top = _Topics.of(reader, path)
    ident = _identifier(a, top, options)
    det, lco_excitation = _lco_detector(a, reader, top, excitation) if lco else (None, None)
    margin = _margin_monitor(a, reader, top) if det is not None else None
    if top.conditions in top.have:
        top.wanted.add(top.conditions)
    elif ident is not None:
        a.problems.append(f"the bag has no {top.conditions}: the run file's airspeed and theta0 are used throughout")
    if ident is None and det is None:
        raise UserError(f"{path}: nothing to analyse: " + "; ".join(a.problems))
    if tolerance == "auto":
        tolerance = live_tolerance_for(reader.mcap_path)
    replay = _Replay(a, ident, det, lco_excitation, margin)
    replay.run(reader, top, progress)
    if ident is not None:
        _finish_identification(a, ident, replay, cast(LiveTolerance, tolerance))
    _finish_lco(a, replay.base_ns, cast(LiveTolerance, tolerance))
    if margin is not None:
        _finish_margin(a, margin)
    a.data_seconds = replay.k_last / replay.fs
    a.cpu_seconds = time.process_time() - t_cpu
    return a



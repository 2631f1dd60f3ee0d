"""Decoding of the suite's messages from their CDR bytes, without ROS: the sensor blocks
(numpy views, no copy), run conditions and the result messages in either layout
(:mod:`store_rig.bag.msg_layout`), and the stamp and sample-time arithmetic the nodes use.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .msg_layout import CYCLE_TYPES, legacy_layout

if TYPE_CHECKING:
    from collections.abc import Callable

    from .reader import BagMessage, BagReader


# -- CDR (little endian, XCDR1) ----------------------------------------------------------
class CdrReader:
    """Sequential reader of a CDR_LE payload (4-byte encapsulation header first)."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[1] not in (0x01, 0x03):
            raise ValueError("not a little-endian CDR payload")
        self.b = data
        self.o = 4

    def _align(self, n: int) -> None:
        self.o += (-(self.o - 4)) % n

    def _prim(self, fmt: str, n: int) -> Any:
        self._align(n)
        v = struct.unpack_from("<" + fmt, self.b, self.o)[0]
        self.o += n
        return v

    def u32(self) -> int:
        return self._prim("I", 4)

    def i32(self) -> int:
        return self._prim("i", 4)

    def u64(self) -> int:
        return self._prim("Q", 8)

    def f64(self) -> float:
        return self._prim("d", 8)

    def string(self) -> str:
        n = self.u32()
        s = self.b[self.o:self.o + max(n - 1, 0)].decode("utf-8")
        self.o += n
        return s

    def f64_seq(self) -> np.ndarray:
        n = self.u32()
        if n == 0:
            return np.zeros(0)
        self._align(8)
        a = np.frombuffer(self.b, dtype="<f8", count=n, offset=self.o)
        self.o += 8 * n
        return a

    def u8(self) -> int:
        v = self.b[self.o]
        self.o += 1
        return v

    def string_seq(self) -> list:
        return [self.string() for _ in range(self.u32())]

    def header(self) -> _Header:
        sec, nsec = self.i32(), self.u32()
        frame = self.string()
        return _Header(_Stamp(sec, nsec), frame)


@dataclass
class SensorBlock:
    stamp_ns: int
    first_sample: int
    sample_period: float
    channel: str
    unit: str
    samples: np.ndarray
    noise_std: float
    quantization: float


def decode_sensor_samples(data: bytes) -> SensorBlock:
    """store_rig_msgs/msg/SensorSamples from its CDR bytes."""
    if len(data) < 4 or data[1] not in (0x01, 0x03):
        raise ValueError("not a little-endian CDR payload")
    # fast path for the layout every stream message has: empty frame_id
    sec, nsec, flen = struct.unpack_from("<iII", data, 4)
    if flen == 1:
        k0, dt, clen = struct.unpack_from("<QdI", data, 20)
        o = 40
        channel = data[o:o + clen - 1].decode("utf-8")
        o += clen
        o += (-(o - 4)) % 4
        (ulen,) = struct.unpack_from("<I", data, o)
        unit = data[o + 4:o + 4 + ulen - 1].decode("utf-8")
        o += 4 + ulen
        o += (-(o - 4)) % 4
        (n,) = struct.unpack_from("<I", data, o)
        o += 4
        if n:
            o += (-(o - 4)) % 8
        samples = np.frombuffer(data, dtype="<f8", count=n, offset=o)
        o += 8 * n
        o += (-(o - 4)) % 8
        noise, q = struct.unpack_from("<dd", data, o)
        return SensorBlock(sec * 10 ** 9 + nsec, k0, dt, channel, unit, samples, noise, q)
    r = CdrReader(data)
    sec, nsec = r.i32(), r.u32()
    r.string()                                   # frame_id
    k0 = r.u64()
    dt = r.f64()
    channel = r.string()
    unit = r.string()
    samples = r.f64_seq()
    noise = r.f64()
    q = r.f64()
    return SensorBlock(sec * 10 ** 9 + nsec, k0, dt, channel, unit, samples, noise, q)


class _Stamp:
    __slots__ = ("sec", "nanosec")

    def __init__(self, sec: int, nanosec: int) -> None:
        self.sec, self.nanosec = sec, nanosec


class _Header:
    __slots__ = ("stamp", "frame_id")

    def __init__(self, stamp: _Stamp, frame_id: str) -> None:
        self.stamp, self.frame_id = stamp, frame_id


class _Msg:
    """Attribute bag for a decoded message."""

    def __init__(self, **kw: Any) -> None:
        self.__dict__.update(kw)


def decode_run_conditions(data: bytes) -> _Msg:
    """store_rig_msgs/msg/RunConditions from its CDR bytes."""
    r = CdrReader(data)
    h = r.header()
    return _Msg(header=h, airspeed=r.f64(), airspeed_target=r.f64(), airspeed_rate=r.f64(), theta0=r.f64(),
                air_density=r.f64(), dof_mode=r.u8(), aero_model=r.string(), configuration=r.string(),
                run_id=r.string() if r.o + (-(r.o - 4)) % 4 + 4 <= len(r.b) else "")   # absent in older bags


def _cycle(r: CdrReader, h: _Header, legacy: bool) -> int:
    """The ``cycle`` field, or in the layout before it existed (``legacy``) the counter the
    node wrote into ``header.frame_id`` as ``"cycle N"`` (then cleared, as the new layout has it)."""
    if not legacy:
        return r.i32()
    text = h.frame_id
    h.frame_id = ""
    try:
        return int(text.split()[-1]) if text.startswith("cycle ") else -1
    except ValueError:
        raise ValueError(f"frame_id {text!r} is not a cycle counter") from None


def decode_aero_coefficients(data: bytes, legacy: bool = False) -> _Msg:
    """store_rig_msgs/msg/AeroCoefficients from its CDR bytes (``legacy``: without the cycle field)."""
    r = CdrReader(data)
    h = r.header()
    m = _Msg(header=h, cycle=_cycle(r, h, legacy), coefficient=r.string(), method=r.string(), valid=bool(r.u8()),
             reason=r.string(), cycles=r.u32(), airspeed=r.f64(), theta0=r.f64(), frequency=r.f64(),
             names=r.string_seq(), values=r.f64_seq(), stderr=r.f64_seq(), scatter=r.f64_seq(),
             condition_number=r.f64(), snr=r.f64(), loop_alpha=r.f64_seq(), loop_measured=r.f64_seq(),
             loop_simulated=r.f64_seq())
    return m


def decode_lco_status(data: bytes, legacy: bool = False) -> _Msg:
    """store_rig_msgs/msg/LcoStatus from its CDR bytes (``legacy``: without the cycle field)."""
    r = CdrReader(data)
    h = r.header()
    return _Msg(header=h, cycle=_cycle(r, h, legacy), classification=r.u8(), label=r.string(), channel=r.string(),
                airspeed=r.f64(), amplitude_peak=r.f64(), amplitude_rms=r.f64(), frequencies=r.f64_seq(),
                growth_rate=r.f64(), onset_time=r.f64(), poincare_x=r.f64_seq(), poincare_y=r.f64_seq(),
                flutter_speed_predicted=r.f64(), flutter_speed_stderr=r.f64())


DECODERS: dict[str, Callable[..., _Msg]] = {"store_rig_msgs/msg/RunConditions": decode_run_conditions,
            "store_rig_msgs/msg/AeroCoefficients": decode_aero_coefficients,
            "store_rig_msgs/msg/LcoStatus": decode_lco_status}


def _stamp_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 10 ** 9 + int(msg.header.stamp.nanosec)


def _sample_ns(k: int, fs: float) -> int:
    """Time of sample k after the run start, integer ns (as the nodes stamp it)."""
    if float(fs).is_integer():
        f = int(fs)
        return (2 * k * 10 ** 9 + f) // (2 * f)
    return int(round(k * 1e9 / fs))


def reader_decode(reader: BagReader, bm: BagMessage) -> Any:
    """Decode one sparse-topic message (RunConditions, AeroCoefficients, LcoStatus) in the
    layout of the bag's schema; None if the type is unknown or the bytes do not parse."""
    dec = DECODERS.get(bm.type)
    if dec is None:
        return None
    try:
        if bm.type in CYCLE_TYPES:
            info = reader.topics.get(bm.topic)
            return dec(bm.data, legacy_layout(info.schema_text) if info is not None and info.schema_text else False)
        return dec(bm.data)
    except (ValueError, struct.error, UnicodeDecodeError, IndexError):
        return None

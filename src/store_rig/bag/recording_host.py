"""The machine a bag was recorded on, for comparing live and offline results exactly where
exactness holds.

Bit-identical floating point is a property of one machine, not of the code: numpy, the BLAS
and numba's compiled kernels choose their vector code paths by the CPU's instruction set,
threaded reductions depend on the number of cores, and another library version rounds
differently.  The recorder stores its host's :func:`fingerprint` as the Metadata record
``store_rig.recording_host`` (written first, so a truncated bag keeps it); ``store-rig
analyze`` compares the live results in a bag bit for bit when :func:`same_machine` says the
bag was recorded on a machine like this one, and with the cross-machine tolerance otherwise
(:mod:`store_rig.ident.live_tolerance`).  The fingerprint holds no host name or address: two
identical machines round identically.
"""
from __future__ import annotations

import hashlib
import os
import platform

RECORD = "store_rig.recording_host"
#: the live nodes ran on the recorder's host only if DDS discovery was confined to it
LOCAL_DISCOVERY = "LOCALHOST"


def _cpuinfo() -> tuple[str, str]:
    """(CPU model name, digest of its feature flags) from /proc/cpuinfo; platform's elsewhere."""
    model, flags = platform.processor() or platform.machine(), ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model in (platform.processor(), platform.machine()):
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = " ".join(sorted(value.split()))
    except OSError:
        pass
    return model, hashlib.sha256(flags.encode()).hexdigest()[:16]


def _version(module: str) -> str:
    try:
        return __import__(module).__version__
    except ImportError:
        return "absent"


def fingerprint() -> dict[str, str]:
    """What decides this machine's floating-point rounding of the analysis (all text)."""
    model, flags = _cpuinfo()
    return {
        "cpu": model, "cpu_flags_sha256": flags, "machine": platform.machine(),
        "cpus": str(os.cpu_count()), "python": platform.python_version(),
        "numpy": _version("numpy"), "scipy": _version("scipy"), "numba": _version("numba"),
        "discovery": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", ""),
    }


def same_machine(recorded: dict | None) -> tuple[bool, str]:
    """(whether results computed where ``recorded`` was taken round as they do here, why)."""
    if not recorded:
        return False, "the bag does not say which machine recorded it"
    if recorded.get("discovery") != LOCAL_DISCOVERY:
        return False, (f"DDS discovery was {recorded.get('discovery') or 'unset'}, not {LOCAL_DISCOVERY}: "
                       "the live nodes may have run on another host")
    here = fingerprint()
    differ = [k for k in here if k != "discovery" and recorded.get(k) != here[k]]
    if differ:
        return False, "recorded on another machine (" + ", ".join(
            f"{k} {recorded.get(k)!r} here {here[k]!r}" for k in differ) + ")"
    return True, f"recorded on a machine like this one ({here['cpu']}, {here['cpus']} CPUs)"


def read(mcap_path: str | os.PathLike[str]) -> dict | None:
    """The ``store_rig.recording_host`` record of an MCAP file (None if it has none or is
    unreadable); read from the start, before the first chunk, so a truncated file works."""
    from mcap.records import Chunk, Message, Metadata
    from mcap.stream_reader import StreamReader

    try:
        with open(mcap_path, "rb") as f:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Metadata) and rec.name == RECORD:
                    return dict(rec.metadata)
                if isinstance(rec, (Chunk, Message)):
                    return None
    except Exception:        # any damage: the machine is unknown, which is the safe answer
        return None
    return None

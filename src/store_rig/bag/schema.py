"""ROS 2 message definitions as MCAP ``ros2msg`` schema text.

A ROS 2 bag stores, for every topic type, the type's ``.msg`` text followed by the text of
every nested type it uses (each once, depth-first in order of first use), each preceded by a
separator line of 80 ``=`` and a line ``MSG: pkg/Name``.  This is the layout rosbag2 writes
and that the ``mcap_ros2`` decoder and ``rosbags`` parse.

The ``.msg`` files are found in ``<prefix>/share/<pkg>/msg/<Name>.msg`` for every prefix of
``AMENT_PREFIX_PATH`` (the project venv is one, the colcon install another), so this module
needs no rclpy.
"""
from __future__ import annotations

import os
import re
from functools import lru_cache
from pathlib import Path

from ..errors import UserError

SEPARATOR = "=" * 80

#: Built-in field types of the ROS 2 interface definition language (no nested definition).
PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
    # ROS 1 leftovers still accepted by parsers
    "time", "duration",
})

_ARRAY = re.compile(r"\[[^\]]*\]$")


class SchemaError(UserError):
    """A message type whose definition cannot be found or parsed."""


def split_type(type_name: str) -> tuple[str, str]:
    """``'pkg/msg/Name'`` or ``'pkg/Name'`` -> ``('pkg', 'Name')``."""
    parts = type_name.strip().split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return parts[0], parts[2]
    if len(parts) == 2:
        return parts[0], parts[1]
    raise SchemaError(f"message type {type_name!r}: expected 'pkg/msg/Name' or 'pkg/Name'")


def full_type(type_name: str) -> str:
    """Normalise to the ROS 2 form ``'pkg/msg/Name'`` used as topic type and schema name."""
    pkg, name = split_type(type_name)
    return f"{pkg}/msg/{name}"


def prefixes() -> list[Path]:
    """Install prefixes searched for ``share/<pkg>/msg``: AMENT_PREFIX_PATH, then the venv."""
    out: list[Path] = []
    for item in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if item:
            out.append(Path(item))
    venv = os.environ.get("VIRTUAL_ENV")
    if venv:
        out.append(Path(venv))
    import sys

    out.append(Path(sys.prefix))
    seen: set[Path] = set()
    return [p for p in out if not (p in seen or seen.add(p))]  # type: ignore[func-returns-value]


@lru_cache(maxsize=None)
def _msg_file(pkg: str, name: str, search: tuple[Path, ...]) -> Path:
    for prefix in search:
        path = prefix / "share" / pkg / "msg" / f"{name}.msg"
        if path.is_file():
            return path
    where = ", ".join(str(p / "share" / pkg / "msg") for p in search) or "(AMENT_PREFIX_PATH is empty)"
    raise SchemaError(f"message type {pkg}/msg/{name}: no {name}.msg in {where}")


def msg_text(type_name: str) -> str:
    """The ``.msg`` text of one type, exactly as installed."""
    pkg, name = split_type(type_name)
    return _msg_file(pkg, name, tuple(prefixes())).read_text(encoding="utf-8")


def _exists(pkg: str, name: str) -> bool:
    try:
        _msg_file(pkg, name, tuple(prefixes()))
        return True
    except SchemaError:
        return False


def field_types(text: str, pkg: str) -> list[str]:
    """Nested (non-primitive) field types of a ``.msg`` text, as ``'pkg/Name'``, in order.

    ``pkg`` is the package of the text, for unqualified names (``Point`` inside
    geometry_msgs).  ``Header`` alone means ``std_msgs/Header`` unless ``pkg`` has its own.
    Constants (``uint8 X = 1``) are primitive and so never listed.
    """
    out: list[str] = []
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        base = _ARRAY.sub("", line.split()[0]).split("<=")[0]
        if base in PRIMITIVES:
            continue
        if "/" in base:
            nested = "/".join(split_type(base))
        elif base == "Header" and not _exists(pkg, "Header"):
            nested = "std_msgs/Header"
        else:
            nested = f"{pkg}/{base}"
        if nested not in out:
            out.append(nested)
    return out


def msg_definition(type_name: str) -> str:
    """Complete ``ros2msg`` schema text of ``type_name`` (with every nested definition).

    Raises :class:`SchemaError` naming the type and the folders searched when a ``.msg``
    file is missing.
    """
    pkg, name = split_type(type_name)
    top = msg_text(type_name)
    seen = {f"{pkg}/{name}"}
    parts = [top.rstrip("\n")]

    def visit(text: str, text_pkg: str) -> None:
        for nested in field_types(text, text_pkg):
            if nested in seen:
                continue
            seen.add(nested)
            sub = msg_text(nested)
            parts.append(f"{SEPARATOR}\nMSG: {nested}\n{sub.rstrip(chr(10))}")
            visit(sub, nested.split("/")[0])

    visit(top, pkg)
    return "\n".join(parts) + "\n"


_STAMP_TYPES = {"std_msgs/Header", "Header", "std_msgs/msg/Header", "builtin_interfaces/Time",
                "builtin_interfaces/msg/Time"}


def starts_with_stamp(text: str) -> bool:
    """Whether the first field of a ``.msg`` text is a std_msgs/Header or a builtin Time.

    Then the CDR of such a message begins (after the 4-byte encapsulation header) with the
    stamp's int32 sec and uint32 nanosec: see :func:`cdr_stamp_ns`.
    """
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) >= 2 and "=" in line.split(None, 1)[1]:
            continue            # constant
        return parts[0] in _STAMP_TYPES
    return False


def cdr_stamp_ns(data: bytes) -> int:
    """Stamp (ns) of a CDR message whose first field is a Header or Time (see above)."""
    import struct

    endian = "<" if data[1] & 1 else ">"
    sec, nsec = struct.unpack_from(endian + "iI", data, 4)
    return sec * 1_000_000_000 + nsec


def nested_names(schema_text: str) -> list[str]:
    """Types named by the ``MSG:`` (``ros2msg``) or ``IDL:`` (``ros2idl``) lines of a schema
    text (for checks and ``info``)."""
    return [line[4:].strip() for line in schema_text.splitlines() if line.startswith(("MSG: ", "IDL: "))]

"""Which files make up a bag and what its ``metadata.yaml`` says, for every rosbag2 layout.

:func:`resolve` turns a path (bag folder, its ``metadata.yaml``, or one storage file) into a
:class:`Layout`: the storage (``mcap`` or ``sqlite3``), the storage files in recording order
(several for a split bag, ``ros2 bag record --max-bag-size/--max-bag-duration``) and the
topics listed in ``metadata.yaml``, normalised to one form whatever its version:

====  ==================================================================================
 v    what rosbag2 (``rosbag2_storage`` yaml.hpp) writes
====  ==================================================================================
1-2   version, storage_identifier, relative_file_paths (prefixed with the bag folder's
      name), duration, starting_time, message_count, topics_with_message_count
      (topic_metadata: name, type, serialization_format; message_count)
3     + compression_format, compression_mode (rosbag2_compression)
4     + topic offered_qos_profiles (YAML text, rmw enum integers); bare file names
5     + files (path, starting_time, duration, message_count per file)
6     + custom_data
7     + topic type_description_hash
8     + ros_distro
9     offered_qos_profiles as a YAML sequence with policy names (Jazzy)
====  ==================================================================================

Only ``storage_identifier`` and the file list are needed; every other key is optional here
(so a provisional or hand-made metadata.yaml still opens).  A folder without metadata.yaml
(a recorder killed before writing it) is read from its ``.mcap`` (or ``.db3``) files, ordered
by their ``_<index>`` suffix.  rosbag2 per-message compression (``compression_mode:
message``, zstd) is undone on reading; per-file compression (``compression_mode: file``,
``.mcap.zstd``) by :class:`store_rig.bag.reader.BagReader`, into a temporary copy.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path, PurePath

import yaml

from ..errors import UserError
from ..util import yamlio
from . import qos as qosmod

STORAGES = {"mcap": ".mcap", "sqlite3": ".db3"}
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"


class BagError(UserError):
    """Not a bag, unreadable file, or a bag whose content is inconsistent."""


@dataclass
class MetaTopic:
    """A topic as metadata.yaml lists it."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos: list = field(default_factory=list)   # :mod:`.qos` profile dicts
    type_hash: str = ""
    count: int = 0


@dataclass
class Layout:
    folder: Path | None               # bag folder (None for a bare storage file)
    storage: str                      # "mcap" or "sqlite3"
    files: list                       # storage files (Path), recording order
    metadata: dict | None = None      # the rosbag2_bagfile_information mapping
    topics: dict = field(default_factory=dict)   # name -> MetaTopic
    compression_mode: str = ""        # "", "message" or "file" (rosbag2_compression, zstd)

    @property
    def version(self) -> int | None:
        v = (self.metadata or {}).get("version")
        return v if isinstance(v, int) else None

    @property
    def ros_distro(self) -> str:
        return str((self.metadata or {}).get("ros_distro") or "")


def resolve(path: str | os.PathLike[str]) -> Layout:
    """The :class:`Layout` of the bag at ``path``; :class:`BagError` naming the path (and
    the metadata.yaml key) when it is missing, not a bag, or its metadata.yaml is unusable."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such file or folder")
    if p.is_file():
        if p.name == "metadata.yaml":
            return resolve(p.parent)
        return Layout(None, _storage_of_file(p), [p])
    meta_path = p / "metadata.yaml"
    if not meta_path.is_file():
        return _without_metadata(p)
    meta = _load_metadata(meta_path)
    storage = meta.get("storage_identifier")
    if storage not in STORAGES:
        raise BagError(f"{meta_path}: storage_identifier {storage!r} is not one of "
                       f"{', '.join(STORAGES)} (the storages read here)")
    mode = str(meta.get("compression_mode") or "").lower()
    fmt = str(meta.get("compression_format") or "")
    if mode not in ("", "none", "message", "file"):
        raise BagError(f"{meta_path}: compression_mode {mode!r}: expected none, message or file")
    if mode in ("message", "file") and fmt != "zstd":
        raise BagError(f"{meta_path}: compression_format {fmt!r} is not supported (only zstd)")
    files = _listed_files(p, meta_path, meta)
    return Layout(p, storage, files, meta, _topics(meta_path, meta), mode if mode in ("message", "file") else "")


def _storage_of_file(p: Path) -> str:
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise BagError(f"{p}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(SQLITE_MAGIC[:15]) or p.suffix == ".db3":
        return "sqlite3"
    return "mcap"      # checked (magic) when opened: "not an MCAP file"


def _index(p: Path) -> tuple:
    """Sort key of a split file: its trailing ``_<n>`` index, then its name."""
    m = re.search(r"_(\d+)$", p.stem)
    return (int(m.group(1)) if m else -1, p.name)


def _without_metadata(p: Path) -> Layout:
    mcaps = sorted(p.glob("*.mcap"), key=_index)
    dbs = sorted(p.glob("*.db3"), key=_index)
    if mcaps and dbs:
        raise BagError(f"{p}: both .mcap and .db3 files and no metadata.yaml to say which is the bag")
    if not mcaps and not dbs:
        raise BagError(f"{p}: not a bag (no metadata.yaml, no .mcap or .db3 file)")
    return Layout(p, "mcap" if mcaps else "sqlite3", mcaps or dbs)


def _load_metadata(meta_path: Path) -> dict:
    try:
        doc = yamlio.safe_load(meta_path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise BagError(f"{meta_path}: not valid YAML ({exc.__class__.__name__})") from None
    except UnicodeDecodeError:
        raise BagError(f"{meta_path}: not UTF-8 text") from None
    except OSError as exc:
        raise BagError(f"{meta_path}: cannot read ({exc.strerror or exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("rosbag2_bagfile_information"), dict):
        raise BagError(f"{meta_path}: no rosbag2_bagfile_information mapping")
    return doc["rosbag2_bagfile_information"]


def _listed_files(p: Path, meta_path: Path, meta: dict) -> list:
    listed = meta.get("relative_file_paths")
    if listed is None or listed == []:
        return _without_metadata(p).files
    if not isinstance(listed, list) or not all(isinstance(x, str) and x for x in listed):
        raise BagError(f"{meta_path}: relative_file_paths: expected a list of file names")
    # before version 4 the paths carry the bag folder's name: keep the file name only
    files = [p / PurePath(x).name for x in listed]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise BagError(f"{meta_path}: relative_file_paths names {', '.join(missing)}, "
                       f"missing from {p}")
    return files


def _topics(meta_path: Path, meta: dict) -> dict:
    out: dict = {}
    entries = meta.get("topics_with_message_count") or []
    if not isinstance(entries, list):
        raise BagError(f"{meta_path}: topics_with_message_count: expected a list")
    for i, entry in enumerate(entries):
        tm = entry.get("topic_metadata") if isinstance(entry, dict) else None
        if not isinstance(tm, dict) or not isinstance(tm.get("name"), str):
            raise BagError(f"{meta_path}: topics_with_message_count[{i}]: no topic_metadata name")
        try:
            offered = qosmod.load(tm.get("offered_qos_profiles"))
        except (ValueError, yaml.YAMLError) as exc:
            raise BagError(f"{meta_path}: topic {tm['name']}: offered_qos_profiles: "
                           f"{str(exc).splitlines()[0]}") from None
        count = entry.get("message_count", 0)
        out[tm["name"]] = MetaTopic(tm["name"], str(tm.get("type") or ""),
                                    str(tm.get("serialization_format") or "cdr"), offered,
                                    str(tm.get("type_description_hash") or ""),
                                    count if isinstance(count, int) else 0)
    return out

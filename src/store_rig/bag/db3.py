"""rosbag2 sqlite3 storage files (``.db3``), read-only, with the interface of
:class:`store_rig.bag.mcap_file.McapFile` (facts, topics, log-time ordered messages).

The tables rosbag2 writes (schema versions 1-4, Foxy ... Jazzy): ``topics`` (id, name, type,
serialization_format, [offered_qos_profiles], [type_description_hash]), ``messages`` (id,
topic_id, timestamp, data) with an index on timestamp, and from Iron ``schema``,
``metadata`` and ``message_definitions`` (topic_type, encoding, encoded_message_definition).
Message definitions come from ``message_definitions`` when the file has them, else from the
``.msg`` files installed here (:mod:`.schema`), else decoding names the type it cannot
decode.  sqlite3 keeps no checksum of the data; ``PRAGMA quick_check`` is the integrity test.
"""
from __future__ import annotations

import os
import sqlite3
from pathlib import Path
from typing import Callable, Iterator, Sequence

from mcap.records import Channel, Message, Schema

from . import qos as qosmod
from .layout import SQLITE_MAGIC, BagError
from .mcap_file import BagMessage, McapFile, ScanResult, TopicInfo


class Db3File:
    """One ``.db3`` file of a bag (see module docstring)."""

    storage = "sqlite3"
    indexed = True
    truncated_at = None
    problem = ""
    summary = None

    def __init__(self, path: str | os.PathLike[str], bag: str = "", meta_topics: dict | None = None,
                 decompress: bool = False):
        self.path = Path(path)
        self.bag = bag or str(path)
        self.decompress = decompress
        self.size = os.path.getsize(self.path)
        with open(self.path, "rb") as f:
            if f.read(16) != SQLITE_MAGIC:
                raise BagError(f"{self.path}: not an sqlite3 file (bad magic bytes)")
        try:
            self._db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True)
            tables = {r[0] for r in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        except sqlite3.Error as exc:
            raise BagError(f"{self.path}: unreadable sqlite3 file ({exc})") from None
        if not {"topics", "messages"} <= tables:
            raise BagError(f"{self.path}: not a rosbag2 sqlite3 file (no topics/messages table)")
        self._schemas, self._channels = self._read_topics(tables, meta_topics or {})
        self._decoders: dict = {}
        self._stats: tuple | None = None

    def _query(self, sql: str, args: Sequence[object] = (), columns: bool = False):
        """Rows of a query (and its column names, with ``columns``); BagError on failure."""
        try:
            cur = self._db.execute(sql, args)
            rows = cur.fetchall()
        except sqlite3.Error as exc:
            raise BagError(f"{self.path}: sqlite3 error ({exc})") from None
        return (rows, [d[0] for d in cur.description]) if columns else rows

    def _read_topics(self, tables: set, meta_topics: dict):
        rows, cols = self._query("SELECT * FROM topics ORDER BY id", columns=True)
        defs = {}
        if "message_definitions" in tables:
            defs = {t: (enc, text) for t, enc, text in self._query(
                "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")}
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for row in rows:
            t = dict(zip(cols, row))
            typ = str(t.get("type") or "")
            if typ not in {s.name for s in schemas.values()}:
                enc, text = defs.get(typ) or ("ros2msg", _installed(typ))
                sid = len(schemas) + 1
                schemas[sid] = Schema(id=sid, name=typ, encoding=enc or "ros2msg", data=(text or "").encode())
            sid = next(k for k, s in schemas.items() if s.name == typ)
            mt = meta_topics.get(t["name"])
            qos = t.get("offered_qos_profiles") or (qosmod.dump(mt.offered_qos) if mt else "")
            channels[int(t["id"])] = Channel(
                id=int(t["id"]), topic=t["name"], schema_id=sid,
                message_encoding=str(t.get("serialization_format") or "cdr"),
                metadata={"offered_qos_profiles": qos or "",
                          "topic_type_hash": str(t.get("type_description_hash") or "")})
        return schemas, channels

    # ----------------------------------------------------------------- facts
    def _per_topic(self) -> tuple:
        if self._stats is None:
            rows = self._query("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                               "GROUP BY topic_id")
            self._stats = ({r[0]: r[1] for r in rows}, {r[0]: r[2] for r in rows}, {r[0]: r[3] for r in rows})
        return self._stats

    @property
    def start(self) -> int | None:
        return min(self._per_topic()[1].values(), default=None)

    def schemas_channels(self) -> tuple[dict[int, Schema], dict[int, Channel]]:
        return self._schemas, self._channels

    def topic_infos(self) -> list[TopicInfo]:
        counts, first, last = self._per_topic()
        out = []
        for cid, ch in sorted(self._channels.items()):
            s = self._schemas[ch.schema_id]
            try:
                offered = qosmod.load(ch.metadata["offered_qos_profiles"])
            except Exception:
                offered = []
            out.append(TopicInfo(ch.topic, s.name, s.data.decode("utf-8", "replace"), s.encoding,
                                 ch.message_encoding, offered, ch.metadata["topic_type_hash"],
                                 counts.get(cid, 0), first.get(cid), last.get(cid)))
        return out

    def metadata_records(self) -> dict:
        return {}

    def scan(self, progress: Callable[[int], object] | None = None) -> ScanResult:
        """Counts and spans per topic, and sqlite's own integrity check."""
        counts, first, last = self._per_topic()
        res = ScanResult(file_size=self.size, header_profile="sqlite3", header_library="rosbag2_storage_default_plugins",
                         schemas=self._schemas, channels=self._channels, counts=dict(counts),
                         first=dict(first), last=dict(last), data_end=True, footer=True,
                         valid_end=self.size)
        check = [r[0] for r in self._query("PRAGMA quick_check")]
        if check != ["ok"]:
            res.problem = "sqlite3 quick_check: " + "; ".join(check[:3])
        if progress is not None:
            progress(self.size)
        return res

    # -------------------------------------------------------------- messages
    _decoder = McapFile._decoder
    _make = McapFile._make

    def messages(self, wanted: set | None, decode: bool, damage: list | None) -> Iterator[BagMessage]:
        """Messages in timestamp order (ties: insertion order); ``damage`` is unused (sqlite3
        reports a damaged page as an error)."""
        ids = sorted(cid for cid, ch in self._channels.items() if wanted is None or ch.topic in wanted)
        if not ids:
            return
        sql = (f"SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN "
               f"({', '.join('?' * len(ids))}) ORDER BY timestamp, id")
        try:
            cursor = self._db.execute(sql, ids)
            for cid, t, data in cursor:
                ch = self._channels[cid]
                yield self._make(self._schemas[ch.schema_id], ch,  # type: ignore[misc]  # McapFile's, borrowed
                                 Message(channel_id=cid, log_time=t, data=bytes(data),
                                         publish_time=t, sequence=0), decode)
        except sqlite3.Error as exc:
            raise BagError(f"{self.path}: sqlite3 error while reading messages ({exc})") from None


def _installed(type_name: str) -> str:
    """The installed definition of a type ('' if none here)."""
    from .schema import SchemaError, msg_definition

    try:
        return msg_definition(type_name) if type_name else ""
    except SchemaError:
        return ""

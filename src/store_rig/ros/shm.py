"""Fast DDS shared-memory files left in /dev/shm by processes that were killed.

Fast DDS (the RMW of the wheels) gives every participant a shared-memory segment
``fastrtps_<16 hex>`` and every listening port a segment ``fastrtps_port<N>`` with the
semaphore ``sem.fastrtps_port<N>_mutex``; beside each is a lock file (``..._el`` or
``..._sl``) that the owning process holds with ``flock`` while it lives.  A process that
exits normally removes its files; a SIGKILLed one cannot, and they stay (a SIGKILL of the
suite's six processes left 37 files, 2.7 MB).  The kernel releases a dead process's flock,
so a lock file nobody holds marks a zombie: that is the test Fast DDS's own ``fastdds shm
clean`` applies, and :func:`clean_stale` applies it too, limited to files of this user and
older than ``min_age`` (a participant that is just creating its files has not locked them
yet).  A live process's files are never touched: its lock cannot be taken.
"""
from __future__ import annotations

import fcntl
import os
import re
import time
from pathlib import Path

SHM_DIR = Path("/dev/shm")
_LOCK = re.compile(r"^(fastrtps_(?:[0-9a-z]{16}|port\d{1,5}))_(el|sl)$")


def _held(path: Path) -> bool:
    """Whether some process holds a flock on ``path`` (True also when it cannot be opened)."""
    try:
        with open(path, "ab") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return False          # closing the file releases the lock just taken
    except OSError:
        return True


def stale(shm_dir: Path = SHM_DIR, min_age: float = 5.0) -> list[Path]:
    """The files of zombie segments and ports in ``shm_dir`` (see the module docstring)."""
    out = []
    now = time.time()
    uid = os.getuid()
    try:
        names = sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return []
    for name in names:
        m = _LOCK.match(name)
        if not m:
            continue
        lock = shm_dir / name
        try:
            st = lock.stat()
        except FileNotFoundError:
            continue
        if st.st_uid != uid or now - st.st_mtime < min_age or _held(lock):
            continue
        base = m.group(1)
        files = [lock, shm_dir / base]
        if base.startswith("fastrtps_port"):
            files.append(shm_dir / f"sem.{base}_mutex")
        out += [f for f in files if f.exists()]
    return out


def clean_stale(shm_dir: Path = SHM_DIR, min_age: float = 5.0) -> tuple[int, int]:
    """Remove the zombie files :func:`stale` finds; returns (files, bytes) removed."""
    n = size = 0
    for f in stale(shm_dir, min_age):
        try:
            b = f.stat().st_size
            f.unlink()
        except FileNotFoundError:
            continue
        n, size = n + 1, size + b
    return n, size

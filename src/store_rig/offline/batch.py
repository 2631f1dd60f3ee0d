"""Many bags in one command (``diagnose`` and ``analyze`` campaigns).

:func:`expand` turns the positional arguments into bags: a bag folder or ``.mcap`` file as
it is, a folder of bags as the bags in it (one level, sorted), and a quoted glob pattern as
its matches.  :func:`run_all` runs one task per bag on a local process pool of ``jobs``
processes or on a running Dask cluster (``scheduler``, as ``store-rig sweep`` does); a task
that fails gives its one-line error instead of a result, and the other tasks still run.
"""
from __future__ import annotations

import glob
import os
from typing import Any, Callable

from ..errors import UserError


def _is_bag(path: str) -> bool:
    if os.path.isfile(path):
        return path.endswith((".mcap", ".db3", "metadata.yaml"))
    return os.path.isfile(os.path.join(path, "metadata.yaml")) or bool(glob.glob(os.path.join(path, "*.mcap")))


def expand(items: list[str]) -> list[str]:
    """Bags named by ``items`` (bags, folders of bags, glob patterns), in the order given."""
    out: list[str] = []
    for it in items:
        if any(ch in it for ch in "*?[") and not os.path.exists(it):
            hits = sorted(glob.glob(it))
            if not hits:
                raise UserError(f"{it}: no bag matches this pattern")
            out += hits
        elif os.path.isdir(it) and not _is_bag(it):
            inner = sorted(os.path.join(it, n) for n in os.listdir(it) if _is_bag(os.path.join(it, n)))
            if not inner:
                raise UserError(f"{it}: neither a bag nor a folder of bags")
            out += inner
        else:
            out.append(it)
    seen = set()
    return [b for b in out if not (b in seen or seen.add(b))]  # type: ignore[func-returns-value]


def one_line(exc: BaseException) -> str:
    """An error as the one line the command would print."""
    text = str(exc).strip().splitlines()
    msg = text[0] if text else type(exc).__name__
    if isinstance(exc, OSError) and exc.filename and exc.strerror:
        msg = f"{exc.filename}: {exc.strerror}"
    from ..model.config import ConfigError

    return msg if isinstance(exc, (UserError, ConfigError, OSError)) else f"{type(exc).__name__}: {msg}"


class Guarded:
    """``task(item)`` -> (result, None), or (None, its one-line error); picklable (process
    pools and Dask ship the task by reference)."""

    def __init__(self, task: Callable[[Any], Any]):
        self.task = task

    def __call__(self, item: Any) -> tuple[Any, str | None]:
        try:
            return self.task(item), None
        except Exception as exc:            # noqa: BLE001 - reported per bag, the others go on
            return None, one_line(exc)


def run_all(task: Callable[[Any], Any], items: list, jobs: int | None = None, scheduler: str | None = None,
            progress: bool = False, desc: str = "bags") -> list:
    """[(result, error)] of ``task`` (a module-level function) over ``items``, in order."""
    from tqdm import tqdm

    call = Guarded(task)
    out: list = [None] * len(items)
    with tqdm(total=len(items), desc=desc, disable=not progress) as bar:
        if scheduler:
            from distributed import as_completed

            from ..stability.sweep import _connect

            client = _connect(scheduler)
            try:
                futs = client.map(call, items, pure=False)
                index = {f.key: i for i, f in enumerate(futs)}
                for f in as_completed(futs):
                    out[index[f.key]] = client.gather(f)
                    bar.update(1)
            finally:
                client.close()
        elif jobs == 1 or len(items) == 1:
            for i, it in enumerate(items):
                out[i] = call(it)
                bar.update(1)
        else:
            from concurrent.futures import ProcessPoolExecutor, as_completed  # type: ignore[assignment]

            with ProcessPoolExecutor(max_workers=jobs) as ex:
                futs = {ex.submit(call, it): i for i, it in enumerate(items)}
                for f in as_completed(futs):
                    out[futs[f]] = f.result()
                    bar.update(1)
    return out


def check_jobs(jobs: int | None) -> None:
    if jobs is not None and jobs < 1:
        raise UserError(f"--jobs must be >= 1, got {jobs}")

"""Run files by path or by name: a bare name (``identification_lift``) is the run file
installed with the package, ``<share>/store_rig/config/runs/<name>.yaml`` (setup.py installs
``config/`` there with its layout, so a run file's relative ``rig:`` reference still holds).
"""
from __future__ import annotations

import os
from pathlib import Path

from .config import ConfigError

PACKAGE = "store_rig"


def installed_runs_dir() -> Path | None:
    """``share/store_rig/config/runs`` of the installed package, or None when the ament index
    (AMENT_PREFIX_PATH) does not know store_rig."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config" / "runs"
    except PackageNotFoundError:
        return None


def is_name(text: str) -> bool:
    """A bare run name, not a path: no folder separator and no .yaml/.yml suffix."""
    return bool(text) and os.sep not in text and "/" not in text and not text.endswith((".yaml", ".yml"))


def installed_run_names() -> list[str]:
    d = installed_runs_dir()
    return sorted(p.stem for p in d.glob("*.yaml")) if d is not None and d.is_dir() else []


def resolve_run_file(text: str, key: str = "run_config") -> str:
    """The run file that ``text`` names: an existing path as it is, a bare name as the
    installed run file.  Raises :class:`ConfigError` naming ``key`` when it names none."""
    if not text:
        raise ConfigError(key, "no run file given (a path, or the name of an installed run, e.g. "
                               "identification_lift)")
    if os.path.exists(text) or not is_name(text):
        return text
    d = installed_runs_dir()
    if d is None:
        raise ConfigError(key, f"{text!r} is neither a file nor an installed run: the store_rig package is not "
                               "on AMENT_PREFIX_PATH (source its install/setup.bash)")
    path = d / f"{text}.yaml"
    if not path.is_file():
        raise ConfigError(key, f"{text!r} is neither a file nor an installed run (installed in {d}: "
                               f"{', '.join(installed_run_names()) or 'none'})")
    return str(path)

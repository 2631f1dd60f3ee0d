"""Import a DAQ export (CSV) as a bag with the suite's sensor topics.

CSV layout: one header row, then one row per sample, comma separated.

========== ========= =========================================================
column     unit      meaning
========== ========= =========================================================
t          s         sample time, required, strictly increasing, uniform step
h          m         plunge displacement (RVDT); required for plunge/coupled
phi        rad       pitch angle (RVDT); required for pitch/coupled
alpha_g    rad       lateral gust angle (probe, calibrated); required
h_ddot     m/s^2     plunge acceleration (optional)
phi_ddot   rad/s^2   pitch acceleration (optional)
others     --        kept in the file, ignored
========== ========= =========================================================

A header name may declare its unit in brackets, ``phi[deg]``, ``h[mm]``, ``t[ms]``,
``h_ddot[g]`` (:data:`DECLARABLE`); the column is converted to SI on import.

Conditions -- airspeed (m/s), theta0 (deg), mode (plunge | pitch | coupled) -- come from the
command line and/or a YAML sidecar next to the file (``<file>.yaml`` or ``<file>.csv.yaml``,
same keys); a value given in both places must agree.  The rig file supplies the probe
calibration (Delta p = probe_gain q alpha_G) and the air density.

Checks, each failing with a message naming the file and the row or column: not UTF-8 text
(binary, gzip, latin-1), missing header or required column, a value that is not a number,
NaN, infinite or empty, a value beyond what the rig can produce (:data:`LIMITS`), time not
strictly increasing or not uniformly sampled, more than :data:`MAX_ROWS` rows; then the
rig's physics (:mod:`store_rig.offline.csv_units`): a unit mistake the magnitudes do not show
(pitch in degrees below 0.6, time in milliseconds) is refused with the unit it likely is.
"""
from __future__ import annotations

import csv
import math
import os
import re
from array import array
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterator

import numpy as np
import yaml

from ..model.config import finite_number
from ..util import yamlio
from .csv_format import CHANNEL_OF, DECLARABLE, KNOWN, LIMITS, MODES, REQUIRED, UNITS, CsvData, CsvError

if TYPE_CHECKING:
    from ..mismatch.recording import Recording


_DECLARED = re.compile(r"^([^\[\]]+)\[([^\[\]]+)\]$")
STEP_TOL = 1e-3          # relative jitter of the time step allowed
MAX_ROWS = 10 ** 7       # rows one import may hold (3.5 h at 800 Hz; 8 bytes per value and column)
GZIP_MAGIC = b"\x1f\x8b"


@dataclass
class Conditions:
    airspeed: float
    theta0_deg: float
    mode: str
    sources: dict = field(default_factory=dict)   # key -> "command line" / sidecar path

    @property
    def dof_mode(self) -> str:
        return MODES[self.mode]


def read_csv(path: str) -> CsvData:
    """Parse and check a CSV export (see the module docstring)."""
    if os.path.isdir(path):
        raise CsvError(f"{path} is a folder, not a CSV file")
    if not os.path.isfile(path):
        raise CsvError(f"{path}: no such file")
    with open(path, "rb") as fh:
        if fh.read(2) == GZIP_MAGIC:
            raise CsvError(f"{path} is gzip-compressed; decompress it first (gunzip)")
    line_no = 1
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header, units = _header(path, reader)
            idx = {h: i for i, h in enumerate(header) if h in KNOWN}
            ignored = [h for h in header if h and h not in KNOWN]
            data = {h: array("d") for h in idx}
            for line_no, row in enumerate(reader, start=2):
                _parse_row(path, line_no, row, len(header), idx, data)
    except UnicodeDecodeError:
        bad_line, byte = _first_non_utf8(path)
        raise CsvError(f"{path}: line {bad_line}: byte 0x{byte:02x} is not UTF-8 text (a binary file, or "
                       f"another encoding such as latin-1: save the export as UTF-8)") from None
    except csv.Error as exc:
        raise CsvError(f"{path}: line {line_no + 1}: not readable as CSV ({exc})") from None
    cols = {h: np.array(v, dtype=float) * DECLARABLE[h].get(units.get(h), 1.0) for h, v in data.items()}  # type: ignore[arg-type]
    t, dt = _check_time(path, cols["t"])
    _check_magnitudes(path, cols, units)
    return CsvData(path, cols, ignored, dt, len(t), float(t[0]), units)


def _first_non_utf8(path: str) -> tuple[int, int]:
    """Line number and value of the first byte of ``path`` that is not UTF-8 text."""
    with open(path, "rb") as fh:
        for line_no, line in enumerate(fh, start=1):
            try:
                line.decode("utf-8")
            except UnicodeDecodeError as exc:
                return line_no, line[exc.start]
    return 0, 0


def _header(path: str, reader: Iterator[list[str]]) -> tuple[list, dict]:
    """Column names of the header row and ``{column: unit}`` for the units it declares."""
    try:
        raw = next(reader)
    except StopIteration:
        raise CsvError(f"{path}: empty file (a header row is required)") from None
    raw = [h.strip() for h in raw]
    if not any(raw):
        raise CsvError(f"{path}: line 1: empty header row")
    if all(_is_number(h) for h in raw if h):
        raise CsvError(f"{path}: line 1 holds numbers, not column names: the header row is missing "
                       f"(expected names such as t, h, phi, alpha_g)")
    header, units = [], {}
    for h in raw:
        m = _DECLARED.match(h)
        name = m.group(1).strip() if m else h
        if m and name in KNOWN:
            unit = m.group(2).strip()
            if unit not in DECLARABLE[name]:
                raise CsvError(f"{path}: line 1: column '{h}': unit '{unit}' unknown for {name} "
                               f"(known: {', '.join(DECLARABLE[name])})")
            units[name] = unit
        header.append(name)
    dup = {h for h in header if header.count(h) > 1 and h}
    if dup:
        raise CsvError(f"{path}: line 1: column(s) {', '.join(sorted(dup))} appear more than once")
    if "t" not in header:
        raise CsvError(f"{path}: required column 't' (time, s) is missing; columns: {', '.join(header)}")
    return header, units


def _parse_row(path: str, line_no: int, row: list, width: int, idx: dict, data: dict) -> None:
    """Append one data row's known columns to ``data`` (blank rows are skipped)."""
    if not row or all(not c.strip() for c in row):
        return
    where = f"{path}: line {line_no} (row {line_no - 1})"
    if len(row) < width:
        raise CsvError(f"{where}: {len(row)} fields, header has {width}")
    if line_no - 1 > MAX_ROWS:
        raise CsvError(f"{where}: more than {MAX_ROWS} rows; split the export")
    for h, i in idx.items():
        txt = row[i].strip()
        if txt == "":
            raise CsvError(f"{where}: column '{h}' is empty")
        try:
            v = float(txt)
        except ValueError:
            raise CsvError(f"{where}: column '{h}': {txt[:40]!r} is not a number") from None
        if not math.isfinite(v):
            raise CsvError(f"{where}: column '{h}' is {txt[:40]} (NaN or infinite values are not accepted)")
        data[h].append(v)


def _check_time(path: str, t: np.ndarray) -> tuple[np.ndarray, float]:
    """At least 3 rows, t strictly increasing and uniformly sampled; returns (t, step s)."""
    n = len(t)
    if n < 3:
        raise CsvError(f"{path}: {n} data rows; at least 3 are needed")
    d = np.diff(t)
    bad = np.flatnonzero(~(d > 0))
    if bad.size:
        k = int(bad[0])
        raise CsvError(f"{path}: line {k + 3} (row {k + 2}): t = {t[k + 1]:.9g} s does not increase "
                       f"(previous row t = {t[k]:.9g} s); t must be strictly increasing")
    dt = float(np.median(d))
    jit = np.flatnonzero(np.abs(d / dt - 1) > STEP_TOL)
    if jit.size:
        k = int(jit[0])
        raise CsvError(f"{path}: line {k + 3} (row {k + 2}): time step {d[k]:.6g} s differs from the "
                       f"record's {dt:.6g} s; the record must be uniformly sampled")
    return t, dt


def _check_magnitudes(path: str, cols: dict, units: dict) -> None:
    """Every value within what the rig can produce (:data:`LIMITS`), naming the first row beyond."""
    for h, (lim, unit) in LIMITS.items():
        if h not in cols:
            continue
        beyond = np.flatnonzero(np.abs(cols[h]) > lim)
        if not beyond.size:
            continue
        k = int(beyond[0])
        big = float(np.max(np.abs(cols[h])))
        msg = (f"{path}: column '{h}': |value| up to {big:.4g} (first at line {k + 2}, row {k + 1}) is not "
               f"plausible in {UNITS[h]} (limit {lim:g})")
        if unit and h not in units:
            msg += f"; it looks like {unit}: declare it in the header as '{h}[{unit}]'"
        raise CsvError(msg)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def sidecar_path(path: str) -> str | None:
    root, _ = os.path.splitext(path)
    for p in (root + ".yaml", path + ".yaml"):
        if os.path.isfile(p):
            return p
    return None


def conditions(path: str, airspeed: float | None = None, theta0: float | None = None,
               mode: str | None = None) -> Conditions:
    """Merge command-line conditions with the sidecar's; disagreement is an error."""
    side: dict[str, Any] = {}
    sp = sidecar_path(path)
    if sp:
        try:
            with open(sp, encoding="utf-8") as fh:
                side = yamlio.safe_load(fh) or {}
        except yaml.YAMLError as exc:
            raise CsvError(f"{sp}: not valid YAML: {yamlio.error_line(exc)}") from None
        except UnicodeDecodeError:
            raise CsvError(f"{sp}: not UTF-8 text; the sidecar holds YAML (airspeed, theta0, mode)") from None
        if not isinstance(side, dict):
            raise CsvError(f"{sp}: top level must be a mapping of airspeed, theta0, mode")
        unknown = set(side) - {"airspeed", "theta0", "mode", "config"}
        if unknown:
            raise CsvError(f"{sp}: unknown key(s) {', '.join(sorted(map(str, unknown)))} (known: airspeed, theta0, mode, config)")
    out, src = {}, {}
    for key, cli in (("airspeed", airspeed), ("theta0", theta0), ("mode", mode)):
        sv = side.get(key)
        if sv is not None and key != "mode" and not finite_number(sv):
            raise CsvError(f"{sp}: {key} must be a finite number, got {sv!r}")
        if cli is not None and sv is not None:
            same = (str(cli) == str(sv)) if key == "mode" else math.isclose(float(cli), float(sv), rel_tol=1e-6, abs_tol=1e-9)
            if not same:
                raise CsvError(f"mismatched conditions: {key} is {cli} on the command line but {sv} in {sp}")
        v = cli if cli is not None else sv
        if v is None:
            raise CsvError(f"{path}: condition '{key}' not given (use --{key} or the sidecar {os.path.splitext(path)[0]}.yaml)")
        out[key] = v
        src[key] = "command line" if cli is not None else sp
    if not isinstance(out["mode"], str) or out["mode"] not in MODES:
        raise CsvError(f"mode {out['mode']!r}: expected one of {', '.join(MODES)}")
    try:
        u = float(out["airspeed"])
        th = float(out["theta0"])
    except (TypeError, ValueError, OverflowError):
        raise CsvError(f"airspeed and theta0 must be numbers, got {out['airspeed']!r}, {out['theta0']!r}") from None
    if not 0.0 < u <= 80.0:
        raise CsvError(f"airspeed {u:g} m/s: must be within (0, 80] m/s")
    if not -30.0 <= th <= 30.0:
        raise CsvError(f"theta0 {th:g} deg: must be within -30..30 deg")
    return Conditions(u, th, out["mode"], src)


def to_recording(data: CsvData, cond: Conditions, rig_cfg: dict) -> Recording:
    """The CSV as a :class:`~store_rig.mismatch.recording.Recording` (channels in SI, the
    gust as the probe's pressure difference Delta p = probe_gain q alpha_G)."""
    from ..mismatch.recording import Recording

    missing = [c for c in REQUIRED[cond.mode] if c not in data.columns]
    if missing:
        raise CsvError(f"{data.path}: mode {cond.mode} needs column(s) {', '.join(missing)} "
                       f"(present: {', '.join(sorted(data.columns))})")
    chosen = rig_cfg["chosen"] if "chosen" in rig_cfg else rig_cfg["rig"]["chosen"]
    rho, gain = float(chosen["air_density"]), float(chosen["probe_gain"])
    q = 0.5 * rho * cond.airspeed ** 2
    ch = {}
    for col, name in CHANNEL_OF.items():
        if col in data.columns:
            ch[name] = data.columns[col]
    ch["gust_probe"] = gain * q * data.columns["alpha_g"]
    cond_d = {"airspeed": cond.airspeed, "theta0": math.radians(cond.theta0_deg), "dof_mode": cond.dof_mode,
              "air_density": rho}
    return Recording(data.dt, ch, cond_d, {}, source=data.path, t0=data.t0)


def import_csv(path: str, out: str, rig_file: str, airspeed: float | None = None, theta0: float | None = None,
               mode: str | None = None,
               overwrite: bool = False) -> dict:
    """Read, check and write ``path`` as a bag at ``out``; returns a short account."""
    from ..mismatch.bagio import write_recording
    from ..model.config import load_config
    from . import csv_units

    cond = conditions(path, airspeed, theta0, mode)
    data = read_csv(path)
    cfg = load_config(rig_file, {"run": {"airspeed": cond.airspeed, "theta0_deg": cond.theta0_deg,
                                         "dof_mode": cond.dof_mode}})
    rec = to_recording(data, cond, cfg["rig"])
    csv_units.check(data, cfg, CHANNEL_OF)
    write_recording(out, rec, run_name=os.path.basename(path), overwrite=overwrite)
    return {"rows": data.n, "dt": data.dt, "channels": sorted(rec.channels), "ignored": data.ignored,
            "conditions": {"airspeed": cond.airspeed, "theta0_deg": cond.theta0_deg, "mode": cond.mode},
            "sources": cond.sources, "bag": out}

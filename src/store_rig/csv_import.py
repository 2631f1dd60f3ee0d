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

Conditions -- airspeed (m/s), theta0 (deg), mode (plunge | pitch | coupled) -- come from the
command line and/or a YAML sidecar next to the file (``<file>.yaml`` or ``<file>.csv.yaml``,
same keys); a value given in both places must agree.  The rig file supplies the probe
calibration (Delta p = probe_gain q alpha_G) and the air density.

Checks, each failing with a message naming the row or column: missing header or required
column, a value that is not a number, NaN or empty, time not strictly increasing or not
uniformly sampled, and unit mistakes visible in the magnitudes (phi or alpha_g in degrees,
h in millimetres).
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field

import numpy as np
import yaml

from .errors import UserError
from . import yamlio

MODES = {"plunge": "plunge_only", "pitch": "pitch_only", "coupled": "coupled"}
REQUIRED = {"plunge": ("h", "alpha_g"), "pitch": ("phi", "alpha_g"), "coupled": ("h", "phi", "alpha_g")}
KNOWN = ("t", "h", "phi", "alpha_g", "h_ddot", "phi_ddot")
CHANNEL_OF = {"h": "rvdt_plunge", "phi": "rvdt_pitch", "h_ddot": "accel_plunge", "phi_ddot": "accel_pitch"}
UNITS = {"t": "s", "h": "m", "phi": "rad", "alpha_g": "rad", "h_ddot": "m/s^2", "phi_ddot": "rad/s^2"}

#: magnitudes beyond which a column is in the wrong unit (the rig's motion is far smaller:
#: amplitude stops at 10 deg, leaf-spring plunge of a few mm, gust angle about 1 deg)
LIMITS = {"phi": (0.6, "deg", 180 / math.pi), "alpha_g": (0.3, "deg", 180 / math.pi),
          "h": (0.05, "mm", 1000.0)}
STEP_TOL = 1e-3          # relative jitter of the time step allowed


class CsvError(UserError):
    """The CSV file or the conditions given for it are not usable."""


@dataclass
class CsvData:
    path: str
    columns: dict                 # name -> float array (known columns only)
    ignored: list                 # other column names
    dt: float
    n: int
    t0: float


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
    if not os.path.isfile(path):
        raise CsvError(f"{path}: no such file")
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise CsvError(f"{path}: empty file (a header row is required)") from None
        header = [h.strip() for h in header]
        if not any(header):
            raise CsvError(f"{path}: line 1: empty header row")
        if all(_is_number(h) for h in header if h):
            raise CsvError(f"{path}: line 1 holds numbers, not column names: the header row is missing "
                           f"(expected names such as t, h, phi, alpha_g)")
        dup = {h for h in header if header.count(h) > 1 and h}
        if dup:
            raise CsvError(f"{path}: line 1: column(s) {', '.join(sorted(dup))} appear more than once")
        if "t" not in header:
            raise CsvError(f"{path}: required column 't' (time, s) is missing; columns: {', '.join(header)}")
        idx = {h: i for i, h in enumerate(header) if h in KNOWN}
        ignored = [h for h in header if h and h not in KNOWN]
        data = {h: [] for h in idx}
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) < len(header):
                raise CsvError(f"{path}: line {line_no} (row {line_no - 1}): {len(row)} fields, header has {len(header)}")
            for h, i in idx.items():
                txt = row[i].strip()
                if txt == "":
                    raise CsvError(f"{path}: line {line_no} (row {line_no - 1}): column '{h}' is empty")
                try:
                    v = float(txt)
                except ValueError:
                    raise CsvError(f"{path}: line {line_no} (row {line_no - 1}): column '{h}': "
                                   f"{txt!r} is not a number") from None
                if not math.isfinite(v):
                    raise CsvError(f"{path}: line {line_no} (row {line_no - 1}): column '{h}' is {txt} "
                                   f"(NaN or infinite values are not accepted)")
                data[h].append(v)
    cols = {h: np.asarray(v, dtype=float) for h, v in data.items()}
    n = len(cols["t"])
    if n < 3:
        raise CsvError(f"{path}: {n} data rows; at least 3 are needed")
    t = cols["t"]
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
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
    for h, (lim, unit, factor) in LIMITS.items():
        if h in cols:
            big = float(np.max(np.abs(cols[h])))
            if big > lim:
                raise CsvError(f"{path}: column '{h}': largest |value| {big:.4g} is not plausible in "
                               f"{UNITS[h]} (limit {lim:g}); it looks like {unit} -- divide by {factor:g} "
                               f"to give {UNITS[h]}")
    return CsvData(path, cols, ignored, dt, n, float(t[0]))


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


def conditions(path: str, airspeed=None, theta0=None, mode=None) -> Conditions:
    """Merge command-line conditions with the sidecar's; disagreement is an error."""
    side = {}
    sp = sidecar_path(path)
    if sp:
        try:
            with open(sp, encoding="utf-8") as fh:
                side = yamlio.safe_load(fh) or {}
        except yaml.YAMLError as exc:
            raise CsvError(f"{sp}: not valid YAML: {exc}") from None
        if not isinstance(side, dict):
            raise CsvError(f"{sp}: top level must be a mapping of airspeed, theta0, mode")
        unknown = set(side) - {"airspeed", "theta0", "mode", "config"}
        if unknown:
            raise CsvError(f"{sp}: unknown key(s) {', '.join(sorted(unknown))} (known: airspeed, theta0, mode, config)")
    out, src = {}, {}
    for key, cli in (("airspeed", airspeed), ("theta0", theta0), ("mode", mode)):
        sv = side.get(key)
        if cli is not None and sv is not None:
            same = (str(cli) == str(sv)) if key == "mode" else math.isclose(float(cli), float(sv), rel_tol=1e-6, abs_tol=1e-9)
            if not same:
                raise CsvError(f"mismatched conditions: {key} is {cli} on the command line but {sv} in {sp}")
        v = cli if cli is not None else sv
        if v is None:
            raise CsvError(f"{path}: condition '{key}' not given (use --{key} or the sidecar {os.path.splitext(path)[0]}.yaml)")
        out[key] = v
        src[key] = "command line" if cli is not None else sp
    if out["mode"] not in MODES:
        raise CsvError(f"mode {out['mode']!r}: expected one of {', '.join(MODES)}")
    try:
        u = float(out["airspeed"])
        th = float(out["theta0"])
    except (TypeError, ValueError):
        raise CsvError(f"airspeed and theta0 must be numbers, got {out['airspeed']!r}, {out['theta0']!r}") from None
    if not 0.0 < u <= 80.0:
        raise CsvError(f"airspeed {u:g} m/s: must be within (0, 80] m/s")
    if not -30.0 <= th <= 30.0:
        raise CsvError(f"theta0 {th:g} deg: must be within -30..30 deg")
    return Conditions(u, th, out["mode"], src)


def to_recording(data: CsvData, cond: Conditions, rig_cfg: dict):
    """The CSV as a :class:`~store_rig.mismatch.recording.Recording` (channels in SI, the
    gust as the probe's pressure difference Delta p = probe_gain q alpha_G)."""
    from .mismatch.recording import Recording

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


def load_rig_file(path: str) -> dict:
    """A rig file (published/chosen blocks) or run file, validated through the config schema."""
    from .config import ConfigError, load_run, _read_yaml

    raw = _read_yaml(path)
    if "published" in raw:
        import tempfile

        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as fh:
            yaml.safe_dump({"rig": os.path.abspath(path)}, fh)
            tmp = fh.name
        try:
            cfg = load_run(tmp)
        except ConfigError as exc:
            raise CsvError(f"{path}: {exc}") from None
        finally:
            os.unlink(tmp)
        return cfg
    return load_run(path)


def import_csv(path: str, out: str, rig_file: str, airspeed=None, theta0=None, mode=None,
               overwrite: bool = False) -> dict:
    """Read, check and write ``path`` as a bag at ``out``; returns a short account."""
    from .mismatch.bagio import write_recording

    cond = conditions(path, airspeed, theta0, mode)
    data = read_csv(path)
    cfg = load_rig_file(rig_file)
    rec = to_recording(data, cond, cfg["rig"])
    write_recording(out, rec, run_name=os.path.basename(path), overwrite=overwrite)
    return {"rows": data.n, "dt": data.dt, "channels": sorted(rec.channels), "ignored": data.ignored,
            "conditions": {"airspeed": cond.airspeed, "theta0_deg": cond.theta0_deg, "mode": cond.mode},
            "sources": cond.sources, "bag": out}

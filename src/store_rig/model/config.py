"""Run configuration: YAML files, schema, validation.

A run file names a rig file (``rig:``) whose ``published:`` block holds the values of
seed 000 and whose ``chosen:`` block holds the values this project chose where the seed is
silent.  The run file may override either block under ``overrides:``.  Keys with a ``_deg``
suffix are in degrees in the file and converted to radians on load; every other value is SI.

Every key is checked against :data:`SCHEMA`: an unknown key, a value of the wrong type or
out of its range raises :class:`ConfigError` naming the dotted key, so that a bad file stops
a run before anything starts.
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from typing import Any, Callable

import yaml

from ..util import yamlio


class ConfigError(ValueError):
    """A configuration value is missing, unknown or out of range.

    Attributes
    ----------
    key : str
        Dotted path of the offending key, e.g. ``rig.published.structure.m_m``.
    """

    def __init__(self, key: str, message: str, source: str | None = None):
        self.key = key
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key}: {message}")


@dataclass(frozen=True)
class Field:
    """One scalar key of the schema: type, default and admissible range."""

    kind: type | tuple
    default: Any = None
    required: bool = False
    low: float | None = None          # inclusive lower bound
    high: float | None = None         # inclusive upper bound
    positive: bool = False            # strictly > 0
    choices: tuple | None = None
    doc: str = ""

    def check(self, key: str, value: Any) -> Any:
        kinds = self.kind if isinstance(self.kind, tuple) else (self.kind,)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            try:
                value = float(value)
            except OverflowError:
                raise ConfigError(key, f"an integer of {len(str(value))} digits is too large for a float") from None
        if list in kinds and isinstance(value, list):
            return value
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            names = "/".join(k.__name__ for k in kinds)
            raise ConfigError(key, f"expected {names}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(key, f"must be finite, got {value!r}")
        if self.positive and not value > 0:
            raise ConfigError(key, f"must be > 0, got {value!r}")
        if self.low is not None and value < self.low:
            raise ConfigError(key, f"must be >= {self.low}, got {value!r}")
        if self.high is not None and value > self.high:
            raise ConfigError(key, f"must be <= {self.high}, got {value!r}")
        if self.choices is not None and value not in self.choices:
            raise ConfigError(key, f"must be one of {list(self.choices)}, got {value!r}")
        return value


F = Field
NUM = float


def _stall(a_default_k: float) -> dict:
    return {
        "alpha_s_deg": F(NUM, 6.0, low=5.0, high=30.0,
                         doc="stall onset angle alpha_s of Eq. (10), deg (>= 5 keeps the theta0 = 0 runs linear)"),
        "k_stall": F(NUM, a_default_k, low=0.0,
                     doc="Delta C_z = k (|alpha| - alpha_s)^2 sign(alpha) beyond alpha_s, 1/rad^2"),
        "w": F(list, [0.04, 0.0], doc="w_z = w[0] + w[1] Delta C_z^2 (Eq. 9), 1"),
        "d": F(list, [0.3, 0.0], doc="d_z = d[0] + d[1] Delta C_z^2 (Eq. 9), 1"),
        "e": F(list, [0.0, 0.0], doc="e_z = e[0] + e[1] Delta C_z^2 (Eq. 9), 1"),
    }


SCHEMA: dict = {
    "run": {
        "name": F(str, "run"),
        "duration": F(NUM, 20.0, positive=True, high=86400.0, doc="s, at most a day"),
        "mode": F(str, "sim_time", choices=("sim_time", "real_time")),
        "seed": F(int, 0, low=0),
        "sample_rate": F(NUM, 800.0, positive=True, high=20000.0, doc="Hz, DAQ and plant output rate"),
        "block_size": F(int, 40, low=1, high=8000, doc="samples per published message"),
        "dof_mode": F(str, "coupled", choices=("plunge_only", "pitch_only", "coupled")),
        "aero_model": F(str, "unsteady", choices=("unsteady", "quasi_steady")),
        "theta0_deg": F(NUM, 0.0, low=-30.0, high=30.0, doc="initial pitch angle theta0, deg"),
        "airspeed": F(NUM, 25.7, low=0.0, high=80.0, doc="initial airspeed u, m/s"),
        "airspeed_schedule": F(list, [], doc="list of {t, target, rate}: at t (s) ramp to target (m/s) at rate (m/s^2)"),
        "initial_perturbation": {
            "h": F(NUM, 0.0, doc="m, added to the static equilibrium"),
            "phi_deg": F(NUM, 0.0, doc="deg, added to the static equilibrium"),
            "h_dot": F(NUM, 0.0, doc="m/s"),
            "phi_dot": F(NUM, 0.0, doc="rad/s"),
        },
        "record": F(bool, True),
        "bag": F(str, "", doc="bag folder; empty: bags/<name>"),
        "topics": F(list, [], doc="topics to record; empty: all of the suite"),
    },
    "plant": {
        "substeps": F(int, 1, low=1, high=1000, doc="RK4 steps per output sample"),
    },
    "gust": {
        "enabled": F(bool, True),
        "frequency": F(NUM, 4.29, positive=True, high=100.0,
                       doc="Hz, vane frequency (and below the Nyquist frequency of run.sample_rate)"),
        "amplitude_deg": F(NUM, 1.0, low=0.0, high=10.0, doc="gust-angle amplitude, deg"),
        "harmonic2_ratio": F(NUM, 0.0, low=0.0, high=1.0, doc="amplitude of the 2-omega part / fundamental"),
        "harmonic2_phase_deg": F(NUM, 0.0, doc="deg"),
        "wander_amplitude": F(NUM, 0.0, low=0.0, high=0.5, doc="relative rms of the slow amplitude wander"),
        "wander_phase_deg": F(NUM, 0.0, low=0.0, high=90.0, doc="rms of the slow phase wander, deg"),
        "wander_time": F(NUM, 5.0, positive=True, doc="s, correlation time of the wander"),
        "turbulence_deg": F(NUM, 0.0, low=0.0, high=5.0, doc="rms of broadband turbulence in alpha_G, deg"),
        "turbulence_time": F(NUM, 0.01, positive=True, doc="s, correlation time of the turbulence"),
        "sweep": F(list, [], doc="stepped-frequency sweep: list of {frequency, duration}"),
        "start_time": F(NUM, 0.0, low=0.0, doc="s, vanes start"),
        "ramp_time": F(NUM, 0.5, low=0.0, doc="s, amplitude fade-in"),
    },
    "sensors": {
        name: {
            "enabled": F(bool, True),
            "gain": F(NUM, 1.0, positive=True, doc="calibration gain error (1 = exact)"),
            "offset": F(NUM, 0.0, doc="in the channel's unit"),
            "noise_std": F(NUM, default_noise, low=0.0, doc="in the channel's unit"),
            "quantization": F(NUM, default_q, low=0.0, doc="LSB in the channel's unit, 0 for none"),
            "lowpass_hz": F(NUM, default_fc, low=0.0, doc="analog Butterworth cutoff, Hz, 0 for none"),
            "lowpass_order": F(int, 4, low=1, high=8),
            "lag": F(NUM, default_lag, low=0.0, doc="s, first-order (pneumatic) lag, 0 for none"),
            "delay": F(NUM, 0.0, low=0.0, high=0.1, doc="s, pure transport delay"),
        }
        for name, default_noise, default_q, default_fc, default_lag in (
            ("rvdt_plunge", 2.0e-6, 1.0e-6, 0.0, 0.0),
            ("rvdt_pitch", 2.0e-4, 5.0e-5, 0.0, 0.0),
            ("accel_plunge", 0.02, 0.0, 50.0, 0.0),
            ("accel_pitch", 0.5, 0.0, 50.0, 0.0),
            ("gust_probe", 0.2, 0.0, 0.0, 0.002),
        )
    },
    "rig": {
        "published": {
            "structure": {
                "R0": F(NUM, required=True, positive=True, doc="m, max radius"),
                "l": F(NUM, required=True, positive=True, doc="m, model length"),
                "f_h": F(NUM, required=True, positive=True, doc="Hz, plunge natural frequency"),
                "f_phi": F(NUM, required=True, positive=True, doc="Hz, pitch natural frequency"),
                "zeta_h": F(NUM, required=True, low=0.0, high=1.0),
                "zeta_phi": F(NUM, required=True, low=0.0, high=1.0),
                "J_e": F(NUM, required=True, positive=True, doc="kg m^2"),
                "m_m": F(NUM, required=True, positive=True, doc="kg, model"),
                "m_s": F(NUM, required=True, low=0.0, doc="kg, supports"),
                "K_h": F(NUM, None, positive=True, doc="N/m; checked against m w_h^2"),
                "K_phi": F(NUM, None, positive=True, doc="N m/rad; checked against J_e w_phi^2"),
                "x_m": F(NUM, None, low=-1.0, high=1.0, doc="X_m / l"),
            },
            "aero": {
                "a_L": F(NUM, required=True, doc="lift slope a0, 1/rad"),
                "a_M": F(NUM, required=True, doc="moment slope b_m, 1/rad"),
                "lambda_L": F(NUM, required=True, positive=True),
                "delta_L": F(NUM, required=True),
                "s_L": F(NUM, required=True),
                "lambda_M": F(NUM, required=True, positive=True),
                "delta_M": F(NUM, required=True),
                "s_M": F(NUM, required=True),
            },
        },
        "chosen": {
            "air_density": F(NUM, 1.225, positive=True, doc="kg/m^3"),
            "x_m": F(NUM, 0.0, low=-1.0, high=1.0, doc="X_m / l when the seed gives none"),
            "stall_lift": _stall(4.0),
            "stall_moment": _stall(1.2),
            "probe_gain": F(NUM, 2.0, positive=True, doc="Delta p = probe_gain q alpha_G, 1/rad"),
        },
        "extra_physics": {
            "pitch_coulomb_friction": F(NUM, 0.0, low=0.0, doc="N m, dry friction torque of the pitch bearings"),
            "plunge_coulomb_friction": F(NUM, 0.0, low=0.0, doc="N, dry friction force in plunge"),
            "friction_velocity": F(NUM, 2.0e-3, positive=True,
                                   doc="rad/s or m/s, regularisation of sign(v) as tanh(v / v0)"),
            "pitch_freeplay_deg": F(NUM, 0.0, low=0.0, high=5.0, doc="half-width of the pitch freeplay, deg"),
            "pitch_cubic_stiffness": F(NUM, 0.0, doc="N m/rad^3, moment K3 phi^3"),
            "plunge_cubic_stiffness": F(NUM, 0.0, doc="N/m^3, force K3 h^3"),
            "pitch_quadratic_damping": F(NUM, 0.0, low=0.0, doc="N m s^2/rad^2, moment c2 phi_dot |phi_dot|"),
            "amplitude_stops_deg": F(NUM, 0.0, low=0.0, high=45.0,
                                     doc="stops at +-this angle about the initial equilibrium, deg, 0 for none"),
            "stop_stiffness": F(NUM, 50.0, positive=True, doc="contact stiffness / K_phi"),
        },
    },
}

RUN_TOP_KEYS = {"run", "plant", "gust", "sensors", "rig", "overrides"}


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _apply(schema: dict, data: Any, path: str, source: str | None) -> dict:
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, f"expected a mapping, got {data!r}", source)
    for key in data:
        if key not in schema:
            known = ", ".join(sorted(schema))
            raise ConfigError(f"{path}.{key}" if path else key, f"unknown key (known here: {known})", source)
    out = {}
    for key, spec in schema.items():
        dotted = f"{path}.{key}" if path else key
        if isinstance(spec, dict):
            out[key] = _apply(spec, data.get(key), dotted, source)
            continue
        if key in data and data[key] is not None:
            try:
                out[key] = spec.check(dotted, data[key])
            except ConfigError as exc:
                raise ConfigError(exc.key, str(exc).split(": ", 1)[1], source) from None
        elif spec.required:
            raise ConfigError(dotted, "is required", source)
        else:
            out[key] = copy.deepcopy(spec.default)
    return out


def _read_yaml(path: str) -> dict:
    """The top-level mapping of a YAML file; any unusable file is a :class:`ConfigError`.

    An empty file (or one of only comments) gives ``{}``; the callers that need keys say
    that the file is empty (:func:`read_nonempty_yaml`).
    """
    try:
        with open(path, encoding="utf-8") as fh:
            data = yamlio.safe_load(fh)
    except FileNotFoundError:
        raise ConfigError("file", f"no such configuration file: {path}") from None
    except IsADirectoryError:
        raise ConfigError("file", f"{path} is a folder, not a configuration file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError("file", f"{path} is not a UTF-8 text file (byte {exc.start}: "
                                  f"{exc.reason}); a configuration is YAML text") from None
    except OSError as exc:
        raise ConfigError("file", f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError("file", f"{path} is not valid YAML: {yamlio.error_line(exc)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError("file", f"{path}: top level must be a mapping, got {type(data).__name__}")
    return data


def read_nonempty_yaml(path: str) -> dict:
    """:func:`_read_yaml`, refusing a file that holds no keys at all."""
    data = _read_yaml(path)
    if not data:
        raise ConfigError("file", f"{path} is empty (no keys); expected a run or rig file")
    return data


def validate(raw: dict, source: str | None = None) -> dict:
    """Check a merged configuration tree against :data:`SCHEMA`; return it with defaults.

    Raises :class:`ConfigError` naming the first offending key.
    """
    raw = dict(raw)
    raw.pop("overrides", None)
    cfg = _apply(SCHEMA, raw, "", source)
    _check_consistency(cfg, source)
    return cfg


def _check_consistency(cfg: dict, source: str | None) -> None:
    st = cfg["rig"]["published"]["structure"]
    m = st["m_m"] + st["m_s"]
    for kkey, inertia, fkey in (("K_h", m, "f_h"), ("K_phi", st["J_e"], "f_phi")):
        if st[kkey] is not None:
            k_from_f = inertia * (2 * math.pi * st[fkey]) ** 2
            if abs(st[kkey] / k_from_f - 1.0) > 0.01:
                raise ConfigError(
                    f"rig.published.structure.{kkey}",
                    f"{st[kkey]:g} disagrees with {fkey} = {st[fkey]:g} Hz "
                    f"(inertia * (2 pi f)^2 = {k_from_f:g}) by more than 1 %", source)
    for z in ("stall_lift", "stall_moment"):
        for c in ("w", "d", "e"):
            v = cfg["rig"]["chosen"][z][c]
            if len(v) != 2 or not all(finite_number(x) for x in v):
                raise ConfigError(f"rig.chosen.{z}.{c}", f"expected two numbers [c0, c2], got {v!r}", source)
        if cfg["rig"]["chosen"][z]["w"][0] <= 0:
            raise ConfigError(f"rig.chosen.{z}.w", "w[0] must be > 0", source)
    _check_schedules(cfg, source)
    _check_sampling(cfg, source)


#: samples of one run (duration x sample_rate): a day at 800 Hz; every node, the bag and an
#: offline analysis hold or stream this many samples per channel
MAX_RUN_SAMPLES = 10 ** 8


def finite_number(value: object) -> bool:
    """True for an int or float (not a bool) that is finite as a float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:       # an int beyond the float range
        return False


def _number(key: str, value: Any, low: float, high: float, source: str | None) -> float:
    """``value`` as a finite float within [low, high], else :class:`ConfigError` at ``key``."""
    if not finite_number(value):
        raise ConfigError(key, f"expected a finite number, got {value!r}", source)
    if not low <= value <= high:
        raise ConfigError(key, f"must be within {low:g}..{high:g}, got {value!r}", source)
    return float(value)


def _check_schedules(cfg: dict, source: str | None) -> None:
    """Entries of run.airspeed_schedule ({t, target, rate}) and gust.sweep ({frequency, duration})."""
    for i, step in enumerate(cfg["run"]["airspeed_schedule"]):
        key = f"run.airspeed_schedule[{i}]"
        if not isinstance(step, dict) or set(step) - {"t", "target", "rate"} or "target" not in step:
            raise ConfigError(key, f"expected {{t, target, rate}}, got {step!r}", source)
        _number(key + ".target", step["target"], 0.0, 80.0, source)
        _number(key + ".t", step.get("t", 0.0), 0.0, math.inf, source)
        _number(key + ".rate", step.get("rate", 0.0), 0.0, math.inf, source)
    for i, step in enumerate(cfg["gust"]["sweep"]):
        key = f"gust.sweep[{i}]"
        if not isinstance(step, dict) or set(step) != {"frequency", "duration"}:
            raise ConfigError(key, f"expected {{frequency, duration}}, got {step!r}", source)
        for name in ("frequency", "duration"):
            if not _number(f"{key}.{name}", step[name], 0.0, math.inf, source) > 0:
                raise ConfigError(f"{key}.{name}", "must be > 0", source)


def _check_sampling(cfg: dict, source: str | None) -> None:
    """The gust below the Nyquist frequency; the run's sample count bounded."""
    run, gust = cfg["run"], cfg["gust"]
    nyquist = 0.5 * run["sample_rate"]
    highest = 2.0 if gust["harmonic2_ratio"] > 0 else 1.0
    freqs = [("gust.frequency", gust["frequency"])]
    freqs += [(f"gust.sweep[{i}].frequency", float(s["frequency"])) for i, s in enumerate(gust["sweep"])]
    for key, f in freqs:
        if highest * f >= nyquist:
            part = f" (its 2-omega part: {highest * f:g} Hz)" if highest == 2.0 else ""
            raise ConfigError(key, f"{f:g} Hz{part} is not below the Nyquist frequency {nyquist:g} Hz of "
                                   f"run.sample_rate = {run['sample_rate']:g} Hz", source)
    n = run["duration"] * run["sample_rate"]
    if n > MAX_RUN_SAMPLES:
        raise ConfigError("run.duration", f"{run['duration']:g} s at {run['sample_rate']:g} Hz is {n:.3g} samples "
                                          f"per channel, more than the {MAX_RUN_SAMPLES:.0e} a run may hold", source)


def load_config(path: str, overrides: dict | None = None) -> dict:
    """A validated configuration from a rig file (``published:``/``chosen:``) or a run file.

    A rig file is wrapped into a run with the schema's defaults; ``overrides`` (same layout
    as a run file) are merged last.  Raises :class:`ConfigError`.
    """
    raw = read_nonempty_yaml(path)
    if "published" not in raw:
        return load_run(path, overrides)
    for key in raw:
        if key not in ("published", "chosen", "extra_physics"):
            raise ConfigError(f"rig.{key}", "unknown key (known: chosen, extra_physics, published)", path)
    cfg = validate(_merge({"rig": raw}, overrides or {}), source=path)
    cfg["source"] = {"run_file": None, "rig_file": os.path.abspath(path)}
    return cfg


def load_run(path: str, overrides: dict | None = None) -> dict:
    """Load a run file, merge its rig file and overrides, validate, return the tree.

    Parameters
    ----------
    path : str
        Run YAML.  Its ``rig:`` value is a path relative to the run file's folder.
    overrides : dict, optional
        Extra values merged last (same layout as the file), e.g. from the command line.
    """
    raw = read_nonempty_yaml(path)
    for key in raw:
        if key not in RUN_TOP_KEYS:
            raise ConfigError(key, f"unknown top-level key (known: {', '.join(sorted(RUN_TOP_KEYS))})", path)
    rig_ref = raw.get("rig")
    if isinstance(rig_ref, str):
        rig_path = rig_ref if os.path.isabs(rig_ref) else os.path.join(os.path.dirname(path), rig_ref)
        rig = read_nonempty_yaml(rig_path)
        for key in rig:
            if key not in ("published", "chosen", "extra_physics"):
                raise ConfigError(f"rig.{key}", "unknown key (known: chosen, extra_physics, published)", rig_path)
        raw = dict(raw)
        raw["rig"] = rig
        raw["rig_file"] = rig_path
    merged = _merge(raw, raw.get("overrides") or {})
    merged = _merge(merged, overrides or {})
    rig_file = merged.pop("rig_file", None)
    cfg = validate(merged, source=path)
    cfg["source"] = {"run_file": os.path.abspath(path), "rig_file": os.path.abspath(rig_file) if rig_file else None}
    return cfg


def dump_yaml(cfg: dict) -> str:
    """The validated tree as YAML text (what a bag stores beside its messages)."""
    return yaml.safe_dump(cfg, sort_keys=False)


Visitor = Callable[[str, Field], None]


def walk_schema(visit: Visitor, schema: dict = SCHEMA, path: str = "") -> None:
    """Call ``visit(dotted_key, field)`` for every scalar key (used to document the schema)."""
    for key, spec in schema.items():
        dotted = f"{path}.{key}" if path else key
        if isinstance(spec, dict):
            walk_schema(visit, spec, dotted)
        else:
            visit(dotted, spec)

"""Property-based fuzzing of the input parsers: the YAML loader, the run-file loader and the
CSV importer (with its physics unit checks).

The property, for any input: either a valid result or the project's error for bad input
(:class:`yaml.YAMLError` from the YAML loader, :class:`~store_rig.model.config.ConfigError` /
:class:`~store_rig.errors.UserError` elsewhere) whose message is one line; never another
exception.  Example counts are bounded so that the module runs in well under a minute;
hypothesis draws new examples on every run, so the suite keeps looking for new cases.
"""
from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import CONFIG
from store_rig.errors import UserError
from store_rig.model import config
from store_rig.offline import csv_import, csv_units
from store_rig.util import yamlio

RIG_ID = str(CONFIG / "rig_identification.yaml")
FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
WORK = tempfile.mkdtemp(prefix="store_rig_fuzz_")


def _one_line(exc: BaseException) -> None:
    text = yamlio.error_line(exc) if isinstance(exc, yaml.YAMLError) else str(exc)
    assert text and "\n" not in text, repr(text)


# -- YAML ------------------------------------------------------------------------------------
YAML_TOKENS = st.sampled_from([
    "a", "b", "run", "duration", ":", ": ", "\n", "  ", "- ", "[", "]", "{", "}", ",", "2e1", "1.0e12", "-1E-3",
    ".nan", ".inf", "0x1f", "1_000", "12:30", "~", "null", "yes", "&x ", "*x", "<<: ", "!!str ", "!!binary ",
    "!!python/object:os.system ", "%YAML 1.2\n", "---\n", "...\n", "\t", '"', "'", "#", "|", ">", "?", "é", "\x00",
])


@FUZZ
@given(st.one_of(st.text(max_size=200), st.lists(YAML_TOKENS, max_size=60).map("".join),
                 st.binary(max_size=200)))
def test_yaml_loader(text):
    try:
        yamlio.safe_load(text)
    except yaml.YAMLError as exc:
        _one_line(exc)


# -- run files -------------------------------------------------------------------------------
def _scalar_keys(schema=config.SCHEMA, path=()):
    for key, spec in schema.items():
        if isinstance(spec, dict):
            yield from _scalar_keys(spec, path + (key,))
        else:
            yield path + (key,)


KEYS = list(_scalar_keys())
SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(min_value=-10 ** 30, max_value=10 ** 30),
    st.integers(min_value=10 ** 308, max_value=10 ** 400), st.booleans(), st.none(), st.text(max_size=8),
    st.sampled_from(["2e1", "sim_time", "coupled", "pitch_only", "unsteady"]),
)
VALUES = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=6)


def _nest(pairs) -> dict:
    doc: dict = {}
    for path, value in pairs:
        node = doc
        for k in path[:-1]:
            node = node.setdefault(k, {}) if isinstance(node.get(k, {}), dict) else {}
        node[path[-1]] = value
    return doc


def _field(path) -> config.Field | None:
    node = config.SCHEMA
    for k in path:
        node = node.get(k) if isinstance(node, dict) else None
    return node if isinstance(node, config.Field) else None


@st.composite
def _entry(draw):
    """A (dotted key, value) pair: half the time a plausible value (the default scaled by a
    drawn factor), else anything, so that both valid and invalid files are drawn."""
    path = draw(st.sampled_from(KEYS + [("run", "bogus"), ("overrides", "run", "duration")]))
    spec = _field(path)
    if spec is not None and isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool) \
            and draw(st.booleans()):
        factor = draw(st.sampled_from([0.0, 0.5, 1.0, 1.0, 2.0, 10.0, -1.0, 1e6]))
        value = type(spec.default)(spec.default * factor) if spec.default else factor
        return path, value
    return path, draw(VALUES)


RUN_DOCS = st.lists(_entry(), max_size=6).map(_nest)


def _write(name: str, text: str) -> str:
    path = os.path.join(WORK, name)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path


@FUZZ
@given(RUN_DOCS, st.booleans())
def test_run_file_loader(doc, with_rig):
    if with_rig:
        doc = {"rig": RIG_ID, **doc}
    try:
        text = yaml.safe_dump(doc)
    except (yaml.YAMLError, OverflowError):
        return
    path = _write("fuzz_run.yaml", text)
    try:
        cfg = config.load_run(path)
    except config.ConfigError as exc:
        _one_line(exc)
        return
    assert cfg["run"]["duration"] * cfg["run"]["sample_rate"] <= config.MAX_RUN_SAMPLES


@FUZZ
@given(st.lists(YAML_TOKENS, max_size=60).map("".join))
def test_run_file_loader_raw_text(text):
    path = _write("fuzz_raw.yaml", f"rig: {RIG_ID}\n{text}")
    try:
        config.load_run(path)
    except config.ConfigError as exc:
        _one_line(exc)


# -- CSV -------------------------------------------------------------------------------------
COLUMNS = st.sampled_from(["t", "h", "phi", "alpha_g", "h_ddot", "phi_ddot", "t[ms]", "phi[deg]", "h[mm]",
                           "h_ddot[g]", "phi[furlong]", "temp", ""])
CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.sampled_from(["", " ", "nan", "inf", "-inf", "1e300", "0x10", "1,5", "°C", '"1"', "1e-320"]),
                  st.text(max_size=5))


_RESPONSE: list = []


def _model_response() -> tuple[complex, complex]:
    """The nominal pitch-only model's phi and phi'' per unit gust angle at 6.2 Hz (cached)."""
    if not _RESPONSE:
        from store_rig.mismatch.model import gust_transfer, linearisation, nominal_spec

        spec = nominal_spec(config.load_config(RIG_ID, {"run": {"airspeed": 25.7, "dof_mode": "pitch_only"}}))
        g = gust_transfer(spec, linearisation(spec, 25.7), np.array([6.2]), 1 / 800, ["rvdt_pitch", "accel_pitch"])
        _RESPONSE.extend([g["rvdt_pitch"][0], g["accel_pitch"][0]])
    return _RESPONSE[0], _RESPONSE[1]


@st.composite
def csv_texts(draw) -> str:
    """A header and rows: noise cells, or a pitch/plunge response at 6.2 Hz with each column
    scaled by a factor drawn from the unit factors (so the physics checks are exercised)."""
    wave_mode = draw(st.booleans())
    if wave_mode:
        header = [draw(st.sampled_from(["t", "t[ms]"]))] + draw(st.lists(st.sampled_from(
            ["phi", "phi[deg]", "alpha_g", "alpha_g[deg]", "phi_ddot", "h", "h_ddot", "temp"]),
            min_size=1, max_size=5, unique_by=lambda c: c.split("[")[0]))
    else:
        header = draw(st.lists(COLUMNS, min_size=1, max_size=6))
    n = draw(st.integers(min_value=0, max_value=1200))
    if wave_mode:
        t = np.arange(n) / 800.0
        scale = {h: draw(st.sampled_from([1.0, 1.0, 1.0, 1e3, 180 / math.pi, 1e-3, 9.81])) for h in header}
        g_phi, g_acc = _model_response()
        w = 2 * math.pi * 6.2
        wave = {"t": t, "alpha_g": 0.002 * np.sin(w * t),
                "phi": 0.002 * abs(g_phi) * np.sin(w * t + np.angle(g_phi)),
                "phi_ddot": 0.002 * abs(g_acc) * np.sin(w * t + np.angle(g_acc)),
                "h": 1e-3 * np.sin(w * t), "h_ddot": -w ** 2 * 1e-3 * np.sin(w * t)}
        cols = [wave.get(h.split("[")[0], np.ones(n)) * scale[h] for h in header]
        rows = [",".join(f"{c[i]:.9g}" for c in cols) for i in range(n)]
    else:
        rows = [",".join(draw(st.lists(CELLS, min_size=0, max_size=len(header) + 1))) for _ in range(min(n, 8))]
    return ",".join(header) + "\n" + "\n".join(rows) + "\n"


@pytest.fixture(scope="module")
def rig_cfg():
    return config.load_config(RIG_ID, {"run": {"airspeed": 25.7, "dof_mode": "pitch_only"}})


@FUZZ
@given(st.one_of(csv_texts(), st.binary(max_size=300)))
def test_csv_importer(rig_cfg, content):
    path = os.path.join(WORK, "fuzz.csv")
    with open(path, "wb") as fh:
        fh.write(content if isinstance(content, bytes) else content.encode("utf-8"))
    try:
        data = csv_import.read_csv(path)
        cond = csv_import.Conditions(25.7, 0.0, "pitch")
        csv_import.to_recording(data, cond, rig_cfg["rig"])
        csv_units.check(data, rig_cfg, csv_import.CHANNEL_OF)
    except UserError as exc:
        _one_line(exc)
        return
    assert np.all(np.diff(data.columns["t"]) > 0)
    for h, (lim, _) in csv_import.LIMITS.items():
        if h in data.columns:
            assert np.max(np.abs(data.columns[h])) <= lim

"""Every bad input: one clear line, a non-zero exit, nothing lost.

A table of malformed inputs per entry point (``store-rig`` subcommands as real processes,
and node executables), each with the one-line message (a regex naming the file, row, key or
argument) and the exit code it must give.  For every case: no traceback, exactly one line on
stderr, every input file byte-identical afterwards (SHA-256 before and after), and nothing
created where the command would have written.
"""
from __future__ import annotations

import gzip
import hashlib
import math
import os
import re
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from conftest import domain_env

REPO = Path(__file__).resolve().parents[1]
RIG_ID = str(REPO / "config" / "rig_identification.yaml")
RIG_FL = str(REPO / "config" / "rig_flutter.yaml")
REF_BAG = str(REPO / "bags" / "reference" / "identification_lift")
CLI = [sys.executable, "-m", "store_rig.cli"]


@dataclass(frozen=True)
class Case:
    """``make(inp)`` writes the inputs into folder ``inp`` and returns the arguments."""

    make: Callable[[Path], list]
    message: str                   # regex the single stderr line must match
    code: int = 2


# -- input makers ----------------------------------------------------------------------------
def _text(name: str, text: str) -> Callable[[Path], str]:
    def make(inp: Path) -> str:
        (inp / name).write_text(text, encoding="utf-8")
        return str(inp / name)
    return make


def _run(body: str) -> Callable[[Path], str]:
    """A run file on the identification rig with ``body`` appended."""
    return _text("run.yaml", f"rig: {RIG_ID}\n{body}")


def _folder(inp: Path) -> str:
    (inp / "a_folder").mkdir()
    return str(inp / "a_folder")


def _sine_csv(inp: Path, name: str = "daq.csv", header=("t", "phi", "phi_ddot", "alpha_g"), t_factor=1.0,
              phi_factor=1.0, extra=None) -> str:
    """5 s at 800 Hz of the nominal model's steady response (pitch only, 25.7 m/s) to a 6.2 Hz
    gust, scaled to a 0.527 deg pitch peak, with 0.1 % noise: consistent units, so only
    ``t_factor``/``phi_factor`` (a column in a wrong unit) or ``extra(rows)`` make it bad.
    A header name may carry a declared unit, ``phi[deg]``."""
    from store_rig.mismatch.model import gust_transfer, linearisation, nominal_spec
    from store_rig.model.config import load_config

    cfg = load_config(RIG_ID, {"run": {"airspeed": 25.7, "dof_mode": "pitch_only"}})
    spec = nominal_spec(cfg)
    f, dt = 6.2, 1 / 800
    G = gust_transfer(spec, linearisation(spec, 25.7), np.array([f]), dt, ["rvdt_pitch", "accel_pitch"])
    amp = math.radians(0.527) / abs(G["rvdt_pitch"][0])
    t = np.arange(4000) * dt
    rng = np.random.default_rng(3)
    wave = lambda g: amp * abs(g[0]) * (np.sin(2 * math.pi * f * t + np.angle(g[0])) + 1e-3 * rng.standard_normal(t.size))
    cols = {"t": t * t_factor, "phi": wave(G["rvdt_pitch"]) * phi_factor, "phi_ddot": wave(G["accel_pitch"]),
            "alpha_g": wave(np.array([1.0]))}
    rows = [[f"{cols[h.split('[')[0]][i]:.10g}" for h in header] for i in range(len(t))]
    if extra:
        extra(rows)
    (inp / name).write_text(",".join(header) + "\n" + "\n".join(",".join(r) for r in rows) + "\n", encoding="utf-8")
    return str(inp / name)


def _import_with_sidecar(sidecar: str) -> Callable[[Path], list]:
    def make(inp: Path) -> list:
        _text("daq.yaml", sidecar)(inp)
        return ["import-csv", _sine_csv(inp), "--config", RIG_ID, "-o", str(inp.parent / "out" / "b")]
    return make


def _import(csv_make, *opts) -> Callable[[Path], list]:
    def make(inp: Path) -> list:
        return ["import-csv", csv_make(inp), "--airspeed", "25.7", "--theta0", "0", "--mode", "pitch",
                "--config", RIG_ID, "-o", str(inp.parent / "out" / "bag"), *opts]
    return make


def _bytes(name: str, data: bytes) -> Callable[[Path], str]:
    def make(inp: Path) -> str:
        (inp / name).write_bytes(data)
        return str(inp / name)
    return make


def _gzip_csv(inp: Path) -> str:
    (inp / "daq.csv").write_bytes(gzip.compress(b"t,phi,alpha_g\n0,0,0\n0.00125,0,0\n0.0025,0,0\n"))
    return str(inp / "daq.csv")


def _latin1_csv(inp: Path) -> str:
    (inp / "daq.csv").write_bytes("t,phi,alpha_g,temp\n0,0,0,21\n0.00125,0,0,21 \u00b0C\n".encode("latin-1"))
    return str(inp / "daq.csv")


def _set_cell(col: int, row: int, value: str):
    def edit(rows):
        rows[row][col] = value
    return edit


def _bag_with_absurd_accel(inp: Path) -> str:
    """A bag (written with the suite's writer) whose plunge accelerometer reads 1e300."""
    from store_rig.mismatch.bagio import write_recording
    from store_rig.mismatch.recording import Recording

    n, dt = 4000, 1 / 800
    t = np.arange(n) * dt
    acc = np.sin(27 * t)
    acc[5] = 1e300
    rec = Recording(dt, {"rvdt_plunge": 1e-3 * np.sin(27 * t), "accel_plunge": acc,
                         "gust_probe": 10 * np.sin(27 * t)},
                    {"airspeed": 25.7, "theta0": 0.0, "dof_mode": "plunge_only", "air_density": 1.225})
    write_recording(str(inp / "bag"), rec)
    return str(inp / "bag")


def _flutter(cfg_make=lambda inp: RIG_FL, *opts) -> Callable[[Path], list]:
    return lambda inp: ["flutter", cfg_make(inp), *opts]


def _sweep(*opts, cfg_make=lambda inp: RIG_FL) -> Callable[[Path], list]:
    return lambda inp: ["sweep", cfg_make(inp), *opts, "--out", str(inp.parent / "out" / "sweep")]


def _launch(run_make, *opts) -> Callable[[Path], list]:
    return lambda inp: ["launch", run_make(inp), "--no-record", "--no-progress",
                        "--run-dir", str(inp.parent / "out" / "run"), *opts]


GOOD_RUN = "run:\n  duration: 1.0\n"

CASES = {
    # -- run files (launch) -----------------------------------------------------------------
    "launch_empty_file": Case(_launch(_text("run.yaml", "# nothing\n")), r"run\.yaml is empty \(no keys\)"),
    "launch_folder": Case(_launch(_folder), r"a_folder is a folder, not a configuration file"),
    "launch_missing": Case(lambda inp: ["launch", str(inp / "nope.yaml"), "--no-record"], r"no such configuration file: .*nope\.yaml"),
    "launch_binary": Case(_launch(_bytes("run.yaml", b"\x89PNG\r\n\x1a\n\x00\xff\xfe")), r"run\.yaml is not a UTF-8 text file"),
    "launch_duplicate_key": Case(_launch(_run("run:\n  duration: 1\n  duration: 2\n")),
                                 r"run\.yaml is not valid YAML: line 4, column 3: duplicate key 'duration' \(first on line 3\)"),
    "launch_yaml_syntax": Case(_launch(_run("run: [1, 2\n")), r"run\.yaml is not valid YAML: line \d+, column \d+"),
    "launch_top_level_list": Case(_launch(_text("run.yaml", "- 1\n- 2\n")), r"top level must be a mapping"),
    "launch_gust_1e6_hz": Case(_launch(_run("gust:\n  frequency: 1.0e6\n")), r"gust\.frequency: must be <= 100"),
    "launch_gust_above_nyquist": Case(_launch(_run("gust:\n  frequency: 90\nrun:\n  sample_rate: 150\n")),
                                      r"gust\.frequency: 90 Hz is not below the Nyquist frequency 75 Hz"),
    "launch_2omega_above_nyquist": Case(_launch(_run("gust:\n  frequency: 50\n  harmonic2_ratio: 0.3\n"
                                                     "run:\n  sample_rate: 150\n")), r"2-omega part: 100 Hz"),
    "launch_sample_rate_1e9": Case(_launch(_run("run:\n  sample_rate: 1e9\n")), r"run\.sample_rate: must be <= 20000"),
    "launch_duration_1e12": Case(_launch(_run("run:\n  duration: 1.0e12\n")), r"run\.duration: must be <= 86400"),
    "launch_too_many_samples": Case(_launch(_run("run:\n  duration: 86400\n  sample_rate: 2000\n")),
                                    r"run\.duration: 86400 s at 2000 Hz is 1\.73e\+08 samples"),
    "launch_huge_int": Case(_launch(_run("run:\n  duration: " + "9" * 400 + "\n")), r"run\.duration: .*too large for a float"),
    "launch_schedule_string": Case(_launch(_run("run:\n  airspeed_schedule:\n    - {t: 1, target: fast}\n")),
                                   r"run\.airspeed_schedule\[0\]\.target: expected a finite number, got 'fast'"),
    "launch_stall_nan": Case(_launch(_run("overrides:\n  rig:\n    chosen:\n      stall_lift:\n        w: [.nan, 0]\n")),
                             r"rig\.chosen\.stall_lift\.w: expected two numbers"),
    "launch_negative_duration": Case(_launch(_run(GOOD_RUN), "--duration", "-1"), r"--duration must be > 0 s"),
    "launch_bad_participant": Case(_launch(_run(GOOD_RUN), "--participant", "bad name!"),
                                   r"--participant 'bad name!': not a ROS node name"),
    # -- flutter ------------------------------------------------------------------------------
    "flutter_folder": Case(_flutter(_folder), r"a_folder is a folder, not a configuration file"),
    "flutter_empty": Case(_flutter(_text("rig.yaml", "")), r"rig\.yaml is empty"),
    "flutter_grid_1e9": Case(_flutter(lambda inp: RIG_FL, "--u", "0.5:70:1e-9"), r"--u '0\.5:70:1e-9': 6\.95e\+10 points"),
    "flutter_lead_in": Case(_flutter(lambda inp: RIG_FL, "--u", "60:60.0001:1e-8"), r"tracked from 0\.5 m/s"),
    "flutter_above_cap": Case(_flutter(lambda inp: RIG_FL, "--u", "70:200:10"), r"--u: airspeeds must be within \(0\.001, 80\]"),
    "flutter_bad_range": Case(_flutter(lambda inp: RIG_FL, "--u", "a:b:c"), r"--u 'a:b:c': expected START:STOP:STEP"),
    "flutter_nan_range": Case(_flutter(lambda inp: RIG_FL, "--u", "nan:10:1"), r"values must be finite"),
    "flutter_theta0_sweep": Case(_flutter(lambda inp: RIG_FL, "--theta0-sweep", "-50:50:1"),
                                 r"--theta0-sweep -50: must be within -30\.\.30 deg"),
    "flutter_workers_0": Case(_flutter(lambda inp: RIG_FL, "--workers", "0"), r"--workers 0: must be within 1\.\."),
    # -- sweep --------------------------------------------------------------------------------
    "sweep_folder": Case(_sweep("--u", "20:21:1", cfg_make=_folder), r"a_folder is a folder"),
    "sweep_grid_1e9": Case(_sweep("--u", "20:1e9:0.5"), r"--u '20:1e9:0\.5': 2e\+09 points, more than the 10000"),
    "sweep_above_cap": Case(_sweep("--u", "70:200:10"), r"--u: airspeeds must be within \(0\.001, 80\] m/s"),
    "sweep_negative_range": Case(_sweep("--u", "-10:-5:1"), r"--u: airspeeds must be within .* got -10\.\.-5"),
    "sweep_negative_list": Case(_sweep("--u", "-5,-3"), r"--u: airspeeds must be within .* got -5\.\.-3"),
    "sweep_window_over_duration": Case(_sweep("--u", "20:21:1", "--window", "50", "--duration", "2"),
                                       r"--window 50 s: at most half of --duration 2 s"),
    "sweep_sample_rate_0": Case(_sweep("--u", "20:21:1", "--sample-rate", "0"), r"--sample-rate must be a finite number > 0"),
    "sweep_sample_rate_1e9": Case(_sweep("--u", "20:21:1", "--sample-rate", "1e9"), r"--sample-rate 1e\+09 Hz: at most 20000"),
    "sweep_duration_1e12": Case(_sweep("--u", "20:21:1", "--duration", "1e12"), r"--duration 1e\+12 s at 800 Hz"),
    "sweep_results_too_big": Case(_sweep("--u", "1:80:0.01", "--duration", "20000", "--window", "10000"),
                                  r"would keep 1,412\.8 GiB of results \(7901 points"),
    "sweep_theta0": Case(_sweep("--u", "20:21:1", "--theta0", "45"), r"--theta0 45: must be within -30\.\.30"),
    # -- import-csv ---------------------------------------------------------------------------
    "csv_binary": Case(_import(_bytes("daq.csv", b"\x89PNG\r\n\x1a\n" + bytes(range(256)))),
                       r"daq\.csv: line 1: byte 0x89 is not UTF-8 text"),
    "csv_gzip": Case(_import(_gzip_csv), r"daq\.csv is gzip-compressed; decompress it first"),
    "csv_latin1": Case(_import(_latin1_csv), r"daq\.csv: line 3: byte 0xb0 is not UTF-8 text .*latin-1"),
    "csv_folder": Case(_import(_folder), r"a_folder is a folder, not a CSV file"),
    "csv_config_folder": Case(lambda inp: ["import-csv", _sine_csv(inp), "--airspeed", "25.7", "--theta0", "0",
                                           "--mode", "pitch", "--config", _folder(inp), "-o", str(inp.parent / "out" / "b")],
                              r"a_folder is a folder, not a configuration file"),
    "csv_empty": Case(_import(_bytes("daq.csv", b"")), r"daq\.csv: empty file"),
    "csv_nul_byte": Case(_import(_bytes("daq.csv", b"t,phi,alpha_g\n0,0\x00,0\n")), r"daq\.csv: line 2 \(row 1\): column 'phi': '0\\x00' is not a number"),
    "csv_accel_1e300": Case(_import(lambda inp: _sine_csv(inp, extra=_set_cell(2, 40, "1e300"))),
                            r"column 'phi_ddot': \|value\| up to 1e\+300 \(first at line 42, row 41\)"),
    "csv_inf": Case(_import(lambda inp: _sine_csv(inp, extra=_set_cell(1, 7, "-inf"))),
                    r"line 9 \(row 8\): column 'phi' is -inf"),
    "csv_pitch_in_degrees": Case(_import(lambda inp: _sine_csv(inp, phi_factor=180 / math.pi)),
                                 r"column 'phi': \|phi_ddot\| / \(w\^2 \|phi\|\) at 6\.2 Hz is 0\.01745 times .* "
                                 r"it looks like deg: declare it in the header as 'phi\[deg\]'"),
    "csv_pitch_in_degrees_no_accel": Case(_import(lambda inp: _sine_csv(inp, header=("t", "phi", "alpha_g"),
                                                                        phi_factor=180 / math.pi)),
                                          r"column 'phi': the response of 'phi' to the measured gust at 6\.2 Hz is .* "
                                          r"it looks like deg"),
    "csv_time_in_ms": Case(_import(lambda inp: _sine_csv(inp, t_factor=1000.0)),
                           r"column 't': sample rate 0\.8 Hz is not above twice the rig's highest mode .* 't\[ms\]'"),
    "csv_unknown_unit": Case(_import(lambda inp: _sine_csv(inp, header=("t", "phi[furlong]", "alpha_g"))),
                             r"column 'phi\[furlong\]': unit 'furlong' unknown for phi \(known: rad, mrad, deg\)"),
    "csv_sidecar_duplicate": Case(_import_with_sidecar("airspeed: 25.7\nairspeed: 20\ntheta0: 0\nmode: pitch\n"),
                                  r"daq\.yaml: not valid YAML: line 2, column 1: duplicate key 'airspeed'"),
    "csv_sidecar_text_airspeed": Case(_import_with_sidecar("airspeed: fast\ntheta0: 0\nmode: pitch\n"),
                                      r"daq\.yaml: airspeed must be a finite number, got 'fast'"),
    "csv_airspeed_200": Case(lambda inp: ["import-csv", _sine_csv(inp), "--airspeed", "200", "--theta0", "0",
                                          "--mode", "pitch", "--config", RIG_ID, "-o", str(inp.parent / "out" / "b")],
                             r"airspeed 200 m/s: must be within \(0, 80\] m/s"),
    # -- diagnose / record / report-stability / demo ------------------------------------------
    "diagnose_model_folder": Case(lambda inp: ["diagnose", REF_BAG, "--model", _folder(inp), "--quiet"],
                                  r"a_folder is a folder, not a configuration file"),
    "diagnose_no_bag": Case(lambda inp: ["diagnose", str(inp / "nope"), "--model", RIG_ID], r"nope: no such bag"),
    "diagnose_absurd_accel": Case(lambda inp: ["diagnose", _bag_with_absurd_accel(inp), "--quiet", "--model",
                                               str(REPO / "config" / "runs" / "identification_lift.yaml")],
                                  r"bag: channel accel_plunge: sample 5 \(t = 0\.00625 s\) is 1e\+300, not a reading"),
    "record_empty_config": Case(lambda inp: ["record", "--config", _text("run.yaml", "")(inp), "-o",
                                             str(inp.parent / "out" / "bag"), "--duration", "1"], r"run\.yaml is empty"),
    "record_chunk_size": Case(lambda inp: ["record", "-o", str(inp.parent / "out" / "bag"), "--chunk-size", "99999999999"],
                              r"--chunk-size 99999999999: must be within 1024\.\.67108864 bytes"),
    "record_flush_period": Case(lambda inp: ["record", "-o", str(inp.parent / "out" / "bag"), "--flush-period", "0"],
                                r"--flush-period 0\.0: must be within 0\.01\.\.3600 s"),
    "demo_duration_1e12": Case(lambda inp: ["demo", "--duration", "1e12", "--no-progress", "--bag", str(inp.parent / "out" / "b"),
                                            "--report-dir", str(inp.parent / "out" / "r")], r"run\.duration: must be <= 86400"),
    "report_stability_folder": Case(lambda inp: ["report-stability", _folder(inp), "--out", str(inp.parent / "out" / "f")],
                                    r"a_folder is a folder"),
    "demo_duplicate_key": Case(lambda inp: ["demo", "--run-file", _run("run:\n  name: a\n  name: b\n")(inp),
                                            "--report-dir", str(inp.parent / "out" / "r")], r"duplicate key 'name'"),
}


def _hashes(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _repo_inputs() -> dict:
    """Hashes of the repository files the cases read (config, the reference bag)."""
    return {**_hashes(REPO / "config"), **{f"ref/{k}": v for k, v in _hashes(Path(REF_BAG)).items()}}


@pytest.fixture(scope="module")
def repo_before():
    return _repo_inputs()


@dataclass
class Outcome:
    args: list
    before: dict
    after: dict
    returncode: int
    stderr: str
    wall: float
    wrote: bool


@pytest.fixture(scope="module")
def battery(tmp_path_factory, repo_before) -> dict:
    """Every case run once, as its own ``store-rig`` process, four at a time (the processes
    are independent; each costs about a second of imports)."""
    root = tmp_path_factory.mktemp("battery")
    setups = {}
    for name, case in CASES.items():        # inputs first, in this process
        (root / name / "in").mkdir(parents=True)
        args = case.make(root / name / "in")
        setups[name] = (args, _hashes(root / name / "in"))

    def run(name: str) -> Outcome:
        args, before = setups[name]
        t0 = time.monotonic()
        p = subprocess.run(CLI + args, capture_output=True, text=True, timeout=120, cwd=root / name, env=env)
        out = root / name / "out"
        return Outcome(args, before, _hashes(root / name / "in"), p.returncode, p.stderr, time.monotonic() - t0,
                       out.exists() and any(out.rglob("*")))

    with domain_env(root) as env, ThreadPoolExecutor(4) as ex:
        return dict(zip(setups, ex.map(run, setups)))


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input(name, battery):
    case, r = CASES[name], battery[name]
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == case.code, (r.returncode, r.stderr)
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"store-rig {r.args[0]}: error: "), lines[0]
    assert re.search(case.message, lines[0]), lines[0]
    assert r.after == r.before, "an input file changed"
    assert not r.wrote, "output was written"
    assert r.wall < 60, f"refused only after {r.wall:.0f} s"


def test_repository_inputs_unchanged(repo_before, battery):
    """The config files and the reference bag the battery read are byte-identical after it."""
    assert _repo_inputs() == repo_before


def test_closed_stdout_ends_quietly():
    """``store-rig info BAG | head -n 2``: the reader closes the pipe; no BrokenPipeError
    traceback, exit 141 (128 + SIGPIPE) as a Unix tool ended by SIGPIPE."""
    p = subprocess.Popen(CLI + ["info", REF_BAG], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141, err
    assert err == ""


def test_declared_units_are_converted(tmp_path):
    """The advice of the unit checks works: the numbers refused above (pitch in deg, time in
    ms) import once the header declares phi[deg] and t[ms], with the columns in SI."""
    from store_rig.mismatch.bagio import read_recording
    from store_rig.offline.csv_import import import_csv

    path = _sine_csv(tmp_path, header=("t[ms]", "phi[deg]", "phi_ddot", "alpha_g"), t_factor=1000.0,
                     phi_factor=180 / math.pi)
    import_csv(path, str(tmp_path / "bag"), RIG_ID, 25.7, 0.0, "pitch")
    rec = read_recording(str(tmp_path / "bag"))
    written = np.loadtxt(path, delimiter=",", skiprows=1)
    assert rec.dt == pytest.approx(1e-3 * (written[1, 0] - written[0, 0]), rel=1e-12)
    np.testing.assert_array_equal(rec.channels["rvdt_pitch"], written[:, 1] * (math.pi / 180))


def test_yaml_1_2_numbers_and_duplicates():
    """2e1 and 1.0e12 are numbers (YAML 1.2), 20 stays an int, a repeated key is an error."""
    import yaml

    from store_rig.util import yamlio

    doc = yamlio.safe_load("a: 2e1\nb: 1.0e12\nc: 20\nd: -1E-3\ne: 1e\nf: 0x10\n")
    assert doc == {"a": 20.0, "b": 1e12, "c": 20, "d": -1e-3, "e": "1e", "f": 16}
    assert isinstance(doc["a"], float) and isinstance(doc["c"], int)
    with pytest.raises(yaml.YAMLError) as exc:
        yamlio.safe_load("x:\n  y: 1\n  z: 2\n  y: 3\n")
    assert yamlio.error_line(exc.value) == "line 4, column 3: duplicate key 'y' (first on line 2) " \
                                           "(while constructing a mapping)"
    assert yamlio.safe_load("base: &b {x: 1}\nd:\n  <<: *b\n  x: 2\n")["d"] == {"x": 2}   # merge keys still override


@pytest.mark.parametrize("module", ["store_plant", "gust_generator"])
def test_node_refuses_duplicate_key(module, tmp_path, ros_env):
    (tmp_path / "in").mkdir()
    path = _run("run:\n  duration: 1\n  duration: 2\n")(tmp_path / "in")
    before = _hashes(tmp_path / "in")
    p = subprocess.run([sys.executable, "-m", f"store_rig.nodes.{module}", "--ros-args", "-p", f"run_config:={path}"],
                       env=ros_env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    assert "duplicate key 'duration' (first on line 3)" in p.stderr, p.stderr
    assert _hashes(tmp_path / "in") == before


def test_diagnose_says_the_bag_is_truncated(tmp_path, capsys):
    """A bag cut in half (a killed recorder) is diagnosed on what can be read, and says so."""
    import shutil

    from store_rig.mismatch.bagio import read_recording
    from store_rig.offline.diagnose_bag import note_integrity

    bag = tmp_path / "cut"
    shutil.copytree(REPO / "bags" / "reference" / "identification_moment", bag)
    mcap = next(bag.glob("*.mcap"))
    os.truncate(mcap, mcap.stat().st_size // 2)
    rec = read_recording(str(bag))
    note_integrity(str(bag), rec)
    out = capsys.readouterr().out
    assert out.startswith(f"note: {bag} is truncated (") and f"diagnosing the {rec.n * rec.dt:.2f} s" in out, out
    assert rec.n * rec.dt < 6.0          # of the 10 s recorded


def test_negative_values_reach_their_option():
    """argparse takes '-10:-5:1' or '-1e-9' for an option ('expected one argument'); they are
    joined to the option before parsing, while '-5' (which argparse reads) and '-' are left."""
    from store_rig.cli import join_negative_values

    argv = ["sweep", "c", "--u", "-10:-5:1", "--theta0", "-5", "-3", "--tol", "-1e-9", "--f", "-", "--g", "-abc",
            "--w", "-5,-3"]
    assert join_negative_values(argv) == ["sweep", "c", "--u=-10:-5:1", "--theta0", "-5", "-3", "--tol=-1e-9",
                                          "--f", "-", "--g", "-abc", "--w=-5,-3"]

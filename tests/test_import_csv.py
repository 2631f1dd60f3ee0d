"""store-rig import-csv: a DAQ export becomes a bag the diagnosis reads; bad files and
mismatched conditions are refused with a message naming the row or column."""
from __future__ import annotations

import csv
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from store_rig import cli
from store_rig.mismatch import suite as SU
from store_rig.mismatch.bagio import read_recording
from store_rig.mismatch.diagnose import diagnose
from store_rig.model.config import load_run
from store_rig.offline.csv_format import CsvError
from store_rig.offline.csv_import import conditions, import_csv, read_csv

RIG = os.path.join(SU.CONFIG_DIR, "rig_identification.yaml")


def _write(path, header, rows):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        if header is not None:
            w.writerow(header)
        w.writerows(rows)
    return str(path)


def _good_rows(n=2000, dt=1 / 800):
    t = np.arange(n) * dt
    return [[f"{ti:.7f}", f"{1e-3 * math.sin(27 * ti):.9g}", f"{0.017 * math.sin(27 * ti):.9g}", "x"] for ti in t]


@pytest.fixture
def good(tmp_path):
    return _write(tmp_path / "run.csv", ["t", "h", "alpha_g", "comment"], _good_rows())


def test_good_csv_becomes_a_bag(good, tmp_path, capsys):
    out = tmp_path / "bag"
    rc = cli.main(["import-csv", good, "--airspeed", "25.7", "--theta0", "0", "--mode", "plunge",
                   "--config", RIG, "-o", str(out)])
    assert rc == 0
    msg = capsys.readouterr().out
    assert "2000 rows at 800 Hz" in msg and "ignored: comment" in msg
    rec = read_recording(str(out))
    assert rec.conditions["dof_mode"] == "plunge_only" and rec.conditions["airspeed"] == 25.7
    assert rec.dt == pytest.approx(1 / 800)
    h = np.array([float(r[1]) for r in _good_rows()])
    np.testing.assert_allclose(rec.channels["rvdt_plunge"], h, rtol=0, atol=1e-15)
    q = 0.5 * 1.225 * 25.7 ** 2
    ag = np.array([float(r[2]) for r in _good_rows()])
    np.testing.assert_allclose(rec.channels["gust_probe"], 2.0 * q * ag, rtol=1e-12)


def test_sidecar_conditions_and_their_mismatch(good, tmp_path):
    side = os.path.splitext(good)[0] + ".yaml"
    with open(side, "w") as fh:
        fh.write("airspeed: 25.7\ntheta0: 0.0\nmode: plunge\n")
    c = conditions(good)
    assert (c.airspeed, c.theta0_deg, c.mode) == (25.7, 0.0, "plunge")
    assert c.sources["airspeed"] == side
    with pytest.raises(CsvError, match="mismatched conditions: airspeed is 20.0 on the command line but 25.7"):
        conditions(good, airspeed=20.0)
    with pytest.raises(CsvError, match="mismatched conditions: mode"):
        conditions(good, mode="pitch")


@pytest.mark.parametrize("header,mutate,pattern", [
    (["h", "alpha_g"], None, "required column 't'"),
    (None, None, "header row is missing"),
    (["t", "h", "alpha_g"], ("t", 700, lambda v: "0.5"), r"line 702 \(row 701\): t = 0.5 s does not increase"),
    (["t", "h", "alpha_g"], ("h", 41, lambda v: "nan"), r"line 43 \(row 42\): column 'h' is nan"),
    (["t", "h", "alpha_g"], ("alpha_g", 9, lambda v: "1.2.3"), r"line 11 \(row 10\): column 'alpha_g': '1.2.3' is not a number"),
    (["t", "h", "alpha_g"], ("h", 5, lambda v: ""), r"line 7 \(row 6\): column 'h' is empty"),
    (["t", "h", "alpha_g"], ("h", "all", lambda v: str(float(v) * 1000)), "column 'h'.*looks like mm"),
    (["t", "h", "alpha_g"], ("alpha_g", "all", lambda v: str(math.degrees(float(v)))), "column 'alpha_g'.*looks like deg"),
    (["t", "h", "alpha_g"], ("t", 1000, lambda v: str(float(v) + 0.0004)), "time step .* differs"),
])
def test_bad_csv_is_refused_naming_row_or_column(tmp_path, header, mutate, pattern):
    rows = [r[:3] for r in _good_rows()]
    cols = ["t", "h", "alpha_g"]
    if mutate is not None:
        col, row, fn = mutate
        j = cols.index(col)
        for i in (range(len(rows)) if row == "all" else [row]):
            rows[i][j] = fn(rows[i][j])
    if header is not None and "t" not in header:
        rows = [r[1:] for r in rows]
    path = _write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(CsvError, match=pattern):
        read_csv(path)


def test_phi_in_degrees_and_missing_column_for_the_mode(tmp_path):
    t = np.arange(1000) / 800
    rows = [[f"{a:.7f}", f"{math.degrees(0.01 * math.sin(38 * a)) * 100:.6g}", "0.01"] for a in t]
    p = _write(tmp_path / "deg.csv", ["t", "phi", "alpha_g"], rows)
    with pytest.raises(CsvError, match="column 'phi'.*looks like deg"):
        read_csv(p)
    p = _write(tmp_path / "nophi.csv", ["t", "h", "alpha_g"], [r[:3] for r in _good_rows()])
    with pytest.raises(CsvError, match="mode pitch needs column\\(s\\) phi"):
        import_csv(p, str(tmp_path / "b"), RIG, 25.7, 0.0, "pitch")


def test_cli_exit_code_and_message(tmp_path):
    p = _write(tmp_path / "x.csv", ["t", "h", "alpha_g"], [["0", "0", "0"], ["0.001", "nan", "0"], ["0.002", "0", "0"]])
    r = subprocess.run([sys.executable, "-m", "store_rig.cli", "import-csv", p, "--airspeed", "25.7",
                        "--theta0", "0", "--mode", "plunge", "--config", RIG, "-o", str(tmp_path / "b")],
                       capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert r.returncode == 2
    assert "line 3 (row 2): column 'h' is nan" in r.stderr
    assert not (tmp_path / "b").exists()


def test_imported_csv_is_diagnosed(tmp_path):
    """A DAQ export of the concealed-friction recording, through CSV and a bag, is diagnosed
    as the recording itself is."""
    gen = SU.generate(SU.case("pitch_friction"), str(tmp_path))
    rec = gen.recording
    q = 0.5 * 1.225 * 25.7 ** 2
    t = rec.t
    rows = zip(t, rec.channels["rvdt_pitch"], rec.channels["accel_pitch"], rec.channels["gust_probe"] / (2.0 * q))
    path = _write(tmp_path / "daq.csv", ["t", "phi", "phi_ddot", "alpha_g", "temperature"],
                  ([f"{a:.9f}", f"{b:.17g}", f"{c:.17g}", f"{d:.17g}", "21.5"] for a, b, c, d in rows))
    import_csv(path, str(tmp_path / "bag"), RIG, 25.7, 0.0, "pitch")
    d = diagnose(read_recording(str(tmp_path / "bag")), load_run(gen.model_path))
    assert d.findings and d.findings[0].effect.name == "pitch_coulomb_friction", d.verdict
    v, e, _ = d.findings[0].parameters["friction_torque"]
    assert abs(v - gen.truth["value"]) < 0.25 * gen.truth["value"]

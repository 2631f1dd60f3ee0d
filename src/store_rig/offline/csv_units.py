"""Unit checks of an imported DAQ record against the rig's physics.

The magnitude limits of :mod:`store_rig.offline.csv_import` catch a unit mistake only when it makes a
value impossible; pitch in degrees with a peak of 0.5 deg, or time in milliseconds, pass
them.  Three checks use what the rig is instead, each on the record's strongest spectral
line (Hann-windowed FFT of the detrended column, the bin of the largest magnitude):

1. time base: the sample rate must exceed twice the highest mode of the nominal model at the
   run's airspeed, and the displacements' dominant frequency must not sit a factor of about
   1e3 or 1e6 below the model's modes (``t`` in ms or us);
2. accelerometer against displacement: ``a = -w^2 x`` at the displacement's dominant
   frequency, so ``|A| / (w^2 |X|)`` is 1 for consistent units (within
   :data:`ACCEL_TOL`, which covers the leakage of a short record and the accelerometers'
   low-pass);
3. gust against response: ``|X| / |A_g|`` at the gust's line against the nominal model's
   gust transfer function (:func:`store_rig.mismatch.model.gust_transfer`); a model that
   differs from the rig (the reason to record) moves this ratio by far less than the
   factor 57.3 of degrees or 1000 of millimetres (:data:`GUST_TOL`).

A ratio outside its tolerance is refused naming the column, the measured factor, the unit it
matches (:data:`store_rig.offline.csv_format.DECLARABLE`) and how to declare it in the header.
A check is skipped when its line is not clear of the noise (:data:`LINE_SNR`) or the record
is too short to resolve it (:data:`MIN_CYCLES`).
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .csv_format import DECLARABLE, CsvError

if TYPE_CHECKING:
    from ..mismatch.model import Linear, ModelSpec
    from .csv_format import CsvData

ACCEL_TOL = 2.0        # factor allowed between |A| and w^2 |X|
GUST_TOL = 3.0         # factor allowed between the measured and the modelled gust response
LINE_SNR = 10.0        # a line must be this many times the median spectral magnitude
MIN_CYCLES = 4         # periods of a line the record must hold for its ratio to be read
TIME_FACTORS = {"ms": 1e3, "us": 1e6}
DISPLACEMENT_OF = {"h_ddot": "h", "phi_ddot": "phi"}
#: displacement columns of the DOFs that move in each mode (a locked DOF's column is noise)
MOVING = {"plunge_only": ("h",), "pitch_only": ("phi",), "coupled": ("h", "phi")}


class UnitError(CsvError):
    """A column's unit contradicts the rig's physics."""


def _spectrum(x: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies (Hz) and the Hann-windowed FFT of ``x`` with its linear trend removed."""
    n = len(x)
    k = np.arange(n)
    x = x - np.polyval(np.polyfit(k, x, 1), k)
    return np.fft.rfftfreq(n, dt), np.fft.rfft(x * np.hanning(n))


def _line(X: np.ndarray) -> int | None:
    """Bin of the strongest line above DC if it stands :data:`LINE_SNR` above the median
    and the record holds at least :data:`MIN_CYCLES` of its periods (bin k = k cycles)."""
    mag = np.abs(X[MIN_CYCLES:])
    if mag.size < 4:
        return None
    k = int(np.argmax(mag))
    return k + MIN_CYCLES if mag[k] > LINE_SNR * np.median(mag) else None


def _declare(column: str, unit: str) -> str:
    return f"it looks like {unit}: declare it in the header as '{column}[{unit}]'"


def _nearest_unit(ratio: float, candidates: list) -> tuple | None:
    """The (column, unit, ratio) whose ratio is within 1.5x of ``ratio``, else None."""
    best = min(candidates, key=lambda c: abs(math.log(ratio / c[2])), default=None)
    if best is None or abs(math.log(ratio / best[2])) > math.log(1.5):
        return None
    return best


def _candidates(data: CsvData, numerator: str, denominator: str) -> list:
    """(column, unit, ratio the unit would give) for a ratio numerator / denominator of
    columns whose unit the header did not declare: a column in unit u (SI factor F) reads
    1/F times its SI value."""
    out = []
    for col, sign in ((numerator, -1), (denominator, 1)):
        if col in data.units:
            continue
        for unit, factor in DECLARABLE[col].items():
            if factor != 1.0:
                out.append((col, unit, factor ** sign))
    return out


def _refuse(data: CsvData, columns: tuple, what: str, ratio: float, candidates: list) -> None:
    """Raise :class:`UnitError` naming the column the ratio points at, or both columns."""
    best = _nearest_unit(ratio, candidates)
    names = f"'{best[0]}'" if best else " or ".join(f"'{c}'" for c in columns)
    advice = _declare(best[0], best[1]) if best else "check the columns' units"
    raise UnitError(f"{data.path}: column {names}: {what} is {ratio:.4g} times what the rig's physics "
                    f"gives; {advice}")


def check_time_base(data: CsvData, mode_freqs: list, moving: tuple) -> None:
    """Sample rate and dominant displacement frequency against the model's modes (Hz)."""
    fs = 1.0 / data.dt
    top = max(mode_freqs)
    if fs <= 2.0 * top and "t" not in data.units:
        unit = next((u for u, f in TIME_FACTORS.items() if fs * f >= 4.0 * top), None)
        advice = _declare("t", unit) if unit else "check the column's unit"
        raise UnitError(f"{data.path}: column 't': sample rate {fs:.4g} Hz is not above twice the rig's highest "
                        f"mode ({top:.3g} Hz at this airspeed); {advice}")
    for col in moving:
        if col not in data.columns or "t" in data.units:
            continue
        f, X = _spectrum(data.columns[col], data.dt)
        k = _line(X)
        if k is None:
            continue
        nearest = min(mode_freqs, key=lambda m: abs(math.log(m / f[k])))
        ratio = nearest / f[k]
        for unit, factor in TIME_FACTORS.items():
            if abs(math.log(ratio / factor)) < math.log(2.0):
                raise UnitError(f"{data.path}: column 't': the dominant frequency of '{col}', {f[k]:.4g} Hz, is "
                                f"{ratio:.4g} times below the rig's nearest mode ({nearest:.3g} Hz); "
                                + _declare("t", unit))


def check_accelerations(data: CsvData, moving: tuple) -> None:
    """Each accelerometer column against its displacement: ``|A| = w^2 |X|`` at X's line."""
    for acc, disp in DISPLACEMENT_OF.items():
        if disp not in moving or acc not in data.columns or disp not in data.columns:
            continue
        f, X = _spectrum(data.columns[disp], data.dt)
        k = _line(X)
        if k is None:
            continue
        _, A = _spectrum(data.columns[acc], data.dt)
        ratio = abs(A[k]) / ((2 * math.pi * f[k]) ** 2 * abs(X[k]))
        if not 1.0 / ACCEL_TOL <= ratio <= ACCEL_TOL:
            _refuse(data, (disp, acc), f"|{acc}| / (w^2 |{disp}|) at {f[k]:.4g} Hz", ratio,
                    _candidates(data, acc, disp))


def check_gust_response(data: CsvData, spec: ModelSpec, lin: Linear, channel_of: dict, moving: tuple) -> None:
    """Each displacement's response at the gust's line against the nominal model's."""
    from ..mismatch.model import gust_transfer

    f, G = _spectrum(data.columns["alpha_g"], data.dt)
    k = _line(G)
    if k is None:
        return
    for col in moving:
        if col not in data.columns:
            continue
        _, Y = _spectrum(data.columns[col], data.dt)
        mag = np.abs(Y[MIN_CYCLES:])
        if abs(Y[k]) <= LINE_SNR * np.median(mag):
            continue
        model = abs(gust_transfer(spec, lin, np.array([f[k]]), data.dt, [channel_of[col]])[channel_of[col]][0])
        if model <= 0:
            continue
        ratio = abs(Y[k]) / abs(G[k]) / model
        if not 1.0 / GUST_TOL <= ratio <= GUST_TOL:
            _refuse(data, (col, "alpha_g"), f"the response of '{col}' to the measured gust at {f[k]:.4g} Hz",
                    ratio, _candidates(data, col, "alpha_g"))


def check(data: CsvData, cfg: dict, channel_of: dict) -> None:
    """All checks for a record (:class:`~store_rig.offline.csv_format.CsvData`, SI columns) and the
    validated configuration of its run (conditions applied); raises :class:`UnitError`."""
    from ..mismatch.model import linearisation, modes, nominal_spec

    spec = nominal_spec(cfg)
    lin = linearisation(spec, cfg["run"]["airspeed"])
    st = cfg["rig"]["published"]["structure"]
    freqs = [f for f, _ in modes(lin) if f > 0] or [st["f_h"], st["f_phi"]]
    moving = MOVING[cfg["run"]["dof_mode"]]
    check_time_base(data, freqs, moving)
    check_accelerations(data, moving)
    check_gust_response(data, spec, lin, channel_of, moving)

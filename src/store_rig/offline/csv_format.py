"""The DAQ export format :mod:`.csv_import` reads: the columns a record may have, their SI
units and the units a header may declare, the magnitudes beyond which a column is not a
reading of this rig, a record as read (:class:`CsvData`), and the error a file that is not
usable raises.  :mod:`.csv_units` checks a record against the same tables.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import UserError

MODES = {"plunge": "plunge_only", "pitch": "pitch_only", "coupled": "coupled"}
REQUIRED = {"plunge": ("h", "alpha_g"), "pitch": ("phi", "alpha_g"), "coupled": ("h", "phi", "alpha_g")}
KNOWN = ("t", "h", "phi", "alpha_g", "h_ddot", "phi_ddot")
CHANNEL_OF = {"h": "rvdt_plunge", "phi": "rvdt_pitch", "h_ddot": "accel_plunge", "phi_ddot": "accel_pitch"}
UNITS = {"t": "s", "h": "m", "phi": "rad", "alpha_g": "rad", "h_ddot": "m/s^2", "phi_ddot": "rad/s^2"}

#: |value| (SI) beyond which a column is not a reading of this rig, with the unit it then
#: likely is in (the rig's motion is far smaller: amplitude stops at 10 deg, leaf-spring
#: plunge of a few mm in the identification runs and up to 6.2 cm in the flutter
#: configuration's limit cycles (docs/mismatch.md, dynamic stall), gust angle about 1 deg;
#: accelerometers of a few g)
LIMITS = {"phi": (0.6, "deg"), "alpha_g": (0.3, "deg"), "h": (0.1, "mm"),
          "h_ddot": (1.0e3, ""), "phi_ddot": (1.0e4, "")}
#: units a header may declare, ``name[unit]`` (e.g. ``phi[deg]``), with their factor to SI
DECLARABLE = {
    "t": {"s": 1.0, "ms": 1e-3, "us": 1e-6},
    "h": {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6},
    "phi": {"rad": 1.0, "mrad": 1e-3, "deg": math.pi / 180},
    "alpha_g": {"rad": 1.0, "mrad": 1e-3, "deg": math.pi / 180},
    "h_ddot": {"m/s^2": 1.0, "mm/s^2": 1e-3, "g": 9.80665},
    "phi_ddot": {"rad/s^2": 1.0, "deg/s^2": math.pi / 180},
}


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
    units: dict = field(default_factory=dict)      # column -> unit its header declared (converted to SI)

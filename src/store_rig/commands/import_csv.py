"""``store-rig import-csv <file.csv> ... -o <bag>``: a DAQ export as a bag of the suite's topics.

Conditions (airspeed m/s, theta0 deg, mode plunge|pitch|coupled) come from the options or a
YAML sidecar ``<file>.yaml`` with the same keys; both given and different is an error.  The
rig file gives the probe calibration and air density.  See :mod:`store_rig.offline.csv_import` for
the columns and checks.  Exit status 0 on success, 2 with a message naming the row or
column on bad input.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "import-csv", help="import a DAQ CSV export (t, h, phi, alpha_g, ...) as a bag",
        description="Check a CSV export (header row; t [s] strictly increasing and uniform; h [m], phi [rad], "
                    "alpha_g [rad]; optional h_ddot [m/s^2], phi_ddot [rad/s^2]; other columns ignored; a column in "
                    "another unit declared in the header, e.g. phi[deg], h[mm], t[ms]; units checked against the "
                    "rig's physics) and write it as a bag with /sensors/* and /store_plant/conditions.")
    p.add_argument("csv", help="CSV file")
    p.add_argument("--airspeed", type=float, help="tunnel airspeed u, m/s")
    p.add_argument("--theta0", type=float, help="initial pitch angle theta0, deg")
    p.add_argument("--mode", choices=("plunge", "pitch", "coupled"), help="DOF mode of the run")
    p.add_argument("--config", required=True, metavar="RIG.yaml",
                   help="rig file (e.g. config/rig_identification.yaml) or run file")
    p.add_argument("-o", "--output", required=True, metavar="BAG", help="bag folder to create")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag at BAG")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..offline.csv_import import import_csv

    info = import_csv(args.csv, args.output, args.config, args.airspeed, args.theta0, args.mode,
                      overwrite=args.overwrite)
    c = info["conditions"]
    print(f"{args.csv}: {info['rows']} rows at {1 / info['dt']:.6g} Hz -> {info['bag']} "
          f"({', '.join(info['channels'])}); u = {c['airspeed']:g} m/s, theta0 = {c['theta0_deg']:g} deg, "
          f"mode {c['mode']}")
    if info["ignored"]:
        print(f"columns kept in the file but ignored: {', '.join(info['ignored'])}")
    return 0

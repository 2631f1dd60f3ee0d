"""``store-rig``: the one command-line entry point of the suite.

Each subcommand lives in :mod:`store_rig.commands.<name>` and registers itself through
``add_parser(subparsers)``; the chosen handler returns the process exit code.  Errors a user
can act on (:class:`~store_rig.config.ConfigError`, :class:`UserError`) are printed as one
line on stderr with exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from .errors import UserError

#: subcommand modules under store_rig.commands, in the order shown by --help
COMMANDS = [
    "flutter",
    "sweep",
    "report_stability",
    "launch",
    "demo",
    "record",
    "play",
    "info",
    "analyze",
    "diagnose",
    "import_csv",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="store-rig",
        description="Duke external-store aeroelastic rig emulator: run, record, replay, analyse.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"store_rig.commands.{name}").add_parser(sub)
    return parser


def main(argv=None) -> int:
    from .ros.host import process_setup

    process_setup()
    parser = build_parser()
    args = parser.parse_args(argv)
    from .config import ConfigError

    try:
        return int(args.func(args) or 0)
    except (ConfigError, UserError) as exc:
        print(f"store-rig {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

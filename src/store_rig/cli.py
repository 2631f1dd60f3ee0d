"""``store-rig``: the one command-line entry point of the suite.

Each subcommand lives in :mod:`store_rig.commands.<name>` and registers itself through
``add_parser(subparsers)``; the chosen handler returns the process exit code.  Errors a user
can act on (:class:`~store_rig.model.config.ConfigError`, :class:`UserError`) are printed as one
line on stderr with exit code 2; a file that cannot be used (:class:`OSError`) as one line
with exit code 1; a closed stdout (``store-rig info BAG | head``) ends the command quietly
with 141, as SIGPIPE ends a Unix tool.
"""
from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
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
    "design_test",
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


#: what argparse itself reads as a negative number (``-5``, ``-.5``); other values that start
#: with '-' it takes for an option
_ARGPARSE_NEGATIVE = re.compile(r"^-\d+$|^-\d*\.\d+$")


def _negative_value(tok: str) -> bool:
    """A number, range or list that starts with '-' (``-1e-9``, ``-10:-5:1``, ``-5,-3``) and
    that argparse would not read as a value."""
    if not tok.startswith("-") or tok.startswith("--") or _ARGPARSE_NEGATIVE.match(tok):
        return False
    parts = [p for p in re.split("[:,]", tok) if p]
    try:
        return bool(parts) and all(isinstance(float(p), float) for p in parts)
    except ValueError:
        return False


def join_negative_values(argv: list[str]) -> list[str]:
    """``--opt -10:-5:1`` as ``--opt=-10:-5:1``, so that argparse reads it as the option's value."""
    out: list[str] = []
    for tok in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and _negative_value(tok):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    from .ros.host import process_setup

    process_setup()
    parser = build_parser()
    args = parser.parse_args(join_negative_values(sys.argv[1:] if argv is None else list(argv)))
    from .model.config import ConfigError

    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()          # a closed pipe shows here, not at exit
        return rc
    except (ConfigError, UserError) as exc:
        print(f"store-rig {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader of stdout went away (``store-rig info BAG | head``): stop quietly, as a
        # Unix tool ended by SIGPIPE does; stdout goes to /dev/null so the exit flush is silent
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except OSError as exc:   # a file the command was pointed at cannot be used
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"store-rig {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())

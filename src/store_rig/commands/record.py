"""``store-rig record``: run the recorder node in this process until Ctrl-C (or --duration).

With ``--config RUN.yaml`` the run file is validated first (a bad file stops here, exit 2),
its validated tree is stored in the bag (``store_rig.run_config``) and its ``run.mode``,
``run.bag`` and ``run.topics`` are the defaults of ``--mode``, ``-o`` and ``--topics``; in
sim_time mode the recorder is a lockstep participant on the streams that run publishes.
On exit the bag's ``info`` report is printed.
"""
from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "record", help="record topics to a rosbag2-compatible MCAP bag",
        description="Record topics (all discovered by default) to a bag folder until Ctrl-C, "
                    "SIGTERM or --duration; the bag is closed and indexed on exit.")
    p.add_argument("-o", "--output", help="bag folder to create (default: run.bag of --config, "
                                          "else bags/recording_<date>_<time>)")
    p.add_argument("-t", "--topics", nargs="+", metavar="TOPIC", help="topics to record (default: all)")
    p.add_argument("--exclude", nargs="+", metavar="TOPIC",
                   help="topics not recorded when recording all (default: /rosout /parameter_events)")
    p.add_argument("--mode", choices=("real_time", "sim_time"),
                   help="sim_time: reliable streams, lockstep participant, use_sim_time (default: "
                        "run.mode of --config, else real_time)")
    p.add_argument("--config", metavar="RUN.yaml", help="run configuration to validate and store in the bag")
    p.add_argument("--duration", type=float, default=0.0, metavar="S",
                   help="stop after S seconds of wall time (default: until Ctrl-C)")
    p.add_argument("--chunk-size", type=int, default=256 * 1024, metavar="BYTES")
    p.add_argument("--flush-period", type=float, default=0.5, metavar="S",
                   help="close a chunk at least this often (bounds the loss on a crash)")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    p.set_defaults(func=run)


#: bounds of the options that size the recorder's buffers and timers
CHUNK_BYTES = (1024, 64 * 1024 * 1024)
FLUSH_PERIOD_S = (0.01, 3600.0)


def check_args(args: argparse.Namespace) -> None:
    """Refuse option values the recorder cannot honour, before anything starts."""
    import math

    from ..errors import UserError

    if not (math.isfinite(args.duration) and args.duration >= 0):
        raise UserError(f"--duration {args.duration}: must be a finite number >= 0")
    lo: float
    hi: float
    lo, hi = CHUNK_BYTES
    if not lo <= args.chunk_size <= hi:
        raise UserError(f"--chunk-size {args.chunk_size}: must be within {lo}..{hi} bytes (a chunk is held in memory)")
    lo, hi = FLUSH_PERIOD_S
    if not lo <= args.flush_period <= hi:
        raise UserError(f"--flush-period {args.flush_period}: must be within {lo:g}..{hi:g} s")


def run(args: argparse.Namespace) -> int:

    overrides: dict = {}
    mode, bag = args.mode, args.output
    if args.config:
        from ..model.config import load_run

        cfg = load_run(args.config)           # a bad run file stops here (exit 2), nothing made
        overrides["run_config"] = os.path.abspath(args.config)
        mode = mode or cfg["run"]["mode"]
        bag = bag or cfg["run"]["bag"] or os.path.join(
            "bags", f"{cfg['run']['name']}_{time.strftime('%Y%m%d_%H%M%S')}")
    mode = mode or "real_time"
    bag = bag or os.path.join("bags", time.strftime("recording_%Y%m%d_%H%M%S"))
    check_args(args)
    overrides.update({"bag": bag, "mode": mode, "duration": float(args.duration),
                      "chunk_size": int(args.chunk_size), "flush_period": float(args.flush_period),
                      "compression": args.compression, "overwrite": bool(args.overwrite)})
    if args.topics:
        overrides["topics"] = list(args.topics)
    if args.exclude:
        overrides["exclude_topics"] = list(args.exclude)
    if mode == "sim_time":
        overrides["use_sim_time"] = True
    from ..nodes.recorder import run as run_recorder

    rc = run_recorder(overrides, args=[])
    if rc == 2:
        return 2
    from ..bag.info import bag_info, format_info

    if os.path.isdir(bag):
        print(format_info(bag_info(bag)))
    return rc

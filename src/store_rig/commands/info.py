"""``store-rig info <bag>``: topics, counts, rates, duration and integrity of a bag.

``--recover NEW_BAG`` copies what is readable (every intact chunk, also after a damaged one)
into a new closed, indexed bag and prints exactly what was lost.

Exit status: 0 for a readable bag (intact, truncated or damaged: the report says which;
``--strict`` makes anything but an intact bag exit 1), 2 when the path is missing, is not a
bag, or the recovery cannot be written.
"""
from __future__ import annotations

import json
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "info", help="show a bag's topics, counts, rates, duration and integrity",
        description="Inspect a rosbag2 bag (folder with metadata.yaml and one or more .mcap or .db3 "
                    "files, any metadata version) or one storage file. Every chunk is read and "
                    "CRC-checked; a file without footer/summary (killed recorder) is read up to its "
                    "last complete chunk and reported as truncated, a chunk that fails its CRC check "
                    "is reported as damaged.")
    p.add_argument("bag", help="bag folder, its metadata.yaml, or an .mcap/.db3 file")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 unless the bag is intact (integrity ok)")
    p.add_argument("--recover", metavar="NEW_BAG",
                   help="copy every readable message into a new closed, indexed bag NEW_BAG and "
                        "report what was lost (a killed recorder's bag, a damaged chunk)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag.info import bag_info, format_info

    info = bag_info(args.bag, progress=not args.json)
    if args.json:
        print(json.dumps(info.as_dict(), indent=2))
    else:
        print(format_info(info))
    if args.recover:
        from ..bag.recover import recover

        report = recover(args.bag, args.recover).report()
        print(report, file=sys.stderr if args.json else sys.stdout)
    if args.strict and info.integrity != "ok":
        return 1
    return 0

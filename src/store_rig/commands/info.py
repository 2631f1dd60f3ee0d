"""``store-rig info <bag>``: topics, counts, rates, duration and integrity of a bag.

``--recover NEW_BAG`` copies what is readable into a new closed, indexed bag.

Exit status: 0 for a readable bag (intact, or truncated with its complete chunks recovered;
``--strict`` makes a truncated or inconsistent bag exit 1), 2 when the path is missing or is
not a bag.
"""
from __future__ import annotations

import json


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "info", help="show a bag's topics, counts, rates, duration and integrity",
        description="Inspect a bag folder (metadata.yaml + .mcap) or a bare .mcap file. Every chunk "
                    "is read and CRC-checked; a file without footer/summary (killed recorder) is "
                    "read up to its last complete chunk and reported as truncated.")
    p.add_argument("bag", help="bag folder, its metadata.yaml, or an .mcap file")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 unless the bag is intact (integrity ok)")
    p.add_argument("--recover", metavar="NEW_BAG",
                   help="copy every readable message into a new closed, indexed bag NEW_BAG "
                        "(for a truncated bag: what a killed recorder left)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..bag.info import bag_info, format_info

    info = bag_info(args.bag, progress=not args.json)
    if args.json:
        print(json.dumps(info.as_dict(), indent=2))
    else:
        print(format_info(info))
    if args.recover:
        from ..bag.reader import recover

        n = recover(args.bag, args.recover)
        print(f"recovered {n} messages into {args.recover}")
    if args.strict and info.integrity != "ok":
        return 1
    return 0

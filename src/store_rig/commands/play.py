"""``store-rig play <bag>``: replay a bag onto its topics (recorded QoS), publishing /clock."""
from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "play", help="replay a bag at recorded timing, a rate factor, or as fast as possible",
        description="Replay a bag's messages in log-time order with the recorded QoS, publishing "
                    "/clock from the recorded times. As fast as possible, use --lockstep NODE ... "
                    "so that slow subscribers lose nothing. Topics whose message type is not "
                    "installed here are named and skipped; a damaged chunk stops the replay "
                    "with one error line.")
    p.add_argument("bag", help="bag folder (any rosbag2 layout: split, .mcap or .db3) or one storage file")
    p.add_argument("-r", "--rate", type=float, default=1.0,
                   help="speed factor on recorded timing; 0 = as fast as possible (default 1)")
    p.add_argument("--fast", action="store_true", help="as fast as possible (same as --rate 0)")
    p.add_argument("-t", "--topics", nargs="+", metavar="TOPIC", help="topics to replay (default: all)")
    p.add_argument("--exclude", nargs="+", metavar="TOPIC",
                   help="recorded topics not replayed (default: /clock /lockstep/ack /rosout "
                        "/parameter_events)")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    p.add_argument("--lockstep", nargs="+", metavar="NODE",
                   help="lockstep participants (fully qualified node names) to wait for")
    p.add_argument("--lockstep-topics", nargs="+", metavar="TOPIC",
                   help="topics gated by lockstep (default: the suite's stream topics)")
    p.add_argument("--window", type=int, default=8, help="lockstep window in messages per topic")
    p.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                   help="wait until every replayed topic has N matched subscribers")
    p.add_argument("--wait-timeout", type=float, default=30.0, metavar="S")
    p.add_argument("--delay", type=float, default=0.0, metavar="S", help="wait S seconds before playing")
    p.add_argument("--qos-depth", type=int, default=1000)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..bag.reader import BagReader
    from ..errors import UserError

    if args.rate < 0:
        raise UserError(f"--rate {args.rate}: must be >= 0 (0: as fast as possible)")
    BagReader(args.bag)  # a missing path or non-bag stops here with a clear message
    overrides = {
        "bag": args.bag, "rate": 0.0 if args.fast else float(args.rate),
        "clock": not args.no_clock, "lockstep_window": int(args.window),
        "wait_for_subscribers": int(args.wait_subscribers), "wait_timeout": float(args.wait_timeout),
        "delay": float(args.delay),
        "qos_depth": int(args.qos_depth),
    }
    if args.topics:
        overrides["topics"] = list(args.topics)
    if args.exclude:
        overrides["exclude_topics"] = list(args.exclude)
    if args.lockstep:
        overrides["lockstep_participants"] = list(args.lockstep)
    if args.lockstep_topics:
        overrides["lockstep_topics"] = list(args.lockstep_topics)
    from ..nodes.player import run as run_player

    return run_player(overrides, args=[])

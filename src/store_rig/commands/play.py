"""``store-rig play <bag>``: replay a bag onto its topics (recorded QoS), publishing /clock."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

    from ..bag.reader import BagReader


def add_parser(subparsers: argparse._SubParsersAction) -> None:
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
    p.add_argument("--live", action="store_true",
                   help="serve the bag to Foxglove / Lichtblick (Foxglove WebSocket protocol) as store-rig launch "
                        "--live serves a run, at the recorded timing (--rate, --fast) instead of replaying it on "
                        "ROS topics; --wait-subscribers N waits for N client subscriptions first")
    p.add_argument("--live-host", default="127.0.0.1", metavar="ADDR", help="address of the live view "
                                                                             "(default 127.0.0.1)")
    p.add_argument("--live-port", type=int, default=8765, metavar="PORT", help="port of the live view (default 8765)")
    p.add_argument("--live-linger", type=float, default=2.0, metavar="S",
                   help="--live: seconds the server stays up after the last message, so that a client behind "
                        "the replay (--fast) still receives what is queued for it (default 2)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag.reader import BagReader
    from ..errors import UserError

    if args.rate < 0:
        raise UserError(f"--rate {args.rate}: must be >= 0 (0: as fast as possible)")
    reader = BagReader(args.bag)  # a missing path or non-bag stops here with a clear message
    if args.live:
        return _serve_live(reader, args)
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


def _serve_live(reader: BagReader, args: argparse.Namespace) -> int:
    import time

    from ..errors import UserError
    from ..monitor.live_view import LiveServer
    from ..offline.live_replay import bag_channels, serve_bag, wait_for_clients

    if not args.live_linger >= 0:
        raise UserError(f"--live-linger {args.live_linger:g}: must be >= 0 s")
    live = LiveServer(args.live_host, args.live_port, name=f"store_rig play {args.bag}", topics=bag_channels(reader))
    try:
        print(f"store-rig play: serving {args.bag} on {live.url}", flush=True)
        if args.wait_subscribers:
            wait_for_clients(live, args.wait_subscribers, args.wait_timeout)
        if args.delay:
            time.sleep(args.delay)
        n = serve_bag(reader, live, 0.0 if args.fast else float(args.rate))
        # what the server still holds for a slow client goes out before it stops
        time.sleep(args.live_linger)
        print(f"store-rig play: {n} messages served", flush=True)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        live.stop()

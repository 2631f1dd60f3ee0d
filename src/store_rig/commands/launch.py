"""``store-rig launch <run.yaml>``: run the node suite for one run file (see :mod:`store_rig.suite.runner`)."""
from __future__ import annotations

import argparse
from typing import Iterable

from ..ros.names import is_node_name


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "launch", help="start the node suite for a run file, watch it, stop it cleanly",
        description="Validate the run file (nothing starts if it is wrong), start gust_generator, store_plant, "
                    "sensor_emulator, the live online_identifier and lco_detector (and the recorder, the "
                    "campaign) as processes, show them and the run's progress, and stop everything at the end "
                    "of the run or on Ctrl-C (the recorder last).")
    p.add_argument("run_file", help="run configuration, e.g. config/runs/identification_lift.yaml, or the name of "
                                    "an installed run (share/store_rig/config/runs), e.g. identification_lift")
    p.add_argument("--composed", action="store_true", help="all nodes in this one process, on one executor")
    p.add_argument("--duration", type=float, metavar="S", help="override run.duration, s")
    p.add_argument("--mode", choices=("sim_time", "real_time"), help="override run.mode")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--identifier", action=argparse.BooleanOptionalAction, default=True,
                   help="start the live online_identifier (default: yes)")
    p.add_argument("--detector", action=argparse.BooleanOptionalAction, default=True,
                   help="start the live lco_detector (default: yes)")
    p.add_argument("--campaign", action=argparse.BooleanOptionalAction, default=False,
                   help="start the flutter campaign, which climbs from the run's airspeed and backs off on an LCO alarm "
                        "(default: no)")
    p.add_argument("--live", action="store_true",
                   help="serve the run to Foxglove / Lichtblick (Foxglove WebSocket protocol): its topics, plots of "
                        "the response, LCO status, coefficients and flutter margin, and steering (gust, airspeed, "
                        "back-off); layout: config/foxglove/store_rig.json")
    p.add_argument("--live-host", metavar="ADDR", help="address the live view listens on (default 127.0.0.1; "
                                                      "0.0.0.0 for every interface)")
    p.add_argument("--live-port", type=int, metavar="PORT", help="port of the live view (default 8765)")
    p.add_argument("--live-process", action="store_true",
                   help="run the live view in a process of its own (by default it runs in the sensor_emulator's "
                        "process, where every stream it serves already is: cheaper for the run)")
    p.add_argument("--bag", metavar="DIR", help="bag folder to record to (default: run.bag or bags/<name>_<time>)")
    p.add_argument("--namespace", metavar="NS",
                   help="ROS namespace of the run's nodes, topics and /clock (default: /<run id>, unique per run, "
                        "so runs on one ROS_DOMAIN_ID never meet; '/' for the root namespace)")
    p.add_argument("--participant", action="append", default=[], metavar="NODE",
                   help="extra lockstep participant started elsewhere (a node name in the run's namespace, or "
                        "fully qualified); repeatable")
    p.add_argument("--timing-log", metavar="CSV", help="real_time: write per-block deadline/publish times here")
    p.add_argument("--realtime-priority", type=int, default=0, metavar="N",
                   help="real_time: SCHED_FIFO priority N (1-99) for the gust generator's pacing, if permitted")
    p.add_argument("--run-dir", metavar="DIR", help="folder for the parameters file and node logs")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def check_participants(names: Iterable[str]) -> None:
    """Refuse a ``--participant`` that is not a valid node name before anything starts
    (the master would otherwise wait its whole start-up timeout for a node that cannot exist)."""
    from ..errors import UserError

    for name in names:
        if not is_node_name(name):
            raise UserError(f"--participant {name!r}: not a ROS node name (letters, digits and '_', "
                            f"not starting with a digit, namespaces separated by '/', e.g. /my_ns/my_node)")


def run(args: argparse.Namespace) -> int:
    from ..suite import runner

    check_participants(args.participant)

    plan = runner.plan_run(args.run_file, duration=args.duration, mode=args.mode,
                           record=False if args.no_record else None, bag=args.bag, composed=args.composed,
                           extra_participants=args.participant, timing_log=args.timing_log, run_dir=args.run_dir,
                           realtime_priority=args.realtime_priority, identifier=args.identifier,
                           detector=args.detector, campaign=args.campaign, namespace=args.namespace,
                           live=args.live, live_host=args.live_host, live_port=args.live_port,
                           live_process=args.live_process)
    return runner.launch(plan, progress=not args.no_progress).exit_code

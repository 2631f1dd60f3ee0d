"""``store-rig launch <run.yaml>``: run the node suite for one run file (see :mod:`store_rig.runner`)."""
from __future__ import annotations


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "launch", help="start the node suite for a run file, watch it, stop it cleanly",
        description="Validate the run file (nothing starts if it is wrong), start gust_generator, store_plant, "
                    "sensor_emulator (and the recorder) as processes, show them and the run's progress, and "
                    "stop everything at the end of the run or on Ctrl-C (the recorder last).")
    p.add_argument("run_file", help="run configuration, e.g. config/runs/identification_lift.yaml")
    p.add_argument("--composed", action="store_true", help="all nodes in this one process, on one executor")
    p.add_argument("--duration", type=float, metavar="S", help="override run.duration, s")
    p.add_argument("--mode", choices=("sim_time", "real_time"), help="override run.mode")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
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


def run(args) -> int:
    from .. import runner

    plan = runner.plan_run(args.run_file, duration=args.duration, mode=args.mode,
                           record=False if args.no_record else None, bag=args.bag, composed=args.composed,
                           extra_participants=args.participant, timing_log=args.timing_log, run_dir=args.run_dir,
                           realtime_priority=args.realtime_priority, namespace=args.namespace)
    return runner.launch(plan, progress=not args.no_progress).exit_code

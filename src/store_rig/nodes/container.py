"""``container``: several of the suite's nodes in one process, on one executor.

    python -m store_rig.nodes.container sensor_emulator live_view --ros-args --params-file p.yaml
    ros2 run store_rig container sensor_emulator live_view --ros-args --params-file p.yaml

What a ROS 2 component container does for C++ components, for the suite's Python nodes: each
node keeps its own name, its own section of the parameters file and its own topics; the
process's ``--ros-args`` (namespace, remappings) apply to all of them.  Nodes in one process
share one DDS participant, so a message published by one of them reaches another without
crossing processes, and a stream the process already receives reaches a second reader
there without another delivery between processes.  ``store-rig launch --live`` runs the
``live_view`` in the ``sensor_emulator``'s process for that reason: every stream the view
forwards is published or received there (docs/live-view.md, "Cost").

The process ends when a node has finished, or on SIGINT/SIGTERM; its nodes are destroyed in
the reverse order of the command line (a node hosted beside another goes first) and its exit
code is the largest of theirs.
"""
from __future__ import annotations

import sys

from . import common

USAGE = "usage: container NODE [NODE ...] [--ros-args ...]"


def node_classes() -> dict[str, type]:
    """The suite's node classes by node name (the recorder's when it is installed)."""
    from .campaign import CampaignNode
    from .gust_generator import GustGeneratorNode
    from .lco_detector import LcoDetectorNode
    from .live_view import LiveViewNode
    from .online_identifier import OnlineIdentifierNode
    from .sensor_emulator import SensorEmulatorNode
    from .store_plant import StorePlantNode

    classes: dict[str, type] = {"gust_generator": GustGeneratorNode, "store_plant": StorePlantNode,
                                "sensor_emulator": SensorEmulatorNode, "online_identifier": OnlineIdentifierNode,
                                "lco_detector": LcoDetectorNode, "campaign": CampaignNode, "live_view": LiveViewNode}
    try:
        from .recorder import RecorderNode
    except ImportError:
        return classes
    classes["recorder"] = RecorderNode
    return classes


def parse(argv: list[str], known: dict[str, type]) -> list[str]:
    """The node names before ``--ros-args``; SystemExit (2, one line) when there are none,
    one is not in ``known`` (:func:`node_classes`), or one is named twice."""
    names = argv[:argv.index("--ros-args")] if "--ros-args" in argv else list(argv)
    bad = [n for n in names if n not in known]
    if not names or bad or len(set(names)) != len(names):
        why = (f"unknown node {bad[0]!r} (one of {', '.join(sorted(known))})" if bad
               else "a node named twice" if names else "no node named")
        print(f"container: error: {why}; {USAGE}", file=sys.stderr)
        raise SystemExit(2)
    return names


def main(args: list[str] | None = None) -> int:
    argv = sys.argv[1:] if args is None else list(args)
    classes = node_classes()
    names = parse(argv, classes)
    rest = argv[len(names):]
    sys.exit(common.run_nodes([(n, classes[n]) for n in names], ["container", *rest]))


if __name__ == "__main__":
    main()

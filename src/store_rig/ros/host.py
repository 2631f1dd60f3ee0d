"""DDS discovery on this host by default (no ROS imports: usable before ``rclpy.init``).

Every executable of the suite keeps discovery on the loopback interface unless the user has
set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (for a rig spread over several hosts:
``export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the same ``ROS_DOMAIN_ID`` everywhere).
"""
from __future__ import annotations

import os
import sys

VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DEFAULT = "LOCALHOST"


def discovery_on_this_host(env=None) -> None:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST in ``env`` (default ``os.environ``) unless set."""
    (os.environ if env is None else env).setdefault(VARIABLE, DEFAULT)


def main_on_this_host(run, args=None) -> int:
    """Entry point of an executable: discovery on this host, then ``run(args=args)`` (sys.argv by default)."""
    discovery_on_this_host()
    return run(args=args if args is not None else sys.argv)

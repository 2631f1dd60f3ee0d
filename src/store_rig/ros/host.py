"""Process set-up of every executable (no ROS imports: usable before ``rclpy.init``): DDS
discovery on this host by default, and a stack dump on request.

Every executable of the suite keeps discovery on the loopback interface unless the user has
set ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (for a rig spread over several hosts:
``export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` and the same ``ROS_DOMAIN_ID`` everywhere).
"""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
from typing import Callable, MutableMapping

VARIABLE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DEFAULT = "LOCALHOST"
#: asks a process for the Python stack of every thread, written to its stderr (a node's log)
STACK_SIGNAL = signal.SIGUSR1


def discovery_on_this_host(env: MutableMapping[str, str] | None = None) -> None:
    """Set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST in ``env`` (default ``os.environ``) unless set."""
    (os.environ if env is None else env).setdefault(VARIABLE, DEFAULT)


def stack_dump_on_signal() -> None:
    """:data:`STACK_SIGNAL` writes every thread's stack to stderr, even while the main thread
    is blocked in C where no Python signal handler runs: a node that ignores SIGINT and
    SIGTERM still says where it is (``store-rig launch`` asks before it sends SIGKILL).  Written
    to the process's own standard error (``sys.__stderr__``), so a caller that redirects
    ``sys.stderr`` (a test calling ``cli.main``) changes nothing."""
    err = sys.__stderr__
    try:
        faulthandler.register(STACK_SIGNAL, file=err, all_threads=True)  # type: ignore[arg-type]  # None: sys.stderr
    except (AttributeError, OSError, ValueError):   # no file descriptor behind stderr: nothing to dump to
        pass


def process_setup() -> None:
    """What every executable does first: discovery on this host, stack dump on request."""
    discovery_on_this_host()
    stack_dump_on_signal()


def main_on_this_host(run: Callable[..., int], args: list[str] | None = None) -> int:
    """Entry point of an executable: :func:`process_setup`, then ``run(args=args)``
    (sys.argv by default)."""
    process_setup()
    return run(args=args if args is not None else sys.argv)

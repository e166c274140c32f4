"""What every verb family of ``uavtrack`` shares: the common options, and a handler that runs a verb
in a short-lived ROS session and prints what it returns."""

from __future__ import annotations

import argparse
from typing import Callable


def common_options() -> argparse.ArgumentParser:
    """The options every command takes (``--domain-id``), as an argparse parent."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--domain-id", type=int, metavar="N", default=argparse.SUPPRESS,
                        help="ROS_DOMAIN_ID to use (default: the environment's)")
    return common


def add_verbs(group: argparse.ArgumentParser):
    """The subparsers of a verb family (``uavtrack topic VERB``)."""
    return group.add_subparsers(dest="command", metavar="COMMAND", required=True)


def in_session(purpose: str, verb: Callable) -> Callable:
    """A handler that runs ``verb(session, args)`` in a ``RosSession`` named for ``purpose`` (rclpy is
    imported only then) and prints its result: lines (a list), a text, or an exit code (an int)."""

    def handler(args, parser) -> int:
        from uavtrack_tools.ros.session import RosSession

        with RosSession(purpose) as session:
            result = verb(session, args)
        if isinstance(result, int):
            return result
        if isinstance(result, list):
            result = "\n".join(result)
        if result:
            print(result)
        return 0

    return handler

"""The ``uavtrack`` command line, modelled on ros2cli: one module per verb family.

Room: ``common`` (the shared options and the session handler) and one module per family
(``topic``, ``node``, ``param``, ``service``, ``lifecycle``, ``interface``, ``bag``, ``keystore``, ``live``,
``study``), each with ``GROUP``, ``HELP`` and
``register(group_parser, common)``; the verbs' code lives in the rooms below (``introspection``,
``bag``, ``secure``, ``live``, ``run``, ``study``). The top layer: it may import any room of ``uavtrack_tools``.

Exit status: 0 success, 1 runtime failure (topic not found, timeout...), 2 usage or bad input
(argparse's convention). Every command takes ``--domain-id N``; rclpy is imported only by the
commands that talk to ROS.
"""

from __future__ import annotations

import argparse
import os
import sys

from uavtrack_tools.cli import bag, interface, keystore, lifecycle, live, node, param, service, study, topic
from uavtrack_tools.cli.common import common_options

#: the verb families, in ``--help`` order
FAMILIES = (topic, node, param, service, lifecycle, interface, bag, keystore, live, study)


def build_parser() -> argparse.ArgumentParser:
    common = common_options()
    parser = argparse.ArgumentParser(prog="uavtrack", parents=[common],
                                     description="Introspection and recording tools for uavtrack's ROS 2 graph.")
    groups = parser.add_subparsers(dest="group", metavar="{" + ",".join(f.GROUP for f in FAMILIES) + "}",
                                   required=True)
    for family in FAMILIES:
        group = groups.add_parser(family.GROUP, parents=[common], help=family.HELP,
                                  description=getattr(family, "DESCRIPTION", family.HELP))
        family.register(group, common)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from uavtrack_tools.ros.domains import with_discovery_profile
    from uavtrack_tools.ros.session import CommandFailed, apply_domain_id

    apply_domain_id(getattr(args, "domain_id", None))
    with_discovery_profile(os.environ)   # before rclpy starts: found by, and finding, the graph sooner
    try:
        return args.handler(args, parser)
    except CommandFailed as error:
        print(f"uavtrack {args.group} {args.command}: {error}", file=sys.stderr)
        return error.exit_code
    except (KeyboardInterrupt, BrokenPipeError):
        return 0

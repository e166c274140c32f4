"""``uavtrack interface list|packages|package|show|proto``, as ``ros2 interface`` (code: ``introspection.interface``).

No ROS session: the definitions come from the ament index of the installed packages. An unknown package
or interface prints rosidl_runtime_py's message (``Unknown package 'P'``, ``Could not find the interface
'PATH'``) and exits 1.
"""

from __future__ import annotations

import argparse
import sys

from uavtrack_tools.cli.common import add_verbs
from uavtrack_tools.introspection import interface
from uavtrack_tools.ros.session import CommandFailed

GROUP = "interface"
HELP = "interface definitions: list, packages, package, show, proto"

#: the ``-m``, ``-s``, ``-a`` options: attribute, kind, help
_KIND_OPTIONS = (("only_msgs", "msg", "messages"), ("only_srvs", "srv", "services"),
                 ("only_actions", "action", "actions"))


class _TypeOrStdin(argparse.Action):
    """``-`` reads the type from the first line of stdin (``uavtrack topic type /x | uavtrack interface show -``)."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values == "-":
            if sys.stdin.isatty():
                parser.error("expected stdin pipe")
            values = sys.stdin.readline().strip()
        if not values:
            parser.error("the passed value is empty")
        setattr(namespace, self.dest, values)


def _kind_options(parser, what: str) -> None:
    for (attribute, _kind, label), flag in zip(_KIND_OPTIONS, ("-m", "-s", "-a")):
        parser.add_argument(flag, f"--{attribute.replace('_', '-')}", dest=attribute, action="store_true",
                            help=f"{what} {label} only")


def _kinds(args) -> tuple[str, ...]:
    return tuple(kind for attribute, kind, _label in _KIND_OPTIONS if getattr(args, attribute))


def _printing(lines_of):
    """A handler printing the lines ``lines_of(args)`` yields as they come; LookupError and ValueError
    (rosidl_runtime_py's messages) exit 1."""

    def handler(args, parser) -> int:
        try:
            for line in lines_of(args):
                print(line)
        except (LookupError, ValueError) as error:
            sys.stdout.flush()
            raise CommandFailed(str(error)) from None
        return 0

    return handler


def register(group, common) -> None:
    verbs = add_verbs(group)
    listing = verbs.add_parser("list", parents=[common], help="list every interface type",
                               description="List the installed message, service and action types.")
    _kind_options(listing, "list")
    listing.set_defaults(handler=_printing(lambda a: interface.list_lines(_kinds(a) or ("msg", "srv", "action"))))

    packages = verbs.add_parser("packages", parents=[common], help="list the packages that have interfaces",
                                description="List the packages that provide interfaces (with -m, -s or -a: "
                                            "those that provide messages, services or actions; the first given).")
    _kind_options(packages, "packages with")
    packages.set_defaults(handler=_printing(lambda a: interface.packages_lines((_kinds(a) or (None,))[0])))

    package = verbs.add_parser("package", parents=[common], help="list the interfaces of a package",
                               description="List the interface types of one package.")
    _kind_options(package, "list")
    package.add_argument("package_name", metavar="PACKAGE", help="package name (e.g. geometry_msgs)")
    package.set_defaults(handler=_printing(lambda a: interface.package_lines(a.package_name, _kinds(a))))

    show = verbs.add_parser("show", parents=[common], help="show an interface definition",
                            description="Print an interface definition with the definitions of its nested "
                                        "types, one tab deeper, as 'ros2 interface show'.")
    comments = show.add_mutually_exclusive_group()
    comments.add_argument("--all-comments", action="store_true",
                          help="show the comments of the nested definitions too")
    comments.add_argument("--no-comments", action="store_true", help="show no comments or blank lines")
    show.add_argument("type", action=_TypeOrStdin, metavar="TYPE",
                      help="interface type (e.g. geometry_msgs/msg/QuaternionStamped); '-' reads it from stdin")
    show.set_defaults(handler=_printing(lambda a: interface.show_lines(a.type, not a.no_comments, a.all_comments)))

    proto = verbs.add_parser("proto", parents=[common], help="print an interface's YAML prototype",
                             description="Print the YAML of a default message (a service's request, an action's "
                                         "goal), as 'ros2 interface proto'.")
    proto.add_argument("type", metavar="TYPE", help="interface type (e.g. lifecycle_msgs/srv/GetState)")
    proto.add_argument("--no-quotes", action="store_true", help="print it without the outer quotes")
    proto.set_defaults(handler=_printing(lambda a: [interface.prototype(a.type, not a.no_quotes)]))

"""``uavtrack param list|get|set|describe|dump|load``, as ``ros2 param`` (code: ``introspection.param``)."""

from __future__ import annotations

import sys

from uavtrack_tools.cli.common import add_verbs, in_session
from uavtrack_tools.introspection import param

GROUP = "param"
HELP = "parameters of running nodes: list, get, set, describe, dump, load"


def _node_options(parser, optional: bool = False) -> None:
    parser.add_argument("node_name", metavar="NODE", nargs="?" if optional else None,
                        help="node name (e.g. /base_station)" + (" (default: every node)" if optional else ""))
    parser.add_argument("--timeout", type=float, default=5.0, metavar="S",
                        help="wait at most S seconds for the node, its parameter services and each answer (default 5)")
    parser.add_argument("--include-hidden-nodes", action="store_true", help="consider hidden nodes too")


def register(group, common) -> None:
    verbs = add_verbs(group)
    listing = verbs.add_parser("list", parents=[common], help="list a node's parameters",
                               description="List the parameters of a node (of every node if none is given).")
    _node_options(listing, optional=True)
    listing.add_argument("--filter", metavar="REGEX", help="only parameters matching REGEX (re.match)")
    listing.add_argument("--param-prefixes", nargs="+", default=[], metavar="PREFIX",
                         help="only parameters with these prefixes")
    listing.add_argument("--param-type", action="store_true", help="show each parameter's type")
    listing.set_defaults(handler=in_session("param_list", lambda session, a: param.param_list(
        session, a.node_name, a.filter, a.param_prefixes, a.param_type, a.include_hidden_nodes, a.timeout)))

    get = verbs.add_parser("get", parents=[common], help="print a parameter's value",
                           description="Print a parameter's value, like 'ros2 param get'.")
    _node_options(get)
    get.add_argument("parameter_name", metavar="NAME", help="parameter name (e.g. uav.turn_limit)")
    get.add_argument("--hide-type", action="store_true", help="print only the value")
    get.set_defaults(handler=in_session("param_get", lambda session, a: param.param_get(
        session, a.node_name, a.parameter_name, a.hide_type, a.timeout)))

    put = verbs.add_parser("set", parents=[common], help="set a parameter",
                           description="Set a parameter; VALUE is YAML and its type is guessed as ros2 "
                                       "does ('[2]' is an integer array). Exit 1 if the node refuses it.")
    _node_options(put)
    put.add_argument("parameter_name", metavar="NAME", help="parameter name")
    put.add_argument("value", metavar="VALUE", help="new value (YAML)")
    put.set_defaults(handler=in_session("param_set", lambda session, a: 0 if param.param_set(
        session, a.node_name, a.parameter_name, a.value, a.timeout) else 1))

    describe = verbs.add_parser("describe", parents=[common], help="print parameters' descriptors",
                                description="Print each parameter's type, description and constraints "
                                            "(read-only, range), like 'ros2 param describe'.")
    _node_options(describe)
    describe.add_argument("parameter_names", metavar="NAME", nargs="+", help="parameter names")
    describe.set_defaults(handler=in_session("param_describe", lambda session, a: param.param_describe(
        session, a.node_name, a.parameter_names, a.timeout)))

    dump = verbs.add_parser("dump", parents=[common], help="print a node's parameters as a params file",
                            description="Print every parameter of a node as a ROS 2 params file (YAML).")
    _node_options(dump)
    dump.set_defaults(handler=in_session("param_dump", lambda session, a: param.param_dump(
        session, a.node_name, a.timeout)))

    load = verbs.add_parser("load", parents=[common], help="set the parameters a params file gives a node",
                            description="Set the parameters of a params file's '/**' section and of the node's "
                                        "own section (which overrides it) on a running node, like 'ros2 param "
                                        "load'. Exit 1 if the node refuses one, 2 if the file gives it nothing.")
    _node_options(load)
    load.add_argument("parameter_file", metavar="FILE", help="params file (YAML, ROS 2 format)")
    load.add_argument("--no-use-wildcard", action="store_true", help="leave out the '/**' section")
    load.set_defaults(handler=_load)


def _load(args, parser) -> int:
    try:   # a file that cannot be read, or gives the node nothing, is refused before a node starts
        parameters = param.read_params_file(args.parameter_file, args.node_name, not args.no_use_wildcard)
    except param.ParamsFileError as error:
        print(f"uavtrack param load: {error}", file=sys.stderr)
        return 2
    return in_session("param_load", lambda session, a: param.param_load(
        session, a.node_name, parameters, a.timeout))(args, parser)

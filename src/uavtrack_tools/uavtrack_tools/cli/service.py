"""``uavtrack service list|type|find|call``, as ``ros2 service`` (code: ``introspection.service``)."""

from __future__ import annotations

from uavtrack_tools.argtypes import positive_float
from uavtrack_tools.cli.common import add_verbs, in_session
from uavtrack_tools.introspection import service

GROUP = "service"
HELP = "services: list, type, find, call"


def _graph_options(parser) -> None:
    parser.add_argument("--include-hidden-services", action="store_true", help="consider hidden services too")
    parser.add_argument("--spin-time", type=float, default=3.0, metavar="S", help="discovery time limit")


def register(group, common) -> None:
    verbs = add_verbs(group)
    listing = verbs.add_parser("list", parents=[common], help="list services",
                               description="List the services of the graph.")
    listing.add_argument("-t", "--show-types", action="store_true", help="show each service's type")
    listing.add_argument("-c", "--count-services", action="store_true", help="print only the number of services")
    _graph_options(listing)
    listing.set_defaults(handler=in_session("service_list", lambda session, a: service.service_list(
        session, a.show_types, a.count_services, a.include_hidden_services, a.spin_time)))

    kind = verbs.add_parser("type", parents=[common], help="print a service's type",
                            description="Print a service's type (exit 1, printing nothing, if it is not found).")
    kind.add_argument("service_name", metavar="NAME", help="service name (e.g. /base_station/get_state)")
    _graph_options(kind)
    kind.set_defaults(handler=in_session("service_type", lambda session, a: service.service_type(
        session, a.service_name, a.include_hidden_services, a.spin_time)))

    find = verbs.add_parser("find", parents=[common], help="list the services of a type",
                            description="List the services of a given type.")
    find.add_argument("service_type", metavar="TYPE", help="service type (e.g. lifecycle_msgs/srv/GetState)")
    find.add_argument("-c", "--count-services", action="store_true", help="print only the number of services")
    _graph_options(find)
    find.set_defaults(handler=in_session("service_find", lambda session, a: service.service_find(
        session, a.service_type, a.count_services, a.include_hidden_services, a.spin_time)))

    call = verbs.add_parser("call", parents=[common], help="call a service",
                            description="Call a service with a request given as YAML, like 'ros2 service call', "
                                        "and print the request and the response.")
    call.add_argument("service_name", metavar="NAME", help="service name (e.g. /base_station/get_state)")
    call.add_argument("service_type", metavar="TYPE", help="service type (e.g. lifecycle_msgs/srv/GetState)")
    call.add_argument("values", nargs="?", default="{}", metavar="VALUES",
                      help="request fields in YAML (e.g. '{transition: {id: 1}}'; default: the type's defaults)")
    call.add_argument("-r", "--rate", type=positive_float, metavar="N", help="repeat the call at N Hz until Ctrl-C")
    call.add_argument("--timeout", type=positive_float, default=10.0, metavar="S",
                      help="give up (exit 1) if the service is not available, or does not answer, within S "
                           "seconds (default 10; ros2 waits for ever)")
    call.set_defaults(handler=_call)


def _call(args, parser) -> int:
    interface, request = service.prepare_request(args.service_type, args.values)   # before a node starts
    period = 1.0 / args.rate if args.rate else None
    return in_session("service_call", lambda session, a: service.service_call(
        session, a.service_name, interface, request, period, a.timeout))(args, parser)

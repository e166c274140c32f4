"""``uavtrack service list|type|find|call``: the graph's services, as ``ros2 service``.

``list`` prints one name a line (``-t``: ``name [type]``, ``-c``: the count), ``find TYPE`` the services
of that type, ``type NAME`` the service's type (nothing and exit 1 for a service not in the graph, as
ros2). Hidden services (a name part starting with ``_``) only with ``--include-hidden-services``; the
command's own node's services never. ``call`` prints ``requester: making request: <repr>`` and
``response:`` with the response's repr, each followed by a blank line, once or at ``--rate`` Hz until
Ctrl-C. Unlike ros2, which waits for ever, it gives up (exit 1) when the service is not available or
does not answer within ``--timeout``.
"""

from __future__ import annotations

import importlib
import os
import time

import yaml

from uavtrack_tools.ros.graph import DISCOVERY_MINIMUM, is_hidden_name, settle
from uavtrack_tools.ros.session import CommandFailed, RosSession


def _services(session: RosSession, include_hidden: bool) -> list[tuple[str, tuple[str, ...]]]:
    own = session.node.get_fully_qualified_name() + "/"
    return [(name, tuple(types)) for name, types in session.node.get_service_names_and_types()
            if not name.startswith(own) and (include_hidden or not is_hidden_name(name))]


def settled_services(session: RosSession, include_hidden: bool, spin_time: float) -> list[tuple[str, tuple]]:
    """The graph's services and their types once discovery has settled (at most ``spin_time`` s)."""
    services = settle(session, lambda: _services(session, include_hidden),
                      minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time)
    if session.stopping:
        raise KeyboardInterrupt
    return services


def service_list(session: RosSession, show_types: bool, count: bool, include_hidden: bool,
                 spin_time: float) -> list[str]:
    services = settled_services(session, include_hidden, spin_time)
    if count:
        return [str(len(services))]
    return [f"{name} [{', '.join(types)}]" if show_types else name for name, types in services]


def service_find(session: RosSession, service_type: str, count: bool, include_hidden: bool,
                 spin_time: float) -> list[str]:
    names = [name for name, types in settled_services(session, include_hidden, spin_time) if service_type in types]
    return [str(len(names))] if count else names


def service_type(session: RosSession, name: str, include_hidden: bool, spin_time: float) -> list[str] | int:
    """The service's types, once it is in the graph; 1 (nothing printed) if it is not within ``spin_time``."""
    found: list[str] = []

    def present() -> bool:
        found[:] = dict(_services(session, include_hidden)).get(name, ())
        return bool(found)

    if not session.spin_until(present, spin_time):
        if session.stopping:
            raise KeyboardInterrupt
        return 1
    return list(found)


def service_class(type_name: str):
    """The service class of ``pkg/srv/Name`` (or ``pkg/Name``); CommandFailed with ros2's messages."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "srv", parts[1]]
    try:
        interface = getattr(importlib.import_module(".".join(parts[:-1])), parts[-1])
    except (AttributeError, ImportError, ValueError):
        raise CommandFailed("The passed service type is invalid") from None
    if not (hasattr(interface, "Request") and hasattr(interface, "Response")):
        raise CommandFailed("The passed type is not a service")
    return interface


def prepare_request(type_name: str, values_text: str):
    """(service class, filled request); CommandFailed naming what is wrong, before any node exists."""
    from uavtrack_tools.ros.message_values import FillError, fill_message

    interface = service_class(type_name)
    try:
        values = yaml.safe_load(values_text)
    except yaml.YAMLError as error:
        raise CommandFailed(f"The passed value is not valid YAML: {error}") from None
    request = interface.Request()
    try:
        fill_message(request, {} if values is None else values)
    except FillError as error:
        raise CommandFailed(f"Failed to populate field: {error}") from None
    return interface, request


def service_call(session: RosSession, name: str, interface, request, period: float | None, timeout: float) -> int:
    """Call ``name`` once (or every ``period`` s until Ctrl-C), printing request and response as ros2 does."""
    client = session.node.create_client(interface, name)
    if not client.service_is_ready():
        print("waiting for service to become available...", flush=True)
        if not session.spin_until(client.service_is_ready, timeout):
            if session.stopping:
                return 0
            raise CommandFailed(f"service '{name}' not available within {timeout:g} s "
                                f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})")
    while not session.stopping:
        print(f"requester: making request: {request!r}\n", flush=True)
        last_call = time.monotonic()
        future = client.call_async(request)
        if not session.spin_until(future.done, timeout):
            if session.stopping:
                return 0
            raise CommandFailed(f"service '{name}' did not answer within {timeout:g} s")
        if future.result() is None:
            raise CommandFailed(f"Exception while calling service: {future.exception()!r}")
        print(f"response:\n{future.result()!r}\n", flush=True)
        if period is None:
            break
        session.spin_for(max(0.0, last_call + period - time.monotonic()))
    return 0

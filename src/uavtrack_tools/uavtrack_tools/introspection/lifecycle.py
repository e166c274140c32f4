"""``uavtrack lifecycle nodes|list|get|set``: managed nodes over their lifecycle services, as ``ros2 lifecycle``.

Output as ros2cli prints it: ``nodes`` one name a line (``-c``: the count); ``get`` ``active [3]``
(``/node: active [3]`` per node when none is named); ``list`` each transition as ``- configure [1]`` with
its ``Start:`` and ``Goal:`` states; ``set`` ``Transitioning successful``. A node that is not found, an
unknown transition (the available ones listed) or a refused transition (``Transitioning failed``) exit 1.
"""

from __future__ import annotations

import sys

from uavtrack_tools.introspection.node import full_node_names
from uavtrack_tools.ros.graph import DISCOVERY_MINIMUM, is_hidden_name, settle
from uavtrack_tools.ros.session import CommandFailed, RosSession

GET_STATE_TYPE = "lifecycle_msgs/srv/GetState"


def _lifecycle_names(node, include_hidden: bool) -> list[str]:
    """The nodes of the graph that have a ``<node>/get_state`` service of type lifecycle_msgs/srv/GetState."""
    services = {name for name, types in node.get_service_names_and_types() if GET_STATE_TYPE in types}
    return sorted(name for name in set(full_node_names(node))
                  if f"{name}/get_state" in services and (include_hidden or not is_hidden_name(name)))


def lifecycle_nodes(session: RosSession, include_hidden: bool, spin_time: float) -> list[str]:
    """The managed nodes once discovery has settled (at most ``spin_time``)."""
    names = settle(session, lambda: _lifecycle_names(session.node, include_hidden),
                   minimum=min(DISCOVERY_MINIMUM, spin_time), maximum=spin_time)
    if session.stopping:
        raise KeyboardInterrupt
    return names


def _absolute(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def wait_for_managed_node(session: RosSession, name: str, include_hidden: bool, timeout: float) -> str:
    """``name`` made absolute, once it is a managed node of the graph; CommandFailed('Node not found')."""
    full = _absolute(name)
    if not session.spin_until(lambda: full in _lifecycle_names(session.node, True), timeout):
        if session.stopping:
            raise KeyboardInterrupt
        raise CommandFailed(f"Node not found: '{full}'")
    if not include_hidden and is_hidden_name(full):
        raise CommandFailed(f"Node not found: '{full}' (a hidden node: --include-hidden-nodes)")
    return full


def _call(session: RosSession, node_name: str, service: str, srv_type, request, timeout: float):
    """One blocking call of ``node_name``'s lifecycle ``service``; CommandFailed if it does not answer."""
    client = session.node.create_client(srv_type, f"{node_name}/{service}")
    try:
        if not session.spin_until(client.service_is_ready, timeout):
            raise CommandFailed(f"Exception while calling service of node '{node_name}': {service} not available")
        future = client.call_async(request)
        if not session.spin_until(future.done, timeout):
            if session.stopping:
                raise KeyboardInterrupt
            raise CommandFailed(f"Exception while calling service of node '{node_name}': "
                                f"{service} did not answer within {timeout:g} s")
        if future.exception() is not None:
            raise CommandFailed(f"Exception while calling service of node '{node_name}': {future.exception()}")
        return future.result()
    finally:
        session.node.destroy_client(client)


def get_state(session: RosSession, node_name: str, timeout: float):
    """``(label, id)`` of the node's current state."""
    from lifecycle_msgs.srv import GetState

    state = _call(session, node_name, "get_state", GetState, GetState.Request(), timeout).current_state
    return state.label, state.id


def lifecycle_get(session: RosSession, node_name: str | None, include_hidden: bool, timeout: float) -> list[str]:
    """``ros2 lifecycle get``'s lines: the named node's state, or every managed node's."""
    if node_name:
        label, state_id = get_state(session, wait_for_managed_node(session, node_name, include_hidden, timeout), timeout)
        return [f"{label} [{state_id}]"]
    lines = []
    for name in lifecycle_nodes(session, include_hidden, timeout):
        label, state_id = get_state(session, name, timeout)
        lines.append(f"{name}: {label} [{state_id}]")
    return lines


def transitions(session: RosSession, node_name: str, every: bool, timeout: float) -> list:
    """The node's available transitions (``every``: its whole transition graph), as TransitionDescriptions."""
    from lifecycle_msgs.srv import GetAvailableTransitions

    service = "get_transition_graph" if every else "get_available_transitions"
    return list(_call(session, node_name, service, GetAvailableTransitions, GetAvailableTransitions.Request(),
                      timeout).available_transitions)


def describe(descriptions) -> list[str]:
    return [f"- {t.transition.label} [{t.transition.id}]\n\tStart: {t.start_state.label}\n\tGoal: {t.goal_state.label}"
            for t in descriptions]


def lifecycle_list(session: RosSession, node_name: str, every: bool, include_hidden: bool, timeout: float) -> list[str]:
    """``ros2 lifecycle list``'s lines."""
    return describe(transitions(session, wait_for_managed_node(session, node_name, include_hidden, timeout),
                                every, timeout))


def lifecycle_set(session: RosSession, node_name: str, transition: str, include_hidden: bool,
                  timeout: float) -> int:
    """Trigger ``transition`` (a label such as ``configure``, or an id) on the node: 0 when it succeeded,
    1 when the node refused it ("Transitioning failed"); CommandFailed for one it does not offer now."""
    from lifecycle_msgs.srv import ChangeState

    full = wait_for_managed_node(session, node_name, include_hidden, timeout)
    available = transitions(session, full, False, timeout)
    chosen = next((t.transition for t in available if t.transition.label == transition), None)
    chosen = chosen or next((t.transition for t in available if str(t.transition.id) == transition), None)
    if chosen is None:
        raise CommandFailed("Unknown transition requested, available ones are:"
                            + "".join(f"\n- {t.transition.label} [{t.transition.id}]" for t in available))
    request = ChangeState.Request()
    request.transition = chosen
    if _call(session, full, "change_state", ChangeState, request, timeout).success:
        print("Transitioning successful")
        return 0
    print("Transitioning failed", file=sys.stderr)
    return 1

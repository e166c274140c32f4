"""``uavtrack param list|get|set|describe|dump|load``: a running node's parameters over its parameter services.

Output as ``ros2 param``: ``describe`` prints each descriptor (type, description, read-only,
range, additional constraints), ``list`` prints ``  name`` lines (under ``/node:`` headers when no node
is given), ``get`` prints ``Double value is: 0.5``, ``set`` prints ``Set parameter successful``
or, on stderr, ``Setting parameter failed: <the node's reason>`` (a read-only parameter, a value
out of range, or what the node's own callback says), ``dump`` prints a params file
(``/node: ros__parameters: ...``, dotted names nested) that ``--params-file`` accepts; ``load`` sets
what a params file gives the node and prints ``Set parameter NAME successful`` for each (``... failed:
<reason>`` on stderr). Unlike ros2 (which exits 0), a refused ``set`` or ``load`` exits 1 so a script can tell.
"""

from __future__ import annotations

import re
import sys

import yaml

from uavtrack_tools.introspection.node import full_node_names
from uavtrack_tools.ros.graph import is_hidden_name
from uavtrack_tools.ros.session import CommandFailed, RosSession

#: ``ros2 param get``'s label for each ParameterType (rcl_interfaces/msg/ParameterType numbers)
GET_LABELS = {1: "Boolean value is:", 2: "Integer value is:", 3: "Double value is:", 4: "String value is:",
              5: "Byte values are:", 6: "Boolean values are:", 7: "Integer values are:",
              8: "Double values are:", 9: "String values are:"}

#: ``ros2 param list --param-type``'s name for each ParameterType
TYPE_NAMES = {0: "not set", 1: "boolean", 2: "integer", 3: "double", 4: "string", 5: "byte array",
              6: "boolean array", 7: "integer array", 8: "double array", 9: "string array"}


def absolute_node_name(name: str) -> str:
    return name if name.startswith("/") else f"/{name}"


def wait_for_node(session: RosSession, full_name: str, timeout: float) -> None:
    """Return once ``full_name`` is in the graph; CommandFailed('Node not found') after ``timeout``."""
    if not session.spin_until(lambda: full_name in full_node_names(session.node), timeout):
        if session.stopping:
            raise KeyboardInterrupt
        raise CommandFailed(f"Node not found: '{full_name}'")


class ParameterClient:
    """Blocking calls to one node's parameter services, spinning ``session`` while they run."""

    def __init__(self, session: RosSession, node_name: str, timeout: float = 5.0):
        from rclpy.parameter_client import AsyncParameterClient

        self.session = session
        self.node_name = node_name
        self.timeout = timeout
        self.client = AsyncParameterClient(session.node, node_name)
        if not self.client.wait_for_services(timeout_sec=timeout):
            raise CommandFailed(f"Wait for service timed out waiting for parameter services for node {node_name}")

    def _call(self, future, what: str):
        if not self.session.spin_until(future.done, self.timeout):
            if self.session.stopping:
                raise KeyboardInterrupt
            raise CommandFailed(f"{what} of node '{self.node_name}' did not answer within {self.timeout:g} s")
        if future.exception() is not None:
            raise CommandFailed(f"Exception while calling {what} of node '{self.node_name}': {future.exception()}")
        return future.result()

    def names(self, prefixes: list[str] | None = None) -> list[str]:
        return sorted(self._call(self.client.list_parameters(prefixes=prefixes or []), "list_parameters").result.names)

    def values(self, names: list[str]) -> list:
        return list(self._call(self.client.get_parameters(names), "get_parameters").values)

    def descriptors(self, names: list[str]) -> list:
        return list(self._call(self.client.describe_parameters(names), "describe_parameters").descriptors)

    def types(self, names: list[str]) -> dict[str, int]:
        return {d.name: d.type for d in self.descriptors(names)}

    def set_all(self, parameters: list) -> list:
        """Set rcl_interfaces Parameters in one ``set_parameters`` call (not atomically): one result each."""
        return list(self._call(self.client.set_parameters(parameters), "set_parameters").results)

    def set(self, name: str, text: str):
        """Set ``name`` from ``text`` read as YAML (the type guessed as ros2 does); the SetParametersResult."""
        from rcl_interfaces.msg import Parameter
        from rclpy.parameter import get_parameter_value

        parameter = Parameter(name=name, value=get_parameter_value(string_value=text))
        return self._call(self.client.set_parameters([parameter]), "set_parameters").results[0]


def python_value(parameter_value):
    """A ParameterValue as plain Python (lists, not arrays; None if not set)."""
    from rclpy.parameter import parameter_value_to_python

    value = parameter_value_to_python(parameter_value)
    return [v for v in value] if isinstance(value, list) else value


def format_get(parameter_value, hide_type: bool) -> str:
    """``ros2 param get``'s line for one value."""
    if parameter_value.type == 0:
        return "Parameter not set."
    value = python_value(parameter_value)
    return str(value) if hide_type else f"{GET_LABELS[parameter_value.type]} {value}"


def nested(names_and_values) -> dict:
    """Dotted parameter names as nested mappings (``uav.turn_limit`` -> ``{uav: {turn_limit: ...}}``)."""
    tree: dict = {}
    for name, value in names_and_values:
        *parents, leaf = name.split(".")
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = value
    return tree


def param_list(session: RosSession, node_name: str | None, regex: str | None, prefixes: list[str],
               show_types: bool, include_hidden_nodes: bool, timeout: float) -> list[str]:
    from uavtrack_tools.ros.graph import DISCOVERY_MINIMUM, endpoint_owners_known, settle

    pattern = re.compile(regex) if regex else None
    if node_name is not None:
        full = absolute_node_name(node_name)
        wait_for_node(session, full, timeout)
        nodes = [full]
    else:
        found = settle(session, lambda: (sorted(set(full_node_names(session.node))),
                                         endpoint_owners_known(session.node)),
                       minimum=min(DISCOVERY_MINIMUM, timeout), maximum=timeout, ready=lambda snap: snap[1])[0]
        own = session.node.get_fully_qualified_name()
        nodes = [n for n in found if n != own and (include_hidden_nodes or not is_hidden_name(n))]
    lines = []
    for full in nodes:
        try:
            client = ParameterClient(session, full, timeout)
        except CommandFailed as error:
            if node_name is not None:
                raise
            print(error, file=sys.stderr)
            continue
        names = [n for n in client.names(prefixes) if pattern is None or pattern.match(n)]
        types = client.types(names) if show_types and names else {}
        if node_name is None and names:
            lines.append(f"{full}:")
        lines += [f"  {n} (type: {TYPE_NAMES.get(types.get(n, 0), 'unknown')})" if show_types else f"  {n}"
                  for n in names]
    return lines


def param_get(session: RosSession, node_name: str, name: str, hide_type: bool, timeout: float) -> str:
    full = absolute_node_name(node_name)
    wait_for_node(session, full, timeout)
    values = ParameterClient(session, full, timeout).values([name])
    if not values:
        raise CommandFailed(f"Parameter not set: '{name}' is not a parameter of {full}")
    return format_get(values[0], hide_type)


def param_set(session: RosSession, node_name: str, name: str, text: str, timeout: float) -> bool:
    """Print ros2's success line (stdout) or failure line with the node's reason (stderr); True if set."""
    full = absolute_node_name(node_name)
    wait_for_node(session, full, timeout)
    result = ParameterClient(session, full, timeout).set(name, text)
    if result.successful:
        print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))
        return True
    print("Setting parameter failed" + (f": {result.reason}" if result.reason else ""), file=sys.stderr)
    return False


def format_descriptor(descriptor) -> list[str]:
    """``ros2 param describe``'s lines for one ParameterDescriptor."""
    lines = [f"Parameter name: {descriptor.name}", f"  Type: {TYPE_NAMES.get(descriptor.type, 'unknown')}"]
    if descriptor.description:
        lines.append(f"  Description: {descriptor.description}")
    lines.append("  Constraints:")
    if descriptor.read_only:
        lines.append("    Read only: true")
    ranges = list(descriptor.floating_point_range) + list(descriptor.integer_range)
    if ranges:
        lines += [f"    Min value: {ranges[0].from_value}", f"    Max value: {ranges[0].to_value}"]
        if ranges[0].step:
            lines.append(f"    Step: {ranges[0].step}")
    if descriptor.additional_constraints:
        lines.append(f"    Additional constraints: {descriptor.additional_constraints}")
    return lines


def param_describe(session: RosSession, node_name: str, names: list[str], timeout: float) -> list[str]:
    full = absolute_node_name(node_name)
    wait_for_node(session, full, timeout)
    descriptors = ParameterClient(session, full, timeout).descriptors(names)
    if not descriptors:   # the service answers nothing when one of the names is not declared
        raise CommandFailed(f"Parameter not declared: one of {', '.join(names)} is not a parameter of {full}")
    return [line for descriptor in descriptors for line in format_descriptor(descriptor)]


def param_dump(session: RosSession, node_name: str, timeout: float) -> str:
    full = absolute_node_name(node_name)
    wait_for_node(session, full, timeout)
    client = ParameterClient(session, full, timeout)
    names = client.names()
    values = client.values(names) if names else []
    if len(values) != len(names):
        # the service answers nothing when one name has no value (declared without a default, never set):
        # ask one by one and leave those out, saying so
        values = [(client.values([name]) or [None])[0] for name in names]
        unset = [n for n, v in zip(names, values) if v is None or v.type == 0]
        print(f"not dumped (declared, no value set): {', '.join(unset)}", file=sys.stderr)
        names, values = zip(*[(n, v) for n, v in zip(names, values) if n not in unset]) if len(unset) < len(names) \
            else ((), ())
    document = {full: {"ros__parameters": nested(zip(names, (python_value(v) for v in values)))}}
    return yaml.safe_dump(document, default_flow_style=False)


class ParamsFileError(ValueError):
    """A params file that cannot be read, or has nothing for the node (the message says which)."""


def _flattened(prefix: str, tree: dict) -> dict:
    """``{a: {b: 1}}`` -> ``{"a.b": 1}``."""
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flattened(f"{prefix}{key}.", value))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def read_params_file(path: str, node_name: str, use_wildcard: bool) -> list:
    """The rcl_interfaces Parameters a params file gives ``node_name``: its ``/**`` section (unless not
    ``use_wildcard``), then its own section (``/ns/node``), which overrides it. Each value is read back
    from its text as ``ros2 param set`` reads one (rclpy's ``parameter_dict_from_yaml_file`` does the same)."""
    from rcl_interfaces.msg import Parameter
    from rclpy.parameter import get_parameter_value

    try:
        with open(path) as stream:
            document = yaml.safe_load(stream)
    except OSError as error:
        raise ParamsFileError(f"{path}: {error.strerror}") from None
    except yaml.YAMLError as error:
        raise ParamsFileError(f"{path} is not YAML: {error}") from None
    if not isinstance(document, dict):
        raise ParamsFileError(f"{path} is not a ROS 2 params file (a mapping of node names)")
    full = absolute_node_name(node_name)
    keys = (["/**"] if use_wildcard and "/**" in document else []) + [key for key in document
                                                                      if absolute_node_name(str(key)) == full]
    if not keys:
        raise ParamsFileError(f"Param file does not contain parameters for {full}, only for nodes: {list(document)}")
    values: dict = {}
    for key in keys:
        section = document[key]
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ParamsFileError(f"YAML file is not a valid ROS parameter file for node {key}")
        values.update(_flattened("", section["ros__parameters"]))
    return [Parameter(name=name, value=get_parameter_value(str(value))) for name, value in values.items()]


def param_load(session: RosSession, node_name: str, parameters: list, timeout: float) -> int:
    """Set ``parameters`` on the node, printing ros2's line per parameter (failures on stderr); 1 if any
    was refused."""
    full = absolute_node_name(node_name)
    wait_for_node(session, full, timeout)
    results = ParameterClient(session, full, timeout).set_all(parameters) if parameters else []
    for parameter, result in zip(parameters, results):
        line = f"Set parameter {parameter.name} {'successful' if result.successful else 'failed'}"
        line += f": {result.reason}" if result.reason else ""
        print(line, file=sys.stdout if result.successful else sys.stderr, flush=True)
    return 0 if all(result.successful for result in results) else 1

"""Node parameters: the scenario's parameters declared with descriptors and ranges.

Defaults come from the packaged scenario file (``uavtrack_core/data/paper_scenario.yaml``);
``--ros-args --params-file FILE`` overrides them. Types, ranges and meanings come
from ``uavtrack_core.scenario.PARAMETER_SPECS``, the same table the offline
simulation validates with, so a node refuses exactly what the core refuses.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

from uavtrack_core.scenario import (
    DEFAULT_SCENARIO_FILE,
    PARAMETER_SPECS,
    ROS_RESERVED_KEYS,
    ParamSpec,
    Scenario,
    ScenarioError,
    read_params_file,
    scenario_from_parameters,
)

_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "string": ParameterType.PARAMETER_STRING,
    "bool": ParameterType.PARAMETER_BOOL,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "integer_array": ParameterType.PARAMETER_INTEGER_ARRAY,
}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """A ParameterDescriptor stating the type, meaning and allowed values of ``spec``."""
    desc = ParameterDescriptor(name=spec.name, type=_TYPES[spec.kind], description=spec.description,
                               additional_constraints=spec.allowed(), read_only=True)
    if spec.low is not None and spec.high is not None and not (spec.low_open or spec.high_open):
        if spec.kind == "integer":
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)]
        elif spec.kind == "double" and math.isfinite(spec.low) and math.isfinite(spec.high):
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high), step=0.0)]
    return desc


def declare_checked(node, name: str, default, desc: ParameterDescriptor):
    """Declare one parameter; a wrong type or out-of-range override becomes a ScenarioError naming it.
    One declared already (a managed node configured again after its cleanup) keeps its value."""
    if node.has_parameter(name):
        return node.get_parameter_or(name).value    # a declared parameter with no value yet: None
    try:
        return node.declare_parameter(name, default, desc).value
    except InvalidParameterTypeException as exc:
        raise ScenarioError(f"parameter '{name}' has the wrong type: {exc}", name) from exc
    except InvalidParameterValueException as exc:
        raise ScenarioError(f"parameter '{name}' is out of range ({desc.additional_constraints}): {exc}",
                            name) from exc


def declare_scenario_parameters(node, extra_known: tuple[str, ...] = ()) -> Scenario:
    """Declare every scenario parameter on ``node`` and return the validated Scenario.

    Raises ScenarioError for an unknown override key (not a scenario parameter,
    not one of ``extra_known``, not a ROS-reserved one), a wrong type or a value
    out of range.
    """
    defaults = read_params_file(DEFAULT_SCENARIO_FILE)
    values = {name: declare_checked(node, name, defaults[name], descriptor(spec))
              for name, spec in PARAMETER_SPECS.items()}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    unknown = sorted(k for k in overrides
                     if k not in PARAMETER_SPECS and k not in ROS_RESERVED_KEYS and k not in extra_known)
    if unknown:
        raise ScenarioError(f"unknown parameter '{unknown[0]}' for node {node.get_fully_qualified_name()}",
                            unknown[0])
    return scenario_from_parameters(values)

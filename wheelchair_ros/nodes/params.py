"""Parameter helpers shared by the nodes."""

from __future__ import annotations


def declare_string_list(node, name: str) -> list[str]:
    """Declare a string-array parameter (default empty) and return its non-empty entries.

    A params file cannot hold a typed empty list, so ``[""]`` also means empty.
    """
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType
    from rclpy.parameter import Parameter

    value = node.declare_parameter(name, Parameter.Type.STRING_ARRAY,
                                   ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY)).value
    return [v for v in value or [] if v]

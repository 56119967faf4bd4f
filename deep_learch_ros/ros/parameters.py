"""Declaring a node's parameters: a whole number given for a double is that double."""

from rcl_interfaces.msg import FloatingPointRange, IntegerRange
from rclpy.parameter import Parameter


def declare(node, name: str, default, descriptor):
    """
    Declare ``name`` on ``node`` with ``default`` and ``descriptor``; return the parameter.

    ``-p rate:=1`` on the command line (or ``rate: 1`` in a file) is an integer to rcl,
    and rclpy refuses it for a double parameter, ending the node: here it is taken as
    1.0 (only whole numbers for doubles; any other mismatch is still refused).
    """
    overrides = node._parameter_overrides          # rclpy keeps them by name
    given = overrides.get(name)
    if (isinstance(default, float) and given is not None
            and given.type_ == Parameter.Type.INTEGER):
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(given.value))
    return node.declare_parameter(name, default, descriptor)


def float_range(low: float, high: float) -> dict:
    """Return the ParameterDescriptor keywords of a double in [low, high]."""
    return {'floating_point_range': [FloatingPointRange(from_value=float(low),
                                                        to_value=float(high), step=0.0)]}


def int_range(low: int, high: int) -> dict:
    """Return the ParameterDescriptor keywords of an integer in [low, high]."""
    return {'integer_range': [IntegerRange(from_value=int(low), to_value=int(high), step=1)]}

"""Declaring a node's parameters: a whole number given for a double is that double."""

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

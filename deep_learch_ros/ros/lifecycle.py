"""The nodes' lifecycle start: on their own under ``ros2 run``, or by a lifecycle manager."""

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.lifecycle import TransitionCallbackReturn


def declare_autostart(node) -> None:
    """Declare ``autostart``: configure and activate at start-up (false: wait to be told)."""
    node.declare_parameter('autostart', True, ParameterDescriptor(
        description='configure and activate at start-up; false: stay unconfigured until a '
                    'lifecycle manager (nav2 lifecycle_manager, ros2 lifecycle set) says',
        read_only=True))


def autostart(node) -> None:
    """
    Configure and activate ``node`` now if its ``autostart`` parameter says so.

    A failed configure (a bad setting found then) raises ``ValueError``: at start-up the
    node ends with status 2 and the reason, as a plain node does.
    """
    if not node.get_parameter('autostart').value:
        node.get_logger().info('unconfigured: waiting for a lifecycle manager')
        return
    for name, trigger in (('configure', node.trigger_configure),
                          ('activate', node.trigger_activate)):
        if trigger() != TransitionCallbackReturn.SUCCESS:
            raise ValueError(f'lifecycle transition {name} failed')

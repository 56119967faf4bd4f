"""
The nodes' ``/diagnostics`` statuses: building them, and reading them back as numbers.

Each node publishes one ``diagnostic_msgs/DiagnosticStatus`` named
``deep_learch_ros: <node>`` (``hardware_id``: its fully qualified name) once a second,
the learner also after every iteration. Its values are the node's counts (what it
received, refused and dropped) and state; ``message`` is its state in words.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: ``DiagnosticStatus.name`` of the learner's status.
LEARNER_STATUS = 'deep_learch_ros: learner'
PLANNER_STATUS = 'deep_learch_ros: planner'
DEMONSTRATOR_STATUS = 'deep_learch_ros: demonstrator'
WORLD_STATUS = 'deep_learch_ros: world_publisher'


def make_status(node, name: str, ok: bool, message: str, values: dict) -> DiagnosticArray:
    """Return a DiagnosticArray holding one status of ``node`` (level OK or WARN)."""
    status = DiagnosticStatus()
    status.name = name
    status.hardware_id = node.get_fully_qualified_name()
    status.level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
    status.message = message
    status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.status = [status]
    return msg


def status_values(status: DiagnosticStatus) -> dict:
    """
    Return a status's values as floats (counts, iteration, validation loss).

    The status message (``'training'``, ``'waiting for scenes ...'``) is under ``'state'``.
    """
    values = {kv.key: float(kv.value) for kv in status.values}
    values['state'] = status.message
    return values


def read_status(msg: DiagnosticArray, name: str, hardware_id: str = None):
    """
    Return the :func:`status_values` of status ``name`` in a message, or None if absent.

    With ``hardware_id``, only the status of that node (two planners share a name).
    """
    for status in msg.status:
        if status.name == name and hardware_id in (None, status.hardware_id):
            return status_values(status)
    return None


def learner_status(msg: DiagnosticArray):
    """Return the learner's values in a /diagnostics message (:func:`read_status`)."""
    return read_status(msg, LEARNER_STATUS)

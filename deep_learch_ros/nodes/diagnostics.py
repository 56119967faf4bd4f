"""The learner's ``/diagnostics`` status: its name, and reading it back as numbers."""

from diagnostic_msgs.msg import DiagnosticArray

#: ``DiagnosticStatus.name`` of the learner's status.
LEARNER_STATUS = 'deep_learch_ros: learner'


def learner_status(msg: DiagnosticArray):
    """
    Return the learner's values in a /diagnostics message, or None if it has none.

    Every value is a float (the counts, the iteration, the validation loss); the
    status message (``'training'``, ``'waiting for scenes ...'``) is under ``'state'``.
    """
    for status in msg.status:
        if status.name == LEARNER_STATUS:
            values = {kv.key: float(kv.value) for kv in status.values}
            values['state'] = status.message
            return values
    return None

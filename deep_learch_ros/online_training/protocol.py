"""
What the learner node and its training process say to each other, over a pipe.

One answer per request, in order. The node sends

- :class:`Step`: new scenes, new demonstrations (serialized nav_msgs/Path, keyed by
  their scene), the scene keys dropped since, the settings to train with, and how
  many scenes must have demonstrations before training starts. The process takes
  them in, runs one LEARCH iteration if it can and answers an :class:`Answer`:
  :class:`~deep_learch_ros.learning.online.Trained` or
  :class:`~deep_learch_ros.learning.online.Waiting`, with its counts;
- :class:`Save`: write the checkpoint to a path; answered
  :class:`~deep_learch_ros.learning.online.Saved` or ``NotSaved``;
- :class:`Stop`: answered :class:`Stopped`, then the process exits.

A request it does not know is answered :class:`Unknown`. The node's side is
:mod:`.trainer_client`, the process's :mod:`.training_process`.
"""

from dataclasses import dataclass, field


@dataclass
class Step:
    """Take in what is new, then train one iteration if ``min_scenes`` have demonstrations."""

    scenes: list = field(default_factory=list)    # learning.online.SceneRecord
    demos: list = field(default_factory=list)     # (scene key, serialized nav_msgs/Path)
    dropped: list = field(default_factory=list)   # scene keys to forget
    config: dict = None                           # TrainConfig as a dict (None: unchanged)
    min_scenes: int = 1


@dataclass
class Save:
    """Write the checkpoint, atomically, to ``path``."""

    path: str


@dataclass
class Stop:
    """Answer, then exit."""


@dataclass
class Stopped:
    """The answer to :class:`Stop`."""


@dataclass
class Unknown:
    """The answer to a request that is none of the above."""

    request: str


@dataclass
class Answer:
    """An answer to a :class:`Step`: the result, and the process's counts of demonstrations."""

    result: object              # Trained or Waiting
    counts: dict

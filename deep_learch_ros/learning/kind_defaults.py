"""
The package's training defaults that depend on the data set's kind.

Four ``conv_only`` layers (a 9x9 field) hold the true cost's reach round an
obstacle (4.8 cells on 32x32) and keep the far field flat: the fully observable
set's default. Lidar's unknown cells hide obstacles that the shape of the seen
ones round them hints at: six layers (13x13) learn better there. The moving
object's heading term reaches 11 cells ahead, beyond either field: four layers and
the heading branch (``heading_reach`` 32, which reaches that far ahead of the
heading pixels and nowhere else). The figures behind each choice:
docs/learning_quality.md, "Depth by data set". Kept free of torch so the launch
file can read it.
"""

#: Settings that differ from :class:`.trainer.TrainConfig`'s defaults, by data set kind.
KIND_SETTINGS = {'lidar': {'layers': 6}, 'moving_object': {'heading_reach': 32}}


def kind_settings(kind: str) -> dict:
    """Return the settings of data sets of ``kind`` that differ from the defaults."""
    return dict(KIND_SETTINGS.get(kind, {}))

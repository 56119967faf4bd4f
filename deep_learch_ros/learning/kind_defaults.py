"""
The package's training defaults that depend on the data set's kind.

Four ``conv_only`` layers (a 9x9 field) hold the true cost's reach round an
obstacle (4.8 cells on 32x32) and keep the far field flat: the fully observable
set's default. Where a cell's cost depends on more than that, six layers (13x13)
learn better on the quality benchmark's 3 seeds (README, "Depth by data set"):
the moving object's heading term reaches 11 cells ahead (true-cost ratio 1.018
against 1.034, the cost ahead above the cost behind in 94% of scenes against
88%), and lidar's unknown cells hide obstacles that the shape of the seen ones
round them hints at (ratio 1.045 against 1.054, success 0.886 against 0.862).
Kept free of torch so the launch file can read it.
"""

#: Settings that differ from :class:`.trainer.TrainConfig`'s defaults, by data set kind.
KIND_SETTINGS = {'lidar': {'layers': 6}, 'moving_object': {'layers': 6}}


def kind_settings(kind: str) -> dict:
    """Return the settings of data sets of ``kind`` that differ from the defaults."""
    return dict(KIND_SETTINGS.get(kind, {}))

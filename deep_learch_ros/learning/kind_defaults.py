"""
The package's training defaults that depend on the data set's kind.

Four ``conv_only`` layers (a 9x9 field) hold the true cost's reach round an
obstacle (4.8 cells on 32x32) and keep the far field flat; the moving object's
heading term reaches further ahead (its decay length is 0.35 of the grid, 11
cells), so that set's default is six layers (13x13): on the quality benchmark's
3 seeds, true-cost ratio 1.019 against 1.034 and the cost ahead of the object
above the cost behind it in 95% of scenes against 88% (README, "Depth by data
set"). Kept free of torch so the launch file can read it.
"""

#: Settings that differ from :class:`.trainer.TrainConfig`'s defaults, by data set kind.
KIND_SETTINGS = {'moving_object': {'layers': 6}}


def kind_settings(kind: str) -> dict:
    """Return the settings of data sets of ``kind`` that differ from the defaults."""
    return dict(KIND_SETTINGS.get(kind, {}))

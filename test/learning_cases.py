"""Data the learning tests share."""

from deep_learch_ros.install_paths import program
from deep_learch_ros.worlds import DemoParams, generate_dataset
from deep_learch_ros.worlds.generate import params_with


def small_dataset(n=24, size=16, demos=6, seed=3, kind='fully_observable'):
    """Return a generated data set of ``n`` scenes of ``size`` x ``size``, seeded."""
    return generate_dataset(kind, n, seed, params_with(size), DemoParams(per_scene=demos))


BIN = program('deep-learch')

"""deep_learch_ros: learn cost maps from demonstrated paths with Deep-LEARCH."""

__version__ = '0.1.0'

"""
Where this package's programs and shared files are, in a ROS install or a venv.

A ``colcon build`` installs the console scripts to ``<prefix>/lib/deep_learch_ros``
and the data files to ``<prefix>/share/deep_learch_ros`` (found through the ament
index); a ``pip install`` puts the scripts beside the Python interpreter and the data
under ``sys.prefix/share``; a source checkout keeps ``config/`` and ``launch/`` at
its root. Each lookup tries them in that order.
"""

import os
import shutil
import sys

PACKAGE = 'deep_learch_ros'


def _ament_prefix():
    """Return the install prefix of this package in the ament index, or None."""
    try:
        from ament_index_python.packages import get_package_prefix
        return get_package_prefix(PACKAGE)
    except (ImportError, LookupError, ValueError, OSError):   # OSError: no AMENT_PREFIX_PATH
        return None


def program(name: str) -> str:
    """
    Return the path of this package's program ``name`` (a console script), or raise.

    Raises FileNotFoundError naming where it looked.
    """
    prefix = _ament_prefix()
    candidates = [os.path.join(prefix, 'lib', PACKAGE, name)] if prefix else []
    candidates.append(os.path.join(os.path.dirname(sys.executable), name))
    on_path = shutil.which(name)
    if on_path:
        candidates.append(on_path)
    for path in candidates:
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(f'{name}: not found in {", ".join(candidates)}')


def share_file(*parts: str) -> str:
    """Return the path of a file this package shares: ``config/deep_learch.yaml`` from parts."""
    prefix = _ament_prefix()
    source_root = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    candidates = [os.path.join(prefix, 'share', PACKAGE, *parts)] if prefix else []
    candidates += [os.path.join(source_root, *parts),
                   os.path.join(sys.prefix, 'share', PACKAGE, *parts)]
    for path in candidates:
        if os.path.isfile(path):
            return os.path.abspath(path)
    raise FileNotFoundError(f'{os.path.join(*parts)}: not found in {", ".join(candidates)}')

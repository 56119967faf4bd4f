"""
Data set files: scenes, true costs and demonstrations in one ``.npz``.

Arrays (N scenes of H x W, D demonstrations, P points in all):

=================  ==============  ===============================================
``occupancy``      int8 [N, H, W]  what the learner sees (:mod:`.occupancy` values)
``true_cost``      float32 [N,H,W] hidden true cost, ``inf`` in obstacles
``scene_ids``      int64 [N]       each scene's index in its generator's stream
``scene_meta``     float64 [N, 3]  lidar pose (x, y, yaw) or object (x, y, heading)
``demo_points``    float64 [P, 2]  all demonstrations' (x, y) vertices, end to end
``demo_offsets``   int64 [D + 1]   demonstration d is points[offsets[d]:offsets[d+1]]
``demo_scene``     int64 [D]       the scene (row of ``occupancy``) of each one
``demo_cost``      float64 [D]     its exact cost on ``true_cost``
``params``         str (JSON)      the data set type, generator parameters and seed
``format_version`` int64           :data:`FORMAT_VERSION`
=================  ==============  ===============================================

Files are written with fixed zip timestamps, so the same data give the same
bytes, and read with ``allow_pickle=False``: a file never runs code on load.
"""

from dataclasses import dataclass
import json
import os
import tempfile
import zipfile

import numpy as np

from .occupancy import VALUES
from .scenes import KINDS

FORMAT_VERSION = 1

#: The kind of a data set made of received messages: no true cost, whatever the
#: scenes are (fully observable, lidar...), never written to a file.
STREAM = 'stream'

_ARRAYS = {
    'occupancy': (np.int8, 3),
    'true_cost': (np.float32, 3),
    'scene_ids': (np.int64, 1),
    'scene_meta': (np.float64, 2),
    'demo_points': (np.float64, 2),
    'demo_offsets': (np.int64, 1),
    'demo_scene': (np.int64, 1),
    'demo_cost': (np.float64, 1),
}


class DatasetError(ValueError):
    """A data set file is missing, truncated, mistyped or inconsistent."""


@dataclass(frozen=True)
class Dataset:
    """
    A data set in memory; see the module docstring for the arrays.

    ``true_cost`` and ``demo_cost`` are None for data that arrive as ROS
    messages (the learner never sees the true cost); such a data set is not
    written to a file.
    """

    occupancy: np.ndarray
    true_cost: np.ndarray
    scene_ids: np.ndarray
    scene_meta: np.ndarray
    demo_points: np.ndarray
    demo_offsets: np.ndarray
    demo_scene: np.ndarray
    demo_cost: np.ndarray
    params: dict

    @property
    def kind(self) -> str:
        """Return the data set type: one of :data:`.scenes.KINDS`, or :data:`STREAM`."""
        return self.params['kind']

    @property
    def is_stream(self) -> bool:
        """Return whether the data arrived as a stream of messages (:func:`stream_dataset`)."""
        return self.kind == STREAM

    @property
    def n_scenes(self) -> int:
        """Return the number of scenes N."""
        return len(self.occupancy)

    @property
    def n_demos(self) -> int:
        """Return the number of demonstrations D."""
        return len(self.demo_scene)

    def demo(self, d: int) -> np.ndarray:
        """Return demonstration d as an [n, 2] polyline of (x, y)."""
        return self.demo_points[self.demo_offsets[d]:self.demo_offsets[d + 1]]

    def demos_of(self, scene: int) -> np.ndarray:
        """Return the indices of the demonstrations of scene row ``scene``."""
        return np.flatnonzero(self.demo_scene == scene)

    @property
    def has_true_cost(self) -> bool:
        """Return whether the true cost is known (not for a stream of ROS messages)."""
        return self.true_cost is not None

    def subset(self, scenes) -> 'Dataset':
        """Return the data set of the scene rows ``scenes``, with their demonstrations only."""
        scenes = np.asarray(scenes, dtype=np.int64)
        row_of = np.full(self.n_scenes, -1, dtype=np.int64)
        row_of[scenes] = np.arange(len(scenes))
        keep = np.flatnonzero(row_of[self.demo_scene] >= 0)
        keep = keep[np.argsort(row_of[self.demo_scene[keep]], kind='stable')]
        parts = [self.demo(d) for d in keep]
        lengths = np.array([len(p) for p in parts], dtype=np.int64)
        offsets = np.zeros(len(keep) + 1, dtype=np.int64)
        np.cumsum(lengths, out=offsets[1:])
        return Dataset(self.occupancy[scenes],
                       self.true_cost[scenes] if self.has_true_cost else None,
                       self.scene_ids[scenes], self.scene_meta[scenes],
                       np.concatenate(parts) if parts else np.empty((0, 2)), offsets,
                       row_of[self.demo_scene[keep]],
                       self.demo_cost[keep] if self.demo_cost is not None else None,
                       dict(self.params))


def stream_dataset(occupancy: np.ndarray, demos: list, scene_ids) -> Dataset:
    """
    Return a :data:`STREAM` data set of received scenes and demonstrations.

    ``occupancy`` int8 [N, H, W]; ``demos[i]`` the list of [n, 2] grid polylines of
    scene i (each scene at least one); ``scene_ids`` [N] the scenes' keys (stamps).
    """
    paths = [p for scene in demos for p in scene]
    scene_of = np.repeat(np.arange(len(demos), dtype=np.int64), [len(d) for d in demos])
    offsets = np.zeros(len(paths) + 1, dtype=np.int64)
    np.cumsum([len(p) for p in paths], out=offsets[1:])
    return Dataset(np.asarray(occupancy, dtype=np.int8), None,
                   np.asarray(scene_ids, dtype=np.int64), np.zeros((len(demos), 3)),
                   np.concatenate(paths) if paths else np.empty((0, 2)), offsets, scene_of,
                   None, {'kind': STREAM})


def split_scenes(n_scenes: int, validation_fraction: float, seed: int):
    """Split scene rows into (train, validation) index arrays, seeded, by whole scenes."""
    if not 0 <= validation_fraction < 1:
        raise ValueError(f'validation_fraction must lie in [0, 1), got {validation_fraction}')
    order = np.random.default_rng(seed).permutation(n_scenes)
    n_val = int(round(validation_fraction * n_scenes))
    if n_scenes > 1:
        n_val = min(max(n_val, 1 if validation_fraction > 0 else 0), n_scenes - 1)
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def save_dataset(dataset: Dataset, path: str) -> None:
    """Write ``dataset`` to ``path`` (.npz), atomically and byte-reproducibly."""
    arrays = {name: np.ascontiguousarray(getattr(dataset, name), dtype=dtype)
              for name, (dtype, _) in _ARRAYS.items()}
    arrays['params'] = np.array(json.dumps(dataset.params, sort_keys=True))
    arrays['format_version'] = np.array(FORMAT_VERSION, dtype=np.int64)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, suffix='.tmp')
    try:
        with os.fdopen(fd, 'wb') as f, zipfile.ZipFile(f, 'w', zipfile.ZIP_DEFLATED) as zf:
            for name, array in arrays.items():
                info = zipfile.ZipInfo(name + '.npy', date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                with zf.open(info, 'w', force_zip64=True) as member:
                    np.lib.format.write_array(member, array, allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _fail(path, message):
    raise DatasetError(f'{path}: {message}')


def load_dataset(path: str) -> Dataset:
    """Read and validate a data set file; raises :class:`DatasetError` naming the problem."""
    if not os.path.isfile(path):
        _fail(path, 'no such file')
    try:
        with np.load(path, allow_pickle=False) as npz:
            names = set(npz.files)
            missing = sorted((set(_ARRAYS) | {'params', 'format_version'}) - names)
            if missing:
                _fail(path, f'not a deep_learch data set: missing {", ".join(missing)}')
            raw = {name: npz[name] for name in names}
    except DatasetError:
        raise
    except ValueError as exc:
        if 'allow_pickle' in str(exc):
            _fail(path, 'holds pickled objects, which are refused (a data set is plain arrays)')
        _fail(path, f'truncated or not an .npz file ({exc})')
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        _fail(path, f'truncated or not an .npz file ({exc})')

    version = raw['format_version']
    if version.shape != () or version.dtype.kind != 'i' or int(version) != FORMAT_VERSION:
        _fail(path, f'format_version {version!r}, expected {FORMAT_VERSION}')
    try:
        params = json.loads(str(raw['params']))
    except (json.JSONDecodeError, TypeError) as exc:
        _fail(path, f'params is not JSON ({exc})')
    if not isinstance(params, dict) or params.get('kind') not in KINDS:
        _fail(path, f'params must name the data set kind, one of {", ".join(KINDS)}')

    for name, (dtype, ndim) in _ARRAYS.items():
        array = raw[name]
        if array.dtype != dtype:
            _fail(path, f'{name} has dtype {array.dtype}, expected {np.dtype(dtype)}')
        if array.ndim != ndim:
            _fail(path, f'{name} has {array.ndim} dimensions, expected {ndim}')
    occ, cost = raw['occupancy'], raw['true_cost']
    n = len(occ)
    if n == 0 or occ.shape[1] == 0 or occ.shape[2] == 0:
        _fail(path, f'occupancy has shape {occ.shape}: no scenes')
    if cost.shape != occ.shape:
        _fail(path, f'true_cost has shape {cost.shape}, occupancy {occ.shape}')
    for name, shape in (('scene_ids', (n,)), ('scene_meta', (n, 3))):
        if raw[name].shape != shape:
            _fail(path, f'{name} has shape {raw[name].shape}, expected {shape} for {n} scenes')
    bad = ~np.isin(occ, VALUES)
    if bad.any():
        _fail(path, f'occupancy has values outside {VALUES}: {np.unique(occ[bad])[:5]}')
    if np.isnan(cost).any() or (cost <= 0).any():
        _fail(path, 'true_cost must be positive (inf in obstacles), found NaN or <= 0')

    points, offsets = raw['demo_points'], raw['demo_offsets']
    demo_scene, demo_cost = raw['demo_scene'], raw['demo_cost']
    d = len(demo_scene)
    if points.shape[1:] != (2,):
        _fail(path, f'demo_points has shape {points.shape}, expected [P, 2]')
    if len(offsets) != d + 1 or len(demo_cost) != d:
        _fail(path, f'mismatched demonstration counts: {len(offsets)} offsets, '
                    f'{d} scene indices, {len(demo_cost)} costs (expected D + 1, D, D)')
    if offsets[0] != 0 or offsets[-1] != len(points) or (np.diff(offsets) < 1).any():
        _fail(path, f'demo_offsets out of range: must rise from 0 to {len(points)} '
                    f'(the number of points), each demonstration at least one point')
    if d and (demo_scene.min() < 0 or demo_scene.max() >= n):
        _fail(path, f'demo_scene out of range: must lie in [0, {n})')
    h, w = occ.shape[1:]
    if not np.isfinite(points).all() or (points < 0).any() or (points[:, 0] > w).any() \
            or (points[:, 1] > h).any():
        _fail(path, f'demo_points must be finite and inside the map [0, {w}] x [0, {h}]')
    if not np.isfinite(demo_cost).all() or (demo_cost < 0).any():
        _fail(path, 'demo_cost must be finite and non-negative')
    return Dataset(occ, cost, raw['scene_ids'], raw['scene_meta'], points, offsets,
                   demo_scene, demo_cost, params)

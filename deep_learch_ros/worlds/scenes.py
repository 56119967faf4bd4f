"""
The three scene types of the paper: fully observable, lidar, object in motion.

A scene is what a data set stores per map: the occupancy the learner sees
(int8, :mod:`.occupancy` values), the hidden true cost (float32, ``inf`` in
obstacles) and a few numbers that describe it (``meta``: the lidar's pose, or
the moving object's centre and heading). Each generator is a pure function of
its random generator and parameters.
"""

from dataclasses import dataclass, field, replace
import math

import numpy as np

from .lidar import beam_angles, lidar_scan
from .occupancy import FREE, HEADING, OCCUPIED
from .shapes import disk, random_obstacles
from .true_cost import chomp_cost, CostParams, heading_term

KINDS = ('fully_observable', 'lidar', 'moving_object')


@dataclass(frozen=True)
class SceneParams:
    """Scene generation parameters; lengths are fractions of the grid size."""

    size: int = 32
    circles: tuple = (1, 3)
    radius: tuple = (0.05, 0.3)
    rectangles: tuple = (0, 2)
    side: tuple = (0.1, 0.3)
    #: Redraw a scene's obstacles (up to 20 times) while less is free than this.
    min_free_fraction: float = 0.45
    lidar_beams: int = 180
    lidar_fov: float = 2 * math.pi
    lidar_range: float = 0.75
    object_radius: tuple = (0.06, 0.12)
    heading_pixels: int = 3
    static_circles: tuple = (0, 2)
    cost: CostParams = field(default_factory=CostParams)


@dataclass(frozen=True)
class Scene:
    """One scene: ``occupancy`` int8 [H, W], ``true_cost`` float32 [H, W], ``meta`` [3]."""

    occupancy: np.ndarray
    true_cost: np.ndarray
    obstacles: np.ndarray
    meta: np.ndarray


def _obstacles(rng, params: SceneParams):
    for _ in range(20):
        mask, _ = random_obstacles(rng, params.size, params.circles, params.radius,
                                   params.rectangles, params.side)
        if 1 - mask.mean() >= params.min_free_fraction:
            break
    return mask


def fully_observable(rng: np.random.Generator, params: SceneParams) -> Scene:
    """Random circles and rectangles; the occupancy shows all of them."""
    obstacles = _obstacles(rng, params)
    occupancy = np.where(obstacles, OCCUPIED, FREE).astype(np.int8)
    cost = chomp_cost(obstacles, params.cost)
    return Scene(occupancy, cost.astype(np.float32), obstacles, np.zeros(3))


def lidar(rng: np.random.Generator, params: SceneParams) -> Scene:
    """Draw the same kind of scene, seen by a 2D lidar at a random free pose."""
    obstacles = _obstacles(rng, params)
    rows, cols = np.nonzero(~obstacles)
    k = rng.integers(len(rows))
    sensor = (cols[k] + rng.uniform(), rows[k] + rng.uniform())
    yaw = rng.uniform(-math.pi, math.pi)
    angles = beam_angles(yaw, params.lidar_beams, params.lidar_fov)
    occupancy = lidar_scan(obstacles, sensor, angles, params.lidar_range * params.size)
    cost = chomp_cost(obstacles, params.cost)
    return Scene(occupancy, cost.astype(np.float32), obstacles,
                 np.array([sensor[0], sensor[1], yaw]))


def heading_cells(size: int, cx: float, cy: float, radius: float, heading: float,
                  n_pixels: int) -> np.ndarray:
    """Return a bool mask of the short line of cells from the object's edge along its heading."""
    mask = np.zeros((size, size), dtype=bool)
    hx, hy = math.cos(heading), math.sin(heading)
    for k in range(4 * n_pixels):
        along = radius + 0.25 * (k + 0.5)
        c = int(math.floor(cx + along * hx))
        r = int(math.floor(cy + along * hy))
        if 0 <= r < size and 0 <= c < size:
            mask[r, c] = True
    return mask


def moving_object(rng: np.random.Generator, params: SceneParams) -> Scene:
    """
    Draw a moving disk whose heading is shown by a few pixels, among static circles.

    The true cost adds a term ahead of the object along its heading (see
    :func:`.true_cost.heading_term`), nothing behind it.
    """
    size = params.size
    static = _obstacles(rng, replace(params, circles=params.static_circles, rectangles=(0, 0)))
    # Redraw the object (bounded) until it and its heading line lie in the map,
    # clear of the static obstacles: a hidden heading could not be learned.
    for _ in range(50):
        radius = rng.uniform(*params.object_radius) * size
        cx, cy = rng.uniform(radius, size - radius, 2)
        heading = rng.uniform(-math.pi, math.pi)
        body = disk(size, cx, cy, radius)
        pixels = heading_cells(size, cx, cy, radius, heading, params.heading_pixels)
        tip = radius + params.heading_pixels
        inside = 0 <= cx + tip * math.cos(heading) < size and \
            0 <= cy + tip * math.sin(heading) < size
        if inside and not (static & (body | pixels)).any():
            break
    obstacles = static | body
    pixels &= ~obstacles
    occupancy = np.where(obstacles, OCCUPIED, FREE).astype(np.int8)
    occupancy[pixels] = HEADING
    cost = chomp_cost(obstacles, params.cost) + heading_term(size, cx, cy, radius, heading,
                                                             params.cost)
    return Scene(occupancy, cost.astype(np.float32), obstacles, np.array([cx, cy, heading]))


GENERATORS = {'fully_observable': fully_observable, 'lidar': lidar,
              'moving_object': moving_object}


def make_scene(kind: str, rng: np.random.Generator, params: SceneParams) -> Scene:
    """Draw one scene of data set type ``kind`` (one of :data:`KINDS`)."""
    try:
        generator = GENERATORS[kind]
    except KeyError:
        raise ValueError(f'unknown data set type {kind!r}; expected one of {", ".join(KINDS)}')
    return generator(rng, params)

"""
A simulated 2D lidar: what a sensor sees of a scene, by exact grid ray casting.

Each beam is traversed cell by cell (Amanatides and Woo's voxel walk): every
cell the beam passes through before its first obstacle cell is seen free, that
obstacle cell is seen occupied, the rest of the beam sees nothing. A beam
also ends at the sensor's range or the map's border. Cells no beam reached
stay unknown.
"""

import math

import numba
import numpy as np

from .occupancy import FREE, OCCUPIED, UNKNOWN


def beam_angles(yaw: float, n_beams: int, fov: float) -> np.ndarray:
    """Angles [n_beams] of the beams, spread evenly over ``fov`` centred on ``yaw``."""
    if fov >= 2 * math.pi:
        return yaw + 2 * math.pi * np.arange(n_beams) / n_beams
    return yaw + fov * (np.arange(n_beams) / max(n_beams - 1, 1) - 0.5)


@numba.njit(cache=True, nogil=True)
def _cast(obstacles, sx, sy, angles, max_range, seen):
    h, w = obstacles.shape
    for a in angles:
        dx = math.cos(a)
        dy = math.sin(a)
        c = int(math.floor(sx))
        r = int(math.floor(sy))
        step_c = 1 if dx > 0 else -1
        step_r = 1 if dy > 0 else -1
        # Ray parameter (= distance) at the next vertical and horizontal grid line.
        if dx != 0.0:
            t_c = ((c + (1 if dx > 0 else 0)) - sx) / dx
            dt_c = abs(1.0 / dx)
        else:
            t_c = np.inf
            dt_c = np.inf
        if dy != 0.0:
            t_r = ((r + (1 if dy > 0 else 0)) - sy) / dy
            dt_r = abs(1.0 / dy)
        else:
            t_r = np.inf
            dt_r = np.inf
        while 0 <= r < h and 0 <= c < w:
            if obstacles[r, c]:
                seen[r, c] = OCCUPIED
                break
            seen[r, c] = FREE
            if t_c < t_r:
                if t_c > max_range:
                    break
                c += step_c
                t_c += dt_c
            else:
                if t_r > max_range:
                    break
                r += step_r
                t_r += dt_r


def lidar_scan(obstacles: np.ndarray, sensor_xy, angles: np.ndarray,
               max_range: float) -> np.ndarray:
    """
    Return the occupancy int8 [H, W] a lidar at ``sensor_xy`` sees of ``obstacles``.

    ``obstacles`` bool [H, W]; ``angles`` [n] beam directions in radians
    (counter-clockwise from +x); ``max_range`` in cells. Values are
    ``FREE``, ``OCCUPIED`` or ``UNKNOWN``.
    """
    seen = np.full(obstacles.shape, UNKNOWN, dtype=np.int8)
    _cast(np.ascontiguousarray(obstacles, dtype=np.bool_), float(sensor_xy[0]),
          float(sensor_xy[1]), np.asarray(angles, dtype=np.float64), float(max_range), seen)
    return seen

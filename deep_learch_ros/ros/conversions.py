"""
Conversions between the core's arrays and ROS messages (nav_msgs, geometry_msgs).

Cost in an OccupancyGrid (shared by ``true_cost`` and ``learned_costmap``):
``value = min(99, round(99 * cost / cost_max))`` for a finite cost, 100 for an
obstacle (``inf``, lethal), -1 unknown. Back: ``cost = max(value, 1) * cost_max / 99``
(a value 0 plans as the cheapest cost, so costs stay positive), 100 is ``inf``,
-1 takes ``unknown_cost``. ``cost_max`` defaults to 10 (the true cost's scale:
1 in open space, 5 beside obstacles, more ahead of a moving object). A nav2
static layer with ``trinary_costmap: false`` reads such a grid as it is.

Grid geometry follows REP 103 and nav2's map_server: cell (r, c) of the array is
``data[r * width + c]``, its corner at ``origin + (c, r) * resolution``; grid
coordinates (x = column, y = row, in cells) map to metres by
``origin + resolution * (x, y)``. A rotated origin is refused (not supported).
"""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
import numpy as np

DEFAULT_COST_MAX = 10.0
LETHAL = 100
UNKNOWN = -1
#: Refuse a declared grid larger than this many cells before allocating it.
MAX_CELLS = 4096 * 4096


class GridMessageError(ValueError):
    """A message cannot be turned into a grid: the reason is in the text."""


def cost_to_values(cost: np.ndarray, cost_max: float = DEFAULT_COST_MAX) -> np.ndarray:
    """Return int8 [H, W] OccupancyGrid values for costs [H, W] (``inf`` lethal, NaN unknown)."""
    cost = np.asarray(cost, dtype=np.float64)
    finite = np.isfinite(cost)
    values = np.full(cost.shape, UNKNOWN, dtype=np.int8)
    values[finite] = np.minimum(99, np.round(99.0 * np.maximum(cost[finite], 0) / cost_max))
    values[np.isposinf(cost)] = LETHAL
    return values


def values_to_cost(values: np.ndarray, cost_max: float = DEFAULT_COST_MAX,
                   unknown_cost: float = None) -> np.ndarray:
    """Return float64 costs [H, W] for OccupancyGrid values [H, W] (see the module doc)."""
    values = np.asarray(values, dtype=np.int16)
    cost = np.maximum(values, 1) * (cost_max / 99.0)
    cost[values == LETHAL] = np.inf
    unknown = values == UNKNOWN
    cost[unknown] = np.inf if unknown_cost is None else unknown_cost
    return cost


def check_grid(msg: OccupancyGrid) -> None:
    """Raise :class:`GridMessageError` unless ``msg`` is a well-formed, usable grid."""
    info = msg.info
    w, h = int(info.width), int(info.height)
    if w == 0 or h == 0:
        raise GridMessageError(f'grid is {w}x{h}: empty')
    if w * h > MAX_CELLS:
        raise GridMessageError(f'grid of {w}x{h} cells exceeds the limit of {MAX_CELLS}')
    if len(msg.data) != w * h:
        raise GridMessageError(f'data has {len(msg.data)} values, width x height = {w * h}')
    res = float(info.resolution)
    if not math.isfinite(res) or res <= 0:
        raise GridMessageError(f'resolution {res} is not a positive number')
    p, q = info.origin.position, info.origin.orientation
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)):
        raise GridMessageError('origin has a NaN or infinite coordinate')
    if abs(q.x) > 1e-6 or abs(q.y) > 1e-6 or abs(q.z) > 1e-6 or abs(abs(q.w) - 1) > 1e-6:
        raise GridMessageError('rotated grid origins are not supported')
    data = np.asarray(msg.data, dtype=np.int16)
    if data.size and (data.min() < -1 or data.max() > 100):
        raise GridMessageError('values outside -1..100')


def grid_values(msg: OccupancyGrid) -> np.ndarray:
    """Return the values [H, W] int8 of a checked grid (row 0 at the origin)."""
    check_grid(msg)
    return np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)


def make_grid(values: np.ndarray, resolution: float, origin_xy, frame_id: str,
              stamp: Time) -> OccupancyGrid:
    """Return an OccupancyGrid of int8 ``values`` [H, W], map_load_time = header stamp."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = (int(v) for v in values.shape)
    msg.info.origin.position.x = float(origin_xy[0])
    msg.info.origin.position.y = float(origin_xy[1])
    msg.info.origin.orientation.w = 1.0
    msg.data = np.ascontiguousarray(values, dtype=np.int8).ravel().tolist()
    return msg


def metres_to_grid(info, x: float, y: float):
    """Return grid coordinates (cells) of the point (x, y) in metres, map frame."""
    return ((x - info.origin.position.x) / info.resolution,
            (y - info.origin.position.y) / info.resolution)


def grid_to_metres(info, points: np.ndarray) -> np.ndarray:
    """Return points [n, 2] in metres for grid coordinates [n, 2]."""
    origin = np.array([info.origin.position.x, info.origin.position.y])
    return origin + info.resolution * np.asarray(points, dtype=np.float64)


def make_pose(x: float, y: float, frame_id: str = 'map', stamp: Time = None) -> PoseStamped:
    """Return a PoseStamped at (x, y) metres in ``frame_id``, facing +x (a GetPlan end)."""
    pose = PoseStamped()
    pose.header.frame_id = frame_id
    if stamp is not None:
        pose.header.stamp = stamp
    pose.pose.position.x, pose.pose.position.y = float(x), float(y)
    pose.pose.orientation.w = 1.0
    return pose


def make_path(points_m: np.ndarray, frame_id: str, stamp: Time, pool: list = None) -> Path:
    """
    Return a nav_msgs/Path through points [n, 2] in metres, poses facing along it.

    ``pool``: PoseStamped objects to fill instead of making new ones (making them is
    most of the cost), grown as needed. The Path built from it before is
    overwritten, so pass one only where that Path is already serialised: a
    service reply is, once the callback that built it has returned.
    """
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    points_m = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    n = len(points_m)
    # Each pose faces from the point before it to the point after it (its own at
    # the ends); the yaw's half angle gives the quaternion about z.
    ahead = points_m[np.minimum(np.arange(1, n + 1), n - 1)]
    behind = points_m[np.maximum(np.arange(-1, n - 1), 0)]
    half = 0.5 * np.arctan2(ahead[:, 1] - behind[:, 1], ahead[:, 0] - behind[:, 0])
    poses = [] if pool is None else pool
    while len(poses) < n:
        poses.append(PoseStamped())
    # Plain floats, one loop, each nested message fetched once: rclpy's property
    # getters and setters are the rest of the cost.
    header = msg.header
    for stamped, x, y, qz, qw in zip(poses, points_m[:, 0].tolist(), points_m[:, 1].tolist(),
                                     np.sin(half).tolist(), np.cos(half).tolist()):
        stamped.header = header
        pose = stamped.pose
        position, orientation = pose.position, pose.orientation
        position.x = x
        position.y = y
        orientation.z = qz
        orientation.w = qw
    msg.poses = poses[:n]
    return msg


def path_points(msg: Path) -> np.ndarray:
    """Return the (x, y) positions [n, 2] in metres of a Path's poses."""
    return np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses],
                    dtype=np.float64).reshape(-1, 2)


def stamp_key(stamp) -> int:
    """Return a time stamp as integer nanoseconds (a dictionary key)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)

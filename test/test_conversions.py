"""Message conversions: the shared cost mapping, grid checks, poses and serialized stamps."""

import math

from builtin_interfaces.msg import Time
from deep_learch_ros.online_training.scene_buffer import serialized_stamp_key
from deep_learch_ros.ros.conversions import (check_grid, cost_to_values, grid_to_metres,
                                             GridMessageError, make_grid, make_path,
                                             metres_to_grid, path_points, values_to_cost)
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import serialize_message


def test_cost_mapping_is_linear_lethal_and_unknown():
    cost = np.array([[0.0, 1.0, 5.0, 10.0, 25.0, np.inf, np.nan]])
    values = cost_to_values(cost, cost_max=10.0)
    assert values.tolist() == [[0, 10, 50, 99, 99, 100, -1]]
    back = values_to_cost(values, cost_max=10.0, unknown_cost=3.0)
    np.testing.assert_allclose(back[0, :5], np.array([1, 10, 50, 99, 99]) * 10 / 99)
    assert back[0, 5] == np.inf and back[0, 6] == 3.0
    assert values_to_cost(values)[0, 6] == np.inf          # unknown lethal by default
    # Round trip within half a quantum for costs in range.
    rng = np.random.default_rng(0)
    c = rng.uniform(0.2, 10, (50, 50))
    assert np.abs(values_to_cost(cost_to_values(c)) - c).max() <= 0.5 * 10 / 99 + 1e-12


def _grid(**changes):
    msg = make_grid(np.zeros((4, 5), np.int8), 0.5, (1.0, -2.0), 'map', Time(sec=3))
    for key, value in changes.items():
        obj, attr = {'width': (msg.info, 'width'), 'height': (msg.info, 'height'),
                     'resolution': (msg.info, 'resolution'),
                     'ox': (msg.info.origin.position, 'x'),
                     'qz': (msg.info.origin.orientation, 'z'), 'data': (msg, 'data')}[key]
        setattr(obj, attr, value)
    return msg


@pytest.mark.parametrize('changes, message', [
    ({'data': [0] * 19}, 'data has 19 values'),
    ({'width': 0, 'data': []}, 'empty'),
    ({'width': 100000, 'height': 100000}, 'exceeds the limit'),
    ({'resolution': 0.0}, 'resolution'),
    ({'resolution': -1.0}, 'resolution'),
    ({'resolution': float('nan')}, 'resolution'),
    ({'resolution': float('inf')}, 'resolution'),
    ({'ox': float('nan')}, 'NaN'),
    ({'qz': 0.5}, 'rotated'),
])
def test_malformed_grids_are_refused_with_the_reason(changes, message):
    with pytest.raises(GridMessageError, match=message):
        check_grid(_grid(**changes))


def test_out_of_range_values_are_refused():
    msg = _grid()
    data = list(msg.data)
    data[3] = -5
    msg.data = data
    with pytest.raises(GridMessageError, match='outside -1..100'):
        check_grid(msg)


def test_poses_and_paths_round_trip_through_metres():
    info = _grid().info
    points = np.array([(0.0, 0.0), (2.5, 1.0), (5.0, 4.0)])
    metres = grid_to_metres(info, points)
    np.testing.assert_allclose(metres[1], (1.0 + 1.25, -2.0 + 0.5))
    x, y = metres_to_grid(info, *metres[2])
    assert (x, y) == pytest.approx((5.0, 4.0))
    msg = make_path(metres, 'map', Time(sec=9))
    np.testing.assert_allclose(path_points(msg), metres)
    yaw = 2 * math.atan2(msg.poses[0].pose.orientation.z, msg.poses[0].pose.orientation.w)
    assert yaw == pytest.approx(math.atan2(1.0, 2.5))


def test_the_stamp_is_read_from_serialized_bytes():
    msg = Path()
    msg.header.stamp = Time(sec=123456, nanosec=789)
    msg.header.frame_id = 'a_long_frame_name'
    assert serialized_stamp_key(serialize_message(msg)) == 123456 * 10 ** 9 + 789

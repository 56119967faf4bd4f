"""
The ``world_publisher`` node: scenes of one data set type as ``occupancy`` and ``true_cost``.

Each scene is published once on both topics (nav_msgs/OccupancyGrid, reliable +
transient_local, depth 1) with one unique ``info.map_load_time``, which names the scene
for the rest of the graph. Scenes come from a data set file (``data_file``, in order,
wrapping around) or are drawn on the fly: scene k of ``seed`` is the same scene as row k
of ``deep-learch generate --seed`` with the same type and size. A scene is published every
``1 / rate`` seconds, or, with ``rate`` 0, on each call of ``~/next`` (std_srvs/Trigger).
"""

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import OccupancyGrid
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.time import Time
from std_srvs.srv import Trigger

from ..ros.conversions import cost_to_values, make_grid
from ..ros.diagnostics import make_status, WORLD_STATUS
from ..ros.parameters import declare, float_range, int_range
from ..ros.qos import EVERY_SCENE
from ..ros.spin import run_node
from ..worlds import DatasetError, KINDS, load_dataset, make_scene
from ..worlds.generate import params_with, scene_streams


class WorldPublisher(Node):
    """Publish one scene at a time: occupancy and its true cost, stamped alike."""

    def __init__(self, **kwargs):
        super().__init__('world_publisher', **kwargs)
        ro = {'read_only': True}
        declare(self, 'dataset', 'fully_observable', ParameterDescriptor(
            description=f'data set type: {", ".join(KINDS)}', **ro))
        declare(self, 'data_file', '', ParameterDescriptor(
            description='read scenes from this data set .npz instead of drawing them', **ro))
        declare(self, 'size', 32, ParameterDescriptor(
            description='grid side in cells, for drawn scenes',
            **int_range(8, 1024), **ro))
        declare(self, 'seed', 0, ParameterDescriptor(
            description='scene seed', **int_range(0, 2 ** 31 - 1), **ro))
        declare(self, 'resolution', 0.1, ParameterDescriptor(
            description='metres per cell', **float_range(1e-4, 100.0),
            **ro))
        declare(self, 'origin_x', 0.0, ParameterDescriptor(
            description='map origin x in metres', **float_range(-1e6, 1e6),
            **ro))
        declare(self, 'origin_y', 0.0, ParameterDescriptor(
            description='map origin y in metres', **float_range(-1e6, 1e6),
            **ro))
        declare(self, 'frame_id', 'map', ParameterDescriptor(
            description='frame of the grids', **ro))
        declare(self, 'cost_max', 10.0, ParameterDescriptor(
            description='cost of grid value 99 (the shared linear cost mapping)',
            **float_range(1e-6, 1e6), **ro))
        declare(self, 'rate', 2.0, ParameterDescriptor(
            description='scenes per second; 0 publishes only on ~/next',
            **float_range(0.0, 1000.0)))
        self.add_post_set_parameters_callback(self._on_parameters_set)

        kind = self.get_parameter('dataset').value
        if kind not in KINDS:
            raise ValueError(f'dataset must be one of {", ".join(KINDS)}, got {kind!r}')
        self._kind = kind
        self._dataset = None
        path = self.get_parameter('data_file').value
        if path:
            self._dataset = load_dataset(path)        # DatasetError: refuse to start
            self._kind = self._dataset.kind
        self._params = params_with(self.get_parameter('size').value)
        self.scene_index = 0
        self._last_stamp = 0
        self._occupancy_pub = self.create_publisher(OccupancyGrid, 'occupancy', EVERY_SCENE)
        self._cost_pub = self.create_publisher(OccupancyGrid, 'true_cost', EVERY_SCENE)
        self.create_service(Trigger, '~/next', self._on_next)
        self._timer = None
        self._set_rate(self.get_parameter('rate').value)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(1.0, lambda: self._diag_pub.publish(make_status(
            self, WORLD_STATUS, True, 'publishing', {'scenes': self.scene_index})))

    def _on_parameters_set(self, params):
        # After rclpy accepted them (type and range of the descriptors): apply.
        for p in params:
            if p.name == 'rate':
                self._set_rate(p.value)

    def _set_rate(self, rate: float):
        if getattr(self, '_timer', None) is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        if rate > 0:
            self._timer = self.create_timer(1.0 / rate, self.publish_next)

    def _scene(self, k: int):
        if self._dataset is not None:
            row = k % self._dataset.n_scenes
            return self._dataset.occupancy[row], self._dataset.true_cost[row]
        scene_rng, _ = scene_streams(self.get_parameter('seed').value, k)
        scene = make_scene(self._kind, scene_rng, self._params)
        return scene.occupancy, scene.true_cost

    def _unique_stamp(self):
        now = self.get_clock().now().nanoseconds
        self._last_stamp = max(now, self._last_stamp + 1)
        return Time(nanoseconds=self._last_stamp).to_msg()

    def publish_next(self) -> int:
        """Publish the next scene; returns its index."""
        occupancy, true_cost = self._scene(self.scene_index)
        stamp = self._unique_stamp()
        g = self.get_parameter
        origin = (g('origin_x').value, g('origin_y').value)
        args = (g('resolution').value, origin, g('frame_id').value, stamp)
        self._occupancy_pub.publish(make_grid(occupancy, *args))
        self._cost_pub.publish(make_grid(cost_to_values(true_cost, g('cost_max').value), *args))
        index = self.scene_index
        self.scene_index += 1
        return index

    def _on_next(self, request, response):
        index = self.publish_next()
        response.success = True
        response.message = f'published scene {index}'
        return response


def main(args=None):
    """Run the node until Ctrl-C or SIGTERM."""
    run_node(WorldPublisher, args, fatal=(DatasetError, ValueError), name='world_publisher')


if __name__ == '__main__':
    main()

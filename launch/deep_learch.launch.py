"""
The whole graph on a ROS install: ``ros2 launch deep_learch_ros deep_learch.launch.py``.

World, expert (the planner executable as node ``expert`` on ``true_cost``, serving
``expert/get_plan``), demonstrator, learner and the users' planner (on
``learned_costmap``, serving ``get_plan``). Every name is relative, so
``namespace:=robot1`` moves the whole graph; a second graph in another namespace beside
it neither hears nor answers the first. ``ros2 launch deep_learch_ros
deep_learch.launch.py --show-args`` lists the arguments. The learner takes the
package's defaults for the ``dataset`` (six ``conv_only`` layers on lidar, the
heading branch on moving_object) over the parameter file's; the ``layers``
argument over both.
"""

from deep_learch_ros.learning.kind_defaults import kind_settings
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node, PushRosNamespace, SetParameter
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = [
    ('namespace', '', 'namespace of the whole graph (empty: the root)'),
    ('use_sim_time', 'false', 'every node on /clock time'),
    ('params_file',
     PathJoinSubstitution([FindPackageShare('deep_learch_ros'), 'config', 'deep_learch.yaml']),
     'parameter file (ros2 params format, /** keys) for every node'),
    ('dataset', 'fully_observable', 'scenes: fully_observable | lidar | moving_object'),
    ('model', 'conv_only', 'learner network: conv_only | conv_deconv | conv_deconv_linear'),
    ('layers', '', "learner conv_only's 3x3 layers (empty: the dataset's default, else the "
                   "parameter file's)"),
    ('checkpoint', '', 'learner checkpoint file, resumed from and written every iteration '
                       '(empty: none)'),
    ('log_level', 'info', 'log level of every node: debug | info | warn | error'),
]


def learner_overrides(context) -> dict:
    """Return the learner's parameters that the launch arguments set."""
    def arg(name):
        return LaunchConfiguration(name).perform(context)
    values = {'model': arg('model'), 'checkpoint': arg('checkpoint'),
              **kind_settings(arg('dataset'))}
    layers = arg('layers')
    if layers:
        if not layers.isdigit():
            raise ValueError(f'launch argument layers must be a whole number, not {layers!r}')
        values['layers'] = int(layers)
    return values


def learner(common: dict, params):
    """Return the learner's action: its node, made once the launch arguments are known."""
    def make(context):
        return [Node(executable='learner', name='learner',
                     parameters=[params, learner_overrides(context)], **common)]
    return OpaqueFunction(function=make)


def generate_launch_description():
    """Return the arguments and the five nodes, grouped under ``namespace``."""
    arg = LaunchConfiguration
    params = arg('params_file')
    common = {'package': 'deep_learch_ros', 'output': 'screen',
              'ros_arguments': ['--log-level', arg('log_level')]}
    nodes = GroupAction([
        PushRosNamespace(arg('namespace')),
        SetParameter('use_sim_time', arg('use_sim_time')),
        Node(executable='world_publisher', name='world_publisher',
             parameters=[params, {'dataset': arg('dataset')}], **common),
        Node(executable='planner', name='expert', parameters=[params],
             remappings=[('get_plan', 'expert/get_plan'), ('plan', 'expert/plan')], **common),
        Node(executable='demonstrator', name='demonstrator', parameters=[params], **common),
        learner(common, params),
        Node(executable='planner', name='planner', parameters=[params], **common),
    ])
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in ARGUMENTS] + [nodes])

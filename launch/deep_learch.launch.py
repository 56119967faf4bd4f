"""Launch the whole graph on a ROS install: ros2 launch deep_learch_ros deep_learch.launch.py."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    """Return the graph: world, expert planner, demonstrator, learner, users' planner."""
    config = os.path.join(get_package_share_directory('deep_learch_ros'), 'config',
                          'deep_learch.yaml')
    return LaunchDescription([
        Node(package='deep_learch_ros', executable='world_publisher', parameters=[config]),
        Node(package='deep_learch_ros', executable='planner', namespace='expert',
             parameters=[config]),
        Node(package='deep_learch_ros', executable='demonstrator', parameters=[config]),
        Node(package='deep_learch_ros', executable='learner', parameters=[config]),
        Node(package='deep_learch_ros', executable='planner', parameters=[config]),
    ])

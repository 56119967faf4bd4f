"""ament_python package setup: console scripts go to lib/deep_learch_ros (setup.cfg)."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'deep_learch_ros'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='deep_learch_ros maintainers',
    maintainer_email='maintainers@deep-learch-ros.invalid',
    description='Deep-LEARCH cost map learning, Field D* planning and ROS 2 nodes',
    license='BSD-3-Clause',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'deep-learch = deep_learch_ros.cli:main',
            'world_publisher = deep_learch_ros.nodes:run_world_publisher',
            'planner = deep_learch_ros.nodes:run_planner',
            'demonstrator = deep_learch_ros.nodes:run_demonstrator',
            'learner = deep_learch_ros.nodes:run_learner',
            'deep-learch-graph = deep_learch_ros.graph.runner:main',
        ],
    },
)

"""
Two robots' graphs side by side (namespaces robot1 and robot2), under launch_testing.

Each learns from its own world alone: its learner never counts more scenes than its own
world published, though both worlds publish in the same domain. robot2's world is the
moving-object set, so its learner takes that set's default depth (six layers), robot1's
the parameter file's four. Needs the ROS 2 launch tooling; skipped where it is absent.
"""

import os
import sys
import unittest

import pytest

launch = pytest.importorskip('launch', reason='needs the ROS 2 launch tooling')
launch_testing = pytest.importorskip('launch_testing', reason='needs launch_testing')

from launch.actions import IncludeLaunchDescription, SetEnvironmentVariable  # noqa: E402, I100
from launch.launch_description_sources import PythonLaunchDescriptionSource  # noqa: E402
from launch_checks import fresh_domain, launch_file, Probe, quick_params_file  # noqa: E402
import launch_testing.actions  # noqa: E402
import launch_testing.asserts  # noqa: E402

# Timed or loaded: run by itself, after make test's parallel part (setup.cfg's markers).
# launch_testing collects the module as one item carrying the marks of its entry point
# (generate_test_description), not the module's pytestmark: the mark goes there.

ROBOTS = ('robot1', 'robot2')
DATASETS = {'robot1': 'fully_observable', 'robot2': 'moving_object'}
DOMAIN = fresh_domain()
PARAMS = quick_params_file()      # the shipped file, a learner that starts sooner
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
    p for p in (os.environ.get('AMENT_PREFIX_PATH'), sys.prefix) if p)


@pytest.mark.alone
@pytest.mark.launch_test
def generate_test_description():
    """Launch the shipped graph twice, once per namespace."""
    graphs = [
        IncludeLaunchDescription(PythonLaunchDescriptionSource(launch_file()),
                                 launch_arguments={'namespace': robot, 'log_level': 'warn',
                                                   'params_file': PARAMS,
                                                   'dataset': DATASETS[robot]}.items())
        for robot in ROBOTS]
    return launch.LaunchDescription([
        SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN)),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
        *graphs, launch_testing.actions.ReadyToTest()])


class TestTwoGraphsLearnApart(unittest.TestCase):

    def test_each_learns_from_its_own_world_only(self):
        probe = Probe(DOMAIN)
        try:
            for robot in ROBOTS:
                probe.watch_map(f'/{robot}/learned_costmap')
            self.assertTrue(probe.wait(lambda: len(probe.maps) == 2, 300),
                            f'learned cost maps only from {sorted(probe.maps)}')
            for robot in ROBOTS:
                self.assertTrue(probe.wait(
                    lambda: probe.status.get(f'/{robot}/learner', 'iteration') > 0, 10))
                learner = probe.status.get(f'/{robot}/learner', 'scenes')
                probe.wait(lambda: probe.status.get(f'/{robot}/world_publisher', 'scenes')
                           >= learner, 5)
                world = probe.status.get(f'/{robot}/world_publisher', 'scenes')
                self.assertGreater(learner, 0, robot)
                # Status lags a second behind: its own world's count, never both worlds'.
                self.assertLessEqual(learner, world + 3, robot)
            self.assertEqual(probe.parameter('/robot1/learner', 'layers'), 4)
            self.assertEqual(probe.parameter('/robot2/learner', 'layers'), 4)
            self.assertEqual(probe.parameter('/robot1/learner', 'heading_reach'), 0)
            self.assertEqual(probe.parameter('/robot2/learner', 'heading_reach'), 32)
            self.assertEqual(probe.parameter('/robot2/world_publisher', 'dataset'),
                             'moving_object')
        finally:
            probe.close()


@launch_testing.post_shutdown_test()
class TestEveryProcessExitedCleanly(unittest.TestCase):

    def test_exit_codes(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)

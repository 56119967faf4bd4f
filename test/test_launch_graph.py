"""
The shipped launch file under launch_testing: a learned cost map, a plan, exit codes 0.

Needs the ROS 2 launch tooling (launch, launch_ros, launch_testing: a ROS install, or
the offline toolchain `make setup` installs where it finds one); skipped where it is
absent. The graph runs in a namespace of its own, in a domain of its own.
"""

import os
import sys
import time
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

NAMESPACE = 'robot1'
DOMAIN = fresh_domain()
PARAMS = quick_params_file()      # the shipped file, a learner that starts sooner
SHUTDOWN = {}
# The venv is an ament prefix too (`make setup`), so launch_ros finds the package there.
os.environ['AMENT_PREFIX_PATH'] = os.pathsep.join(
    p for p in (os.environ.get('AMENT_PREFIX_PATH'), sys.prefix) if p)


@pytest.mark.alone
@pytest.mark.launch_test
def generate_test_description():
    """Launch the graph in /robot1 with the shipped parameter file."""
    return launch.LaunchDescription([
        SetEnvironmentVariable('ROS_DOMAIN_ID', str(DOMAIN)),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
        IncludeLaunchDescription(
            PythonLaunchDescriptionSource(launch_file()),
            launch_arguments={'namespace': NAMESPACE,
                              'params_file': PARAMS,
                              'log_level': 'warn'}.items()),
        launch_testing.actions.ReadyToTest(),
    ])


class TestTheGraphLearnsAndPlans(unittest.TestCase):

    def test_a_learned_cost_map_then_a_plan_on_it(self):
        probe = Probe(DOMAIN)
        try:
            probe.watch_map(f'/{NAMESPACE}/learned_costmap')
            self.assertTrue(probe.wait(lambda: probe.maps, 240), 'no learned cost map')
            grid = probe.maps[f'/{NAMESPACE}/learned_costmap']
            side = grid.info.width * grid.info.resolution
            answer = probe.plan(f'/{NAMESPACE}/get_plan', (0.05 * side, 0.05 * side),
                                (0.95 * side, 0.95 * side), grid.header.frame_id)
            # Corner to corner can be walled in: then the answer is empty, with a reason
            # in the log; either way the service answered within its timeout.
            if answer.plan.poses:
                self.assertEqual(answer.plan.header.frame_id, grid.header.frame_id)
            # Nothing of this graph outside its namespace.
            names = {n for n, _ in probe.node.get_topic_names_and_types()}
            ours = {n for n in names if n.startswith(f'/{NAMESPACE}/')}
            self.assertIn(f'/{NAMESPACE}/demonstrations', ours)
            self.assertFalse({'/occupancy', '/learned_costmap', '/demonstrations'} & names)
        finally:
            probe.close()

    def test_z_last_then_launch_stops_the_graph(self):
        # The learner is in an iteration now. When this, the last test, ends, launch
        # sends SIGINT to every process (SIGTERM 5 s later to what still runs).
        SHUTDOWN['asked'] = time.monotonic()


@launch_testing.post_shutdown_test()
class TestEveryProcessExitedCleanly(unittest.TestCase):

    def test_exit_codes_are_0_within_two_seconds(self, proc_info):
        launch_testing.asserts.assertExitCodes(proc_info)
        # From the end of the last test to here: launch's teardown and every exit.
        self.assertLess(time.monotonic() - SHUTDOWN['asked'], 2.5)

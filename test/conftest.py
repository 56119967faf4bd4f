"""
Test set-up shared by every test module.

Every process a test starts that may create a ROS node talks DDS on loopback
only, in a domain of its own, so parallel runs never hear each other and no
discovery traffic leaves the machine.
"""

import os

from deep_learch_ros.planning import plan, plan_many
import numpy as np
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# The caller's domain, if set (the tests take the ids after it); else one by process id.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


@pytest.fixture(scope='session', autouse=True)
def compiled_planner():
    """
    Compile (or load from numba's cache) the planner once, before any test times a request.

    A fresh clone has no numba cache: the first plan of a run compiles Field D* for tens
    of seconds on a loaded 2-core machine, and a test that gives a GetPlan answer 10 s
    failed on it (the first planner test of a clean clone's run beside another suite).
    Every later process loads the compiled code from the cache this writes.
    """
    plan(np.ones((4, 4)), (0.5, 0.5), (3.5, 3.5))
    plan_many(np.ones((2, 4, 4)), [(0.5, 0.5), (0.5, 0.5)], [(3.5, 3.5), (3.5, 3.5)])

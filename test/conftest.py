"""
Test set-up shared by every test module.

Every process a test starts that may create a ROS node talks DDS on loopback
only, in a domain of its own, so parallel runs never hear each other and no
discovery traffic leaves the machine.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
# The caller's domain, if set (the tests take the ids after it); else one by process id.
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 100))
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

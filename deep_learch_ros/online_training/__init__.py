"""
The learner node's machinery: what it has received, and the process it trains in.

The node stores serialized scenes and demonstrations (:mod:`.scene_buffer`) and
appends them to a journal (:mod:`.journal`); a child process (:mod:`.process`),
fed over a pipe by :mod:`.client` in the messages of :mod:`.protocol`, runs the
ROS-free iteration of :mod:`deep_learch_ros.learning.online` on them.
"""

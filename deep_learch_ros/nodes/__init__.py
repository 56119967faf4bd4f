"""ROS 2 nodes of deep_learch_ros: thin layers over the core (one module per node)."""

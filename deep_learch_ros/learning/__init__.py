"""Deep-LEARCH (ROS-free): cost networks, functional-gradient trainer, metrics, checkpoints."""

"""Occupancy values of the data sets, the same numbers a nav_msgs/OccupancyGrid carries."""

FREE = 0
OCCUPIED = 100
UNKNOWN = -1
#: The moving object's heading pixels: free space, drawn with a value of its own.
HEADING = 50

VALUES = (UNKNOWN, FREE, HEADING, OCCUPIED)

"""Exceptions raised by the planning core."""


class PlanningError(ValueError):
    """Base class of every error the planner raises on bad input or no path."""


class InvalidCostMapError(PlanningError):
    """The cost map is not a 2D array of positive costs (``inf`` marks obstacles)."""


class PointOutsideMapError(PlanningError):
    """A start or goal lies outside ``[0, W] x [0, H]`` or is not finite."""


class PointInObstacleError(PlanningError):
    """A start or goal touches only obstacle cells."""


class NoPathError(PlanningError):
    """The goal cannot be reached from the start."""

"""
Field D* planning on grids of per-cell costs (ROS-free; numpy and numba only).

See :mod:`deep_learch_ros.planning.field_dstar` for the coordinate conventions.
"""

from .errors import (InvalidCostMapError, NoPathError, PlanningError, PointInObstacleError,
                     PointOutsideMapError)
from .field_dstar import (BatchPlan, Plan, plan, plan_many, validate_cost, value_function,
                          Workspace)
from .geometry import cell_lengths, path_cost

__all__ = [
    'BatchPlan', 'InvalidCostMapError', 'NoPathError', 'Plan', 'PlanningError',
    'PointInObstacleError', 'PointOutsideMapError', 'cell_lengths', 'path_cost', 'plan',
    'plan_many', 'validate_cost', 'value_function', 'Workspace',
]

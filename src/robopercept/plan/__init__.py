"""Planning: A*/Dijkstra on grids, RRT / RRT-Connect / RRT* with smoothing, arm kinematics."""

from robopercept.plan.checkers import (
    CollisionChecker,
    DiscWorld,
    PlanningGrid,
    PointChecker,
    segments_clearance,
    segments_free,
)
from robopercept.plan.grid import GridPath, astar, clearance_cost, dijkstra

__all__ = [
    "CollisionChecker",
    "DiscWorld",
    "GridPath",
    "PlanningGrid",
    "PointChecker",
    "astar",
    "clearance_cost",
    "dijkstra",
    "segments_clearance",
    "segments_free",
]

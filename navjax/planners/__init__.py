"""Classical planning baselines on the true map (plain NumPy).

* :func:`occupancy_grid` / :class:`OccupancyGrid` - rasterised world;
  :func:`clearance` - exact signed distance to the nearest obstacle/wall;
  :class:`ClearanceField` - a certified clearance lower bound from a raster (fast checks);
  :func:`in_arena` / :func:`visible` - drop obstacles that lie wholly outside the arena.
* :func:`astar` - 8-connected A* (optional line-of-sight smoothing);
  :func:`optimal_path_length` - reference length for SPL.
* :func:`rrt_star` - RRT* on the exact geometry.
* :class:`PathFollower` - pure-pursuit controller for a differential drive.
"""

from .astar import astar, line_of_sight, optimal_path_length, prune_path
from .follow import PathFollower
from .grid import (BOX, CAPSULE, ClearanceField, OccupancyGrid, clearance, default_resolution, in_arena, obstacle_sdf,
                   occupancy_grid, visible, wall_sdf)
from .result import PlanResult, polyline_length
from .rrt_star import rrt_star

__all__ = [
    "BOX", "CAPSULE", "ClearanceField", "OccupancyGrid", "PathFollower", "PlanResult", "astar", "clearance", "default_resolution",
    "in_arena", "line_of_sight", "obstacle_sdf", "occupancy_grid", "optimal_path_length", "polyline_length",
    "prune_path", "rrt_star", "visible", "wall_sdf",
]

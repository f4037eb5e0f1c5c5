"""Classical baselines as host controllers: plan on the true map, follow the path with pure pursuit.

`PlannerController("astar")` plans with A* on an occupancy grid of each world (inflated by the
robot's radius plus `margin`, line-of-sight smoothed); `PlannerController("rrt_star")` plans with
RRT* on the exact geometry. Both then drive the path with `navjax.planners.PathFollower` at the
robot's speed limits, turning its (v, omega) back into the env's [-1, 1]^2 action.

They plan once, at the start, on the true obstacle poses: in static worlds that is a perfect map,
so they are an upper reference for a policy that sees only its lidar. Moving obstacles
(`dynamic`) are planned at their start poses and not re-planned.
"""

from __future__ import annotations

import time

import numpy as np

from navjax.config import EnvConfig
from navjax.evaluate.episodes import World
from navjax.planners import PathFollower, PlanResult, astar, occupancy_grid, rrt_star
from navjax.robot.actions import from_velocity

PLANNERS = ("astar", "rrt_star")


class PlannerController:
    """A* or RRT* on the true map of each world, plus a pure-pursuit path follower (host-side)."""

    def __init__(self, config: EnvConfig, planner: str = "astar", margin: float = 0.06, resolution: float = 0.05,
                 rrt_iterations: int = 1500, rrt_step: float = 0.3, lookahead: float = 0.25, seed: int = 0):
        if planner not in PLANNERS:
            raise ValueError(f"planner={planner!r}; allowed: {', '.join(PLANNERS)}")
        self.config, self.planner, self.margin, self.resolution = config, planner, margin, resolution
        self.rrt_iterations, self.rrt_step, self.lookahead, self.seed = rrt_iterations, rrt_step, lookahead, seed
        self.name = {"astar": "A*", "rrt_star": "RRT*"}[planner]
        self.followers: list[PathFollower | None] = []
        self.plans: list[PlanResult] = []
        self.info: dict = {}

    def plan(self, world: World, index: int = 0) -> PlanResult:
        """A path for the footprint centre from the world's start to its goal; a wider berth first
        (robot radius + margin), the bare radius when that leaves no way through."""
        result = PlanResult.failure()
        for clearance in (world.robot_radius + self.margin, world.robot_radius):
            if self.planner == "astar":
                grid = occupancy_grid(world.half_extent, world.kind, world.pos, world.yaw, world.size,
                                      self.resolution, inflate=clearance)
                result = astar(grid, world.start, world.goal, smooth=True)
            else:
                result = rrt_star(world.half_extent, world.kind, world.pos, world.yaw, world.size, world.start,
                                  world.goal, robot_radius=clearance, max_iters=self.rrt_iterations,
                                  step=self.rrt_step, rng=np.random.default_rng([self.seed, index]))
            if result.success:
                result.info["clearance"] = clearance
                return result
        return result

    def reset(self, worlds: list[World]) -> None:
        robot = self.config.robot
        self.plans, self.followers = [], []
        tick = time.perf_counter()
        for i, world in enumerate(worlds):
            plan = self.plan(world, i)
            self.plans.append(plan)
            self.followers.append(PathFollower(plan.path, lookahead=self.lookahead, v_max=robot.v_max,
                                               omega_max=robot.omega_max) if plan.success else None)
        failures = sum(f is None for f in self.followers)
        self.info = {"planner": self.planner, "plan_failures": failures,
                     "plan_ms_per_episode": 1e3 * (time.perf_counter() - tick) / max(len(worlds), 1)}

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        v = np.zeros(len(xy))
        omega = np.zeros(len(xy))
        for i in np.flatnonzero(active):
            follower = self.followers[i]
            if follower is not None:  # no plan: stand still (the episode times out)
                v[i], omega[i] = follower.command(float(xy[i, 0]), float(xy[i, 1]), float(yaw[i]))
        return from_velocity(v, omega, self.config.robot)

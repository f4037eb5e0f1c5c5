"""Classical baselines as host controllers: plan on the true map, follow the path with pure pursuit.

`PlannerController("astar")` plans with A* on an occupancy grid of each world (inflated by the
robot's radius plus `margin`, line-of-sight smoothed); `PlannerController("rrt_star")` plans with
RRT* on the exact geometry (or, in worlds with many obstacles such as the mazes, on a certified
clearance raster, `navjax.planners.ClearanceField`). Both then drive the path with
`navjax.planners.PathFollower` at the robot's speed limits, turning its (v, omega) back into the
env's [-1, 1]^2 action.

They plan once, at the start, on the true obstacle poses: in static worlds that is a perfect map,
so they are an upper reference for a policy that sees only its lidar. Moving obstacles
(`dynamic`, `maze_dynamic`) are planned at their start poses and not re-planned.

`ReplanningRRTStar` is paper 000's re-planned RRT* for worlds with moving obstacles: every
`replan_every` control steps (default: every 1 s of sim time) it plans again from the robot's
current position on a map holding the static obstacles plus every moving obstacle at its current
pose, inflated by `mover_margin`, and follows the new path.

Sizes scale with the world (`planner_defaults`): in the 4 x 4 m arenas a 5 cm A* grid and 1500
RRT* iterations of 0.3 m steps; in the 20 x 20 m mazes a 10 cm grid (at most 200 cells a side)
and 3000 iterations of 0.5 m steps. Unused obstacle slots parked outside the arena (a maze's
opened walls) are ignored by both planners (`navjax.planners.in_arena`).
"""

from __future__ import annotations

import math
import time

import numpy as np

from navjax.config import EnvConfig
from navjax.evaluate.episodes import World
from navjax.planners import (ClearanceField, PathFollower, PlanResult, astar, default_resolution, occupancy_grid,
                             rrt_star, visible)
from navjax.robot.actions import from_velocity

PLANNERS = ("astar", "rrt_star")
BASE_RESOLUTION = 0.05
"""A* grid cell (m) of the small arenas; larger worlds coarsen it to at most 200 cells a side."""
EXACT_RRT_MAX_OBSTACLES = 16
"""RRT* checks collisions on the exact geometry up to this many obstacles in the arena, and on a
`ClearanceField` raster (one gather per point instead of a distance per obstacle) above it."""


def planner_defaults(config: EnvConfig) -> dict:
    """The size-dependent planner settings of a scenario: A* grid `resolution` (m), RRT*
    `rrt_iterations` and `rrt_step` (m). The 4 x 4 m arenas keep the values their benchmarks were
    run with; worlds larger than 10 x 10 m (the 20 x 20 m mazes) get a coarser grid and a longer
    tree."""
    half = config.world.half_extent
    large = half > 5.0
    return {"resolution": default_resolution(half, BASE_RESOLUTION),
            "rrt_iterations": 3000 if large else 1500, "rrt_step": 0.5 if large else 0.3}


class PlannerController:
    """A* or RRT* on the true map of each world, plus a pure-pursuit path follower (host-side).

    `resolution`, `rrt_iterations`, `rrt_step`: None takes `planner_defaults(config)`. On a grid
    coarser than 5 cm the inflation grows by (resolution - 5 cm) / sqrt(2), so a line-of-sight
    shortcut (which may pass up to resolution / sqrt(2) closer to an obstacle than a free cell's
    centre) keeps the same guaranteed clearance as on the 5 cm grid."""

    def __init__(self, config: EnvConfig, planner: str = "astar", margin: float = 0.06,
                 resolution: float | None = None, rrt_iterations: int | None = None, rrt_step: float | None = None,
                 lookahead: float = 0.25, seed: int = 0):
        if planner not in PLANNERS:
            raise ValueError(f"planner={planner!r}; allowed: {', '.join(PLANNERS)}")
        defaults = planner_defaults(config)
        self.config, self.planner, self.margin = config, planner, margin
        self.resolution = defaults["resolution"] if resolution is None else resolution
        self.rrt_iterations = defaults["rrt_iterations"] if rrt_iterations is None else rrt_iterations
        self.rrt_step = defaults["rrt_step"] if rrt_step is None else rrt_step
        self.lookahead, self.seed = lookahead, seed
        self.name = {"astar": "A*", "rrt_star": "RRT*"}[planner]
        self.followers: list[PathFollower | None] = []
        self.plans: list[PlanResult] = []
        self.info: dict = {}

    def _grid_inflation(self, clearance: float) -> float:
        return clearance + max(self.resolution - BASE_RESOLUTION, 0.0) / math.sqrt(2.0)

    def _rrt_field(self, world: World) -> ClearanceField | None:
        """The clearance raster RRT* checks on in crowded worlds; None: the exact geometry."""
        if len(visible(world.half_extent, world.kind, world.pos, world.yaw, world.size)[0]) <= EXACT_RRT_MAX_OBSTACLES:
            return None
        return ClearanceField(world.half_extent, world.kind, world.pos, world.yaw, world.size, self.resolution)

    def plan(self, world: World, index: int = 0) -> PlanResult:
        """A path for the footprint centre from the world's start to its goal; a wider berth first
        (robot radius + margin), the bare radius when that leaves no way through."""
        result = PlanResult.failure()
        field = self._rrt_field(world) if self.planner == "rrt_star" else None
        for clearance in (world.robot_radius + self.margin, world.robot_radius):
            if self.planner == "astar":
                grid = occupancy_grid(world.half_extent, world.kind, world.pos, world.yaw, world.size,
                                      self.resolution, inflate=self._grid_inflation(clearance))
                result = astar(grid, world.start, world.goal, smooth=True)
            else:
                result = rrt_star(world.half_extent, world.kind, world.pos, world.yaw, world.size, world.start,
                                  world.goal, robot_radius=clearance, max_iters=self.rrt_iterations,
                                  step=self.rrt_step, rng=np.random.default_rng([self.seed, index]), field=field)
            if result.success:
                result.info["clearance"] = clearance
                return result
        return result

    def _follower(self, plan: PlanResult) -> PathFollower | None:
        robot = self.config.robot
        return PathFollower(plan.path, lookahead=self.lookahead, v_max=robot.v_max,
                            omega_max=robot.omega_max) if plan.success else None

    def reset(self, worlds: list[World]) -> None:
        self.plans, self.followers = [], []
        tick = time.perf_counter()
        for i, world in enumerate(worlds):
            plan = self.plan(world, i)
            self.plans.append(plan)
            self.followers.append(self._follower(plan))
        failures = sum(f is None for f in self.followers)
        self.info = {"planner": self.planner, "plan_failures": failures,
                     "plan_ms_per_episode": 1e3 * (time.perf_counter() - tick) / max(len(worlds), 1)}

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray, **world) -> np.ndarray:
        v = np.zeros(len(xy))
        omega = np.zeros(len(xy))
        for i in np.flatnonzero(active):
            follower = self.followers[i]
            if follower is not None:  # no plan: stand still (the episode times out)
                v[i], omega[i] = follower.command(float(xy[i, 0]), float(xy[i, 1]), float(yaw[i]))
        return from_velocity(v, omega, self.config.robot)


class ReplanningRRTStar(PlannerController):
    """RRT* re-planned around moving obstacles (paper 000's Env3 baseline), host-side.

    The static obstacles (walls, a maze's wall segments) are rasterised once per world into a
    `ClearanceField`. At the start and then every `replan_every` control steps of its episode it
    plans from the robot's current footprint centre to the goal on that field plus each moving
    obstacle as a disc at its *current* centre (read from the env state every step, see
    `rollout_host`), its radius grown by `mover_margin`, and follows the new path from there.

    * `replan_every`: control steps between plans; None = round(1 s / control_dt) (5 at 5 Hz).
    * `mover_margin` (m): extra radius of the movers; None = the farthest any mover travels in
      one re-planning period (its speed times replan_every * control_dt), 0.2 m in maze_dynamic.
    * Each re-plan first checks what is left of the current path on the new map (from the robot's
      position, with RRT*'s own certified edge test). If it is still free to the goal it stays the
      plan (refined by `improve_iterations` RRT* iterations, default 0); if a mover now stands on
      it, RRT* runs `replan_iterations` iterations (None = rrt_iterations // 10: 300 in the mazes)
      on a tree that starts with the free part of the old path and draws `path_bias` of its
      samples around the old path (execution-extended RRT), so it regrows along the old route and
      detours around the mover. `plan_counts` counts both kinds, `repairs` the searches.

    A re-plan that finds no path (e.g. the robot is already within the movers' margin) retries with
    the bare robot radius and un-grown movers, then keeps following the previous path. `history`
    holds, per world, every plan as (step, path, mover centres) with `record=True`; `plan_counts`
    the number of successful plans per world (the first included), `repairs` the re-plans that ran
    a tree search, `replan_failures` those that found nothing.
    """

    wants_obstacles = True

    def __init__(self, config: EnvConfig, replan_every: int | None = None, mover_margin: float | None = None,
                 replan_iterations: int | None = None, improve_iterations: int = 0, path_bias: float = 0.5,
                 record: bool = False, **options):
        super().__init__(config, "rrt_star", **options)
        self.name = "RRT* (re-planned)"
        self.replan_every = max(1, round(1.0 / config.control_dt)) if replan_every is None else int(replan_every)
        if self.replan_every < 1:
            raise ValueError(f"replan_every={replan_every}; must be >= 1 control step")
        slots = config.world.slots
        self.moving = np.flatnonzero(config.world.moving)
        self.mover_radius = np.array([slots[k].footprint_radius() for k in self.moving], np.float64)
        top_speed = max((slots[k].speed for k in self.moving), default=0.0)
        self.mover_margin = (top_speed * self.replan_every * config.control_dt if mover_margin is None
                             else float(mover_margin))
        self.replan_iterations = max(1, self.rrt_iterations // 10) if replan_iterations is None else replan_iterations
        self.improve_iterations = int(improve_iterations)
        self.path_bias, self.record = path_bias, record

    def _static(self, world: World) -> ClearanceField:
        static = np.ones(len(world.kind), bool)
        static[self.moving] = False
        return ClearanceField(world.half_extent, world.kind[static], world.pos[static], world.yaw[static],
                              world.size[static], self.resolution)

    def _replan(self, i: int, start: np.ndarray, movers: np.ndarray, iterations: int, bias) -> PlanResult:
        world = self.worlds[i]
        result = PlanResult.failure()
        self.draws[i] += 1
        rng = np.random.default_rng([self.seed, i, self.draws[i]])
        for clearance, grow in ((world.robot_radius + self.margin, self.mover_margin), (world.robot_radius, 0.0)):
            field = self.fields[i].with_discs(movers, self.mover_radius + grow)
            if bias is not None:  # the rest of the old path, if it is still free on this map
                result = rrt_star(world.half_extent, world.kind, world.pos, world.yaw, world.size, start, world.goal,
                                  robot_radius=clearance, max_iters=self.improve_iterations, step=self.rrt_step,
                                  rng=rng, field=field, bias_path=bias, bias_prob=self.path_bias, seed_path=bias)
                if result.success:
                    result.info.update(clearance=clearance, mover_margin=grow, kept=True)
                    return result
            result = rrt_star(world.half_extent, world.kind, world.pos, world.yaw, world.size, start, world.goal,
                              robot_radius=clearance, max_iters=iterations, step=self.rrt_step, rng=rng, field=field,
                              bias_path=bias, bias_prob=self.path_bias if bias is not None else 0.0,
                              seed_path=bias)
            if result.success:
                result.info.update(clearance=clearance, mover_margin=grow)
                return result
        return result

    def reset(self, worlds: list[World]) -> None:
        tick = time.perf_counter()
        self.worlds = worlds
        self.fields = [self._static(w) for w in worlds]
        self.steps = np.zeros(len(worlds), np.int64)
        self.draws = np.zeros(len(worlds), np.int64)
        self.plan_counts = np.zeros(len(worlds), np.int64)
        self.replan_failures = np.zeros(len(worlds), np.int64)
        self.repairs = np.zeros(len(worlds), np.int64)
        self.history: list[list] = [[] for _ in worlds]
        self.plans, self.followers = [], []
        for i, world in enumerate(worlds):
            plan = self._replan(i, world.start, world.pos[self.moving], self.rrt_iterations, None)
            self.plans.append(plan)
            self.followers.append(self._follower(plan))
            self._log(i, plan, world.pos[self.moving])
        self.info = {"planner": "rrt_star_replanned", "plan_failures": sum(f is None for f in self.followers),
                     "plan_ms_per_episode": 1e3 * (time.perf_counter() - tick) / max(len(worlds), 1)}

    def _log(self, i: int, plan: PlanResult, movers: np.ndarray) -> None:
        if self.steps[i] > 0 and not plan.info.get("kept", False):
            self.repairs[i] += 1
        if plan.success:
            self.plan_counts[i] += 1
            if self.record:
                self.history[i].append((int(self.steps[i]), plan.path, np.array(movers, np.float64)))
        elif self.steps[i] > 0:
            self.replan_failures[i] += 1

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray, *,
            obstacle_pos: np.ndarray | None = None, **world) -> np.ndarray:
        if obstacle_pos is None:
            raise ValueError("ReplanningRRTStar needs the obstacles' current poses (obstacle_pos=); "
                             "run it through navjax.evaluate.evaluate / rollout_host")
        for i in np.flatnonzero(active):
            if self.steps[i] > 0 and self.steps[i] % self.replan_every == 0:
                movers = obstacle_pos[i][self.moving]
                old = self.followers[i]
                here = np.asarray(xy[i], np.float64)
                ahead = None if old is None else np.vstack([here, old.remaining()[1:]])
                plan = self._replan(i, here, movers, self.replan_iterations, ahead)
                self._log(i, plan, movers)
                if plan.success:
                    self.plans[i], self.followers[i] = plan, self._follower(plan)
            self.steps[i] += 1
        self.info.update(plans=int(self.plan_counts.sum()), repairs=int(self.repairs.sum()),
                         replan_failures=int(self.replan_failures.sum()))
        return super().act(xy, yaw, obs, active)

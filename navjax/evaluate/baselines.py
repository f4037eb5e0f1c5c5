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

`SeenMapAStar` ("A* (seen map, re-planned)") is the honest counterpart of a learner with memory in
static worlds such as paper 000's narrow maze (`maze000`): it is given only the arena's outer
walls. Each control step it marks its lidar's returns (from the observation, so the env needs
`observation_kind="lidar"`) on a grid of the arena at the A* resolution, inflated by the same rule
as the true-map A*, treats every unseen cell as free, and re-plans A* from the robot's position
whenever a cell seen since the current plan lies on the rest of that path. Its re-planning time is
spent inside `act`, so the reported ATS (controller ms per robot-step) includes it.

`StandStill` commands zero velocity (with `face_goal`, after turning on the spot to the goal): the
reference a learner's return is weighed against when it learns to wait (`benchmarks/reward_optimum.py`).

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
from navjax.planners import (ClearanceField, OccupancyGrid, PathFollower, PlanResult, astar, default_resolution,
                             occupancy_grid, rrt_star, visible)
from navjax.planners.astar import segment_cells
from navjax.robot.actions import from_velocity
from navjax.robot.model import geometry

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


class SeenMapAStar(PlannerController):
    """A* re-planned on the map the robot's lidar has seen so far, unseen cells free (host-side).

    The honest counterpart of a learner with memory: it knows the arena's outer walls and nothing
    else at the start. Per world it keeps a boolean grid of the arena at the true-map A*'s
    `resolution` (`planner_defaults`), twice: inflated like the true-map A* for the robot radius +
    `margin` (`_grid_inflation`), and for the bare radius. Each control step every beam of the
    observation that returned (range < range_max; beam angles `config.lidar.angles()` relative to
    the heading, from the footprint centre, which is the lidar's axis) marks the cells whose
    centre lies within the inflation of its hit point, vectorised over all worlds and beams.

    It plans with A* (smooth=True) at reset, on the walls alone (a straight line), and again from
    the robot's position whenever a cell that became occupied since the current plan lies on the
    rest of that path (the robot's own cell excluded, so that driving close by a wall does not
    re-plan every step); otherwise it keeps following with `PathFollower`. A re-plan that finds no
    path on the wide map retries on the bare one; if that finds none either the robot stands still
    (a timeout). Needs `observation_kind="lidar"` (the ranges lead the observation).

    `plan_counts`, `replans` (re-plans after the start, found or not) and `replan_failures` count
    per world, `stuck` marks worlds left without a path, `astar_seconds` sums every A* search;
    `info` holds their totals. `marked` holds the occupied cells (wide map) of every world.
    """

    def __init__(self, config: EnvConfig, **options):
        if config.observation_kind != "lidar":
            raise ValueError(f"SeenMapAStar reads the lidar ranges from the observation; observation_kind="
                             f"{config.observation_kind!r} has none (use observation_kind='lidar')")
        super().__init__(config, "astar", **options)
        self.name = "A* (seen map, re-planned)"
        angles = np.asarray(config.lidar.angles(), np.float64)
        self.beams = np.stack([np.cos(angles), np.sin(angles)], axis=-1)  # (R, 2) in the robot frame
        half = config.world.half_extent
        self.n = int(np.ceil(2.0 * half / self.resolution - 1e-9))
        self.origin = np.array([-half, -half], np.float64)

    def _empty(self, inflate: float) -> np.ndarray:
        """(n, n) bool: the cells within `inflate` of the arena's outer walls (known from the start)."""
        empty = occupancy_grid(self.config.world.half_extent, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0),
                               np.zeros((0, 2)), self.resolution, inflate=inflate)
        return empty.occupied

    def _grid(self, i: int, bare: bool) -> OccupancyGrid:
        return OccupancyGrid(self.occupied[int(bare)][i], self.resolution, self.origin)

    def reset(self, worlds: list[World]) -> None:
        tick = time.perf_counter()
        self.worlds = worlds
        n_worlds = len(worlds)
        radius = worlds[0].robot_radius if worlds else geometry(self.config.robot).radius
        self.inflation = (self._grid_inflation(radius + self.margin), self._grid_inflation(radius))
        reach = int(np.ceil(self.inflation[0] / self.resolution)) + 1
        oy, ox = np.mgrid[-reach:reach + 1, -reach:reach + 1]
        self.stencil = np.stack([ox.ravel(), oy.ravel()], axis=-1)  # (S, 2) cell offsets around a hit's cell
        self.occupied = [np.broadcast_to(self._empty(inflate), (n_worlds, self.n, self.n)).copy()
                         for inflate in self.inflation]  # wide, bare
        self.fresh = np.zeros((n_worlds, self.n, self.n), bool)  # occupied since the current plan, on its map
        self.bare = np.zeros(n_worlds, bool)  # the current plan was made on the bare-radius map
        self.stuck = np.zeros(n_worlds, bool)
        self.plan_counts = np.zeros(n_worlds, np.int64)
        self.replans = np.zeros(n_worlds, np.int64)
        self.replan_failures = np.zeros(n_worlds, np.int64)
        self.astar_seconds = 0.0
        self.plans, self.followers = [], []
        for i, world in enumerate(worlds):
            plan = self._plan_from(i, world.start)
            self.plans.append(plan)
            self.followers.append(self._follower(plan))
        self.info = {"planner": "astar_seen", "plan_failures": int(self.stuck.sum()),
                     "plan_ms_per_episode": 1e3 * (time.perf_counter() - tick) / max(n_worlds, 1)}
        self._report()

    def _plan_from(self, i: int, start: np.ndarray) -> PlanResult:
        """A* from `start` to the goal on world i's seen map: wide berth first, then the bare radius;
        a failure leaves the world standing still."""
        tick = time.perf_counter()
        result = PlanResult.failure()
        for bare in (False, True):
            result = astar(self._grid(i, bare), start, self.worlds[i].goal, smooth=True)
            if result.success:
                result.info["clearance"] = self.worlds[i].robot_radius + (0.0 if bare else self.margin)
                self.bare[i] = bare
                self.fresh[i] = False
                self.plan_counts[i] += 1
                break
        else:
            self.stuck[i] = True
        self.astar_seconds += time.perf_counter() - tick
        return result

    def _report(self) -> None:
        self.info.update(plans=int(self.plan_counts.sum()), replans=int(self.replans.sum()),
                         replan_failures=int(self.replan_failures.sum()), stuck=int(self.stuck.sum()),
                         astar_seconds=round(self.astar_seconds, 4))

    @property
    def marked(self) -> np.ndarray:
        """(N, n, n) bool: the wide map of every world (outer-wall band included)."""
        return self.occupied[0]

    def observe(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Mark the returns of this step's scans; (N,) bool: worlds whose current plan's map gained
        cells."""
        lidar = self.config.lidar
        scaled = np.asarray(obs, np.float64)[:, :lidar.num_rays]
        hit = (scaled < 1.0 - 1e-6) & active[:, None]  # (N, R): the beam returned before range_max
        w, b = np.nonzero(hit)
        gained = np.zeros(len(xy), bool)
        if not len(w):
            return gained
        c, s = np.cos(yaw[w]), np.sin(yaw[w])
        bx, by = self.beams[b, 0], self.beams[b, 1]
        r = scaled[w, b] * lidar.range_max
        points = np.asarray(xy, np.float64)[w] + r[:, None] * np.stack([c * bx - s * by, s * bx + c * by], -1)
        cells = np.floor((points - self.origin) / self.resolution).astype(np.int64)[:, None] + self.stencil  # (H, S, 2)
        centres = self.origin + (cells + 0.5) * self.resolution
        dist = np.linalg.norm(centres - points[:, None], axis=-1)
        inside = ((cells >= 0) & (cells < self.n)).all(axis=-1)
        world = np.broadcast_to(w[:, None], dist.shape)
        for k, inflate in enumerate(self.inflation):
            sel = inside & (dist <= inflate)
            wk, ix, iy = world[sel], cells[..., 0][sel], cells[..., 1][sel]
            new = ~self.occupied[k][wk, iy, ix]
            wk, ix, iy = wk[new], ix[new], iy[new]
            self.occupied[k][wk, iy, ix] = True
            mine = self.bare[wk] == bool(k)  # cells of the map the world's current plan was made on
            self.fresh[wk[mine], iy[mine], ix[mine]] = True
            gained[wk[mine]] = True
        return gained

    def _blocked(self, i: int, here: np.ndarray) -> bool:
        """Whether the rest of world i's path, from `here`, crosses a cell occupied since it was planned."""
        ahead = np.vstack([here, self.followers[i].remaining()[1:]])
        grid = self._grid(i, self.bare[i])
        cells = np.concatenate([segment_cells(grid, p, q) for p, q in zip(ahead[:-1], ahead[1:])])
        cells = cells[grid.in_bounds(cells) & (cells != grid.world_to_cell(here)).any(axis=-1)]
        return bool(self.fresh[i, cells[:, 1], cells[:, 0]].any())

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray, **world) -> np.ndarray:
        xy, yaw, active = np.asarray(xy, np.float64), np.asarray(yaw, np.float64), np.asarray(active, bool)
        gained = self.observe(xy, yaw, obs, active)
        for i in np.flatnonzero(gained & ~self.stuck):
            follower = self.followers[i]
            if follower is None or follower.done or not self._blocked(i, xy[i]):
                continue
            self.replans[i] += 1
            plan = self._plan_from(i, xy[i].copy())
            if not plan.success:
                self.replan_failures[i] += 1
            self.plans[i], self.followers[i] = plan, self._follower(plan)
        self._report()
        return super().act(xy, yaw, obs, active)


class StandStill:
    """A host controller that commands v = 0, omega = 0 in every world: the policy a learner falls
    back to when its reward pays more for waiting than for reaching the goal
    (`benchmarks/reward_optimum.py`). With `face_goal`, it turns on the spot toward the goal first
    (omega proportional to the heading error, v = 0): the optimum of a reward that pays for facing
    the goal every step (paper 003's R2)."""

    def __init__(self, config: EnvConfig, face_goal: bool = False):
        self.robot, self.face_goal = config.robot, face_goal
        self.name = "turn to the goal and stand" if face_goal else "stand still"
        self.goals = np.zeros((0, 2))

    def reset(self, worlds: list[World]) -> None:
        self.goals = np.stack([w.goal for w in worlds]) if worlds else np.zeros((0, 2))

    def act(self, xy: np.ndarray, yaw: np.ndarray, obs: np.ndarray, active: np.ndarray, **world) -> np.ndarray:
        omega = np.zeros(len(xy))
        if self.face_goal:
            bearing = np.arctan2(self.goals[:, 1] - xy[:, 1], self.goals[:, 0] - xy[:, 0])
            error = np.angle(np.exp(1j * (bearing - yaw)))
            omega = np.clip(2.0 * error, -self.robot.omega_max, self.robot.omega_max)
        return np.asarray(from_velocity(np.zeros(len(xy)), omega, self.robot), np.float32)

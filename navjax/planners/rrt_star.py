"""RRT* (Karaman & Frazzoli, 2011) on the exact world geometry.

Collision checking uses the exact :func:`clearance` of the disc robot. An edge
is sampled every ``<= edge_resolution`` metres and accepted only if every
sample has clearance ``>= robot_radius + spacing / 2``; since clearance is
1-Lipschitz this certifies the *whole* straight edge, not just the samples.
"""

from __future__ import annotations

import math

import numpy as np

from navjax.world.geometry import surface_distance

from .grid import as_geometry
from .result import PlanResult, dedupe, polyline_length


class _World:
    """Collision checker for a disc robot in a fixed layout."""

    def __init__(self, half_extent, kind, pos, yaw, size, robot_radius, edge_resolution):
        self.args = (half_extent, *as_geometry(kind, pos, yaw, size))
        self.r = robot_radius
        self.ds = edge_resolution

    def point_free(self, p) -> bool:
        return bool(surface_distance(p, *self.args) >= self.r)

    def edges_free(self, a, bs) -> np.ndarray:
        """Whether each straight edge ``a -> bs[i]`` is collision-free, (M,)."""
        bs = np.atleast_2d(bs)
        lengths = np.linalg.norm(bs - a, axis=1)
        n = max(int(math.ceil(lengths.max() / self.ds)), 1) + 1
        t = np.linspace(0.0, 1.0, n)
        pts = a + t[None, :, None] * (bs - a)[:, None, :]  # (M, n, 2)
        margin = 0.5 * lengths / (n - 1)
        return surface_distance(pts, *self.args).min(axis=1) >= self.r + margin


def rrt_star(half_extent: float, kind, pos, yaw, size, start_xy, goal_xy,
             robot_radius: float = 0.105, max_iters: int = 2000, step: float = 0.3,
             goal_tolerance: float = 0.2, rng: np.random.Generator | None = None,
             goal_bias: float = 0.05, rewire_radius_max: float | None = None,
             edge_resolution: float = 0.02) -> PlanResult:
    """Plan with RRT* for a disc robot; always runs ``max_iters`` iterations.

    Each iteration samples a point (the goal with probability ``goal_bias``,
    else uniform over the arena interior shrunk by the robot radius), steers
    from the nearest node by at most ``step``, and, if the new edge is free:

    * choose-parent: connects the new node to the neighbour (within radius
      ``r_n = min(gamma * sqrt(log n / n), rewire_radius_max)``) giving the
      lowest cost-to-come through a free edge;
    * rewire: re-parents neighbours whose cost improves through the new node,
      propagating the cost change to their subtrees.

    Nodes within ``goal_tolerance`` of the goal with a free edge to it are goal
    candidates; the returned path is the cheapest ``start -> ... -> node ->
    goal`` at the end (exact start and goal as endpoints). Fails cleanly if
    the start or goal is in collision or no candidate was found.
    ``rewire_radius_max`` defaults to ``3 * step``.
    """
    rng = np.random.default_rng() if rng is None else rng
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    world = _World(half_extent, kind, pos, yaw, size, robot_radius, edge_resolution)
    if not (world.point_free(start) and world.point_free(goal)):
        return PlanResult.failure(iterations=0, nodes=0, reason="start or goal in collision")

    r_max = 3.0 * step if rewire_radius_max is None else rewire_radius_max
    lo = -half_extent + robot_radius
    hi = half_extent - robot_radius
    # gamma > gamma* = 2 (1 + 1/d)^(1/d) (mu(X_free) / zeta_d)^(1/d), d = 2.
    gamma = 1.1 * 2.0 * math.sqrt(1.5) * math.sqrt((hi - lo) ** 2 / math.pi)

    cap = max_iters + 1
    nodes = np.empty((cap, 2))
    cost = np.empty(cap)
    parent = np.full(cap, -1, dtype=np.int64)
    children: list[set[int]] = [set() for _ in range(cap)]
    nodes[0], cost[0], n = start, 0.0, 1
    goal_nodes: list[int] = []

    for _ in range(max_iters):
        sample = goal if rng.random() < goal_bias else rng.uniform(lo, hi, size=2)
        d2 = ((nodes[:n] - sample) ** 2).sum(axis=1)
        nearest = int(np.argmin(d2))
        dist = math.sqrt(d2[nearest])
        if dist < 1e-9:
            continue
        new = nodes[nearest] + (sample - nodes[nearest]) * min(1.0, step / dist)
        if not world.point_free(new) or not world.edges_free(nodes[nearest], new)[0]:
            continue

        radius = min(gamma * math.sqrt(math.log(n + 1) / (n + 1)), r_max)
        dn = np.linalg.norm(nodes[:n] - new, axis=1)
        near = np.flatnonzero(dn <= max(radius, dn[nearest] + 1e-12))

        # Choose parent: cheapest neighbour with a free edge (checked lazily).
        best, best_cost = nearest, cost[nearest] + dn[nearest]
        for j in near[np.argsort(cost[near] + dn[near])]:
            c = cost[j] + dn[j]
            if c >= best_cost - 1e-12:
                break
            if world.edges_free(nodes[j], new)[0]:
                best, best_cost = int(j), c
                break
        k = n
        nodes[k], cost[k], parent[k] = new, best_cost, best
        children[best].add(k)
        n += 1

        # Rewire neighbours through the new node.
        cand = near[(near != best) & (best_cost + dn[near] < cost[near] - 1e-9)]
        if len(cand):
            for j in cand[world.edges_free(new, nodes[cand])]:
                j = int(j)
                delta = cost[j] - (best_cost + dn[j])
                if delta <= 1e-9:  # already improved via an earlier rewire
                    continue
                children[parent[j]].discard(j)
                parent[j] = k
                children[k].add(j)
                stack = [j]
                while stack:
                    u = stack.pop()
                    cost[u] -= delta
                    stack.extend(children[u])

        dg = np.linalg.norm(goal - new)
        if dg <= goal_tolerance and (dg < 1e-12 or world.edges_free(new, goal)[0]):
            goal_nodes.append(k)

    info = {"iterations": max_iters, "nodes": n, "goal_nodes": len(goal_nodes)}
    if not goal_nodes:
        return PlanResult.failure(**info)
    gn = np.array(goal_nodes)
    k = int(gn[np.argmin(cost[gn] + np.linalg.norm(nodes[gn] - goal, axis=1))])
    chain = []
    while k != -1:
        chain.append(nodes[k])
        k = int(parent[k])
    path = dedupe(np.vstack([chain[::-1], goal]))
    path[0] = start
    return PlanResult(True, path, polyline_length(path), info)

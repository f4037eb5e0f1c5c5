"""RRT* (Karaman & Frazzoli, 2011) on the exact world geometry.

Collision checking uses the exact :func:`clearance` of the disc robot. An edge
is sampled every ``<= edge_resolution`` metres and accepted only if every
sample has clearance ``>= robot_radius + spacing / 2``; since clearance is
1-Lipschitz this certifies the *whole* straight edge, not just the samples.
With ``field`` (a :class:`~navjax.planners.grid.ClearanceField`, or any function returning a lower
bound on the clearance of points) the same test runs on that bound instead, which certifies the
edges just the same and is much cheaper in worlds with many obstacles (a maze's walls).

Re-planning (``bias_path``): a share of the samples is drawn around the points of the previous
plan, as in execution-extended RRT (Bruce and Veloso, 2002), so a new tree regrows along the old
route within a small iteration budget and only detours where the world changed.
"""

from __future__ import annotations

import math

import numpy as np

from navjax.world.geometry import surface_distance

from .grid import as_geometry, visible
from .result import PlanResult, dedupe, polyline_length


class _World:
    """Collision checker for a disc robot in a fixed layout (exact geometry, or a clearance bound)."""

    def __init__(self, half_extent, kind, pos, yaw, size, robot_radius, edge_resolution, field=None):
        if field is None:
            args = (half_extent, *as_geometry(*visible(half_extent, kind, pos, yaw, size)))
            self.distance = lambda points: surface_distance(points, *args)
        else:
            self.distance = field
        self.r = robot_radius
        self.ds = edge_resolution
        self._ts: dict[int, np.ndarray] = {}

    def point_free(self, p) -> bool:
        return bool(self.distance(p) >= self.r)

    def edges_free(self, a, bs) -> np.ndarray:
        """Whether each straight edge ``a -> bs[i]`` is collision-free, (M,)."""
        d = np.asarray(bs, np.float64).reshape(-1, 2) - a
        lengths = np.sqrt((d * d).sum(axis=1))
        n = max(int(math.ceil(lengths.max() / self.ds)), 1) + 1
        t = self._ts.get(n)
        if t is None:
            t = self._ts[n] = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = a + t * d[:, None, :]  # (M, n, 2)
        margin = 0.5 * lengths / (n - 1)
        return self.distance(pts).min(axis=1) >= self.r + margin


def rrt_star(half_extent: float, kind, pos, yaw, size, start_xy, goal_xy,
             robot_radius: float = 0.105, max_iters: int = 2000, step: float = 0.3,
             goal_tolerance: float = 0.2, rng: np.random.Generator | None = None,
             goal_bias: float = 0.05, rewire_radius_max: float | None = None,
             edge_resolution: float = 0.02, field=None, bias_path=None, bias_prob: float = 0.0,
             bias_spread: float | None = None, seed_path=None) -> PlanResult:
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

    ``field``: check collisions on this clearance lower bound (module docstring) instead of the
    exact geometry of ``kind, pos, yaw, size``. ``bias_path`` ((P, 2), e.g. the previous plan):
    with probability ``bias_prob`` a sample is a point on it (picked uniformly along its length)
    plus Gaussian noise of ``bias_spread`` m (default ``step``). ``seed_path`` ((P, 2) from the
    start, e.g. what is left of the previous plan): the tree starts with this polyline, cut into
    pieces of at most ``step``, as far as its edges are free; if all of it is free and it ends at
    the goal, the old path is a solution from iteration 0 and the iterations can only improve it.
    """
    rng = np.random.default_rng() if rng is None else rng
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    world = _World(half_extent, kind, pos, yaw, size, robot_radius, edge_resolution, field)
    sample_bias = _path_sampler(bias_path, step if bias_spread is None else bias_spread) if bias_prob > 0 else None
    if not (world.point_free(start) and world.point_free(goal)):
        return PlanResult.failure(iterations=0, nodes=0, reason="start or goal in collision")

    r_max = 3.0 * step if rewire_radius_max is None else rewire_radius_max
    lo = -half_extent + robot_radius
    hi = half_extent - robot_radius
    # gamma > gamma* = 2 (1 + 1/d)^(1/d) (mu(X_free) / zeta_d)^(1/d), d = 2.
    gamma = 1.1 * 2.0 * math.sqrt(1.5) * math.sqrt((hi - lo) ** 2 / math.pi)

    seeds = _densify(seed_path, step) if seed_path is not None else np.zeros((0, 2))
    cap = max_iters + 1 + len(seeds)
    nodes = np.empty((cap, 2))
    cost = np.empty(cap)
    parent = np.full(cap, -1, dtype=np.int64)
    children: list[set[int]] = [set() for _ in range(cap)]
    nodes[0], cost[0], n = start, 0.0, 1
    goal_nodes: list[int] = []
    for point in seeds:  # warm start: the free prefix of the seed path
        length = float(np.linalg.norm(point - nodes[n - 1]))
        if length < 1e-9:
            continue
        if not world.edges_free(nodes[n - 1], point)[0]:
            break
        nodes[n], cost[n], parent[n] = point, cost[n - 1] + length, n - 1
        children[n - 1].add(n)
        n += 1
        dg = np.linalg.norm(goal - point)
        if dg <= goal_tolerance and (dg < 1e-12 or world.edges_free(point, goal)[0]):
            goal_nodes.append(n - 1)
    seeded = n - 1

    for _ in range(max_iters):
        u = rng.random()
        if u < goal_bias:
            sample = goal
        elif sample_bias is not None and u < goal_bias + bias_prob:
            sample = np.clip(sample_bias(rng), lo, hi)
        else:
            sample = rng.uniform(lo, hi, size=2)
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

    info = {"iterations": max_iters, "nodes": n, "goal_nodes": len(goal_nodes), "seeded": seeded}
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


def _path_sampler(path, spread: float):
    """``sample(rng)``: a uniform point along polyline ``path`` plus N(0, spread^2) noise; None
    without a path."""
    if path is None or len(path) == 0:
        return None
    path = np.asarray(path, np.float64).reshape(-1, 2)
    if len(path) == 1:
        path = np.vstack([path, path])
    seg = np.diff(path, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])

    def sample(rng):
        s = rng.random() * cum[-1]
        i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
        t = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
        return path[i] + t * seg[i] + rng.normal(0.0, spread, size=2)

    return sample


def _densify(path, step: float) -> np.ndarray:
    """Points of polyline ``path`` after its first, with every segment cut into pieces <= ``step``."""
    path = np.asarray(path, np.float64).reshape(-1, 2)
    out = []
    for a, b in zip(path[:-1], path[1:]):
        pieces = max(int(math.ceil(np.linalg.norm(b - a) / step - 1e-9)), 1)
        out.extend(a + (b - a) * (k / pieces) for k in range(1, pieces + 1))
    return np.array(out).reshape(-1, 2)

"""Figures: trajectories over the map (paper 001's path figures) and learning curves.

`plot_trajectories({label: Episodes, ...}, config, path)` draws several held-out episodes, one
panel per world: walls, obstacles (at their start poses), start, goal and the footprint path of
each method run on that world, so methods evaluated on the same `eval_keys` share panels.
`plot_learning_curves(run_dir, path)` plots a run's `metrics.csv`. Both write PNG (matplotlib Agg).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches  # noqa: E402

from navjax.config import EnvConfig  # noqa: E402
from navjax.env import Outcome  # noqa: E402
from navjax.evaluate.episodes import Episodes  # noqa: E402
from navjax.robot.model import geometry  # noqa: E402
from navjax.world.layout import shape_arrays  # noqa: E402

OUTCOME_NAMES = {Outcome.RUNNING: "running", Outcome.SUCCESS: "success", Outcome.COLLISION_WALL: "wall",
                 Outcome.COLLISION_OBSTACLE: "obstacle", Outcome.TIMEOUT: "timeout", Outcome.TUMBLE: "tumble"}
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def draw_world(ax, config: EnvConfig, obstacle_pos: np.ndarray, obstacle_yaw: np.ndarray) -> None:
    """Walls and obstacles of one world on `ax` (metres, equal aspect)."""
    world = config.world
    h = world.half_extent
    ax.add_patch(patches.Rectangle((-h, -h), 2 * h, 2 * h, fill=False, lw=2.0, ec="0.2"))
    is_box, size = shape_arrays(world)
    for k in range(world.num_obstacles):
        x, y = obstacle_pos[k]
        if is_box[k]:
            c, s = math.cos(obstacle_yaw[k]), math.sin(obstacle_yaw[k])
            hx, hy = size[k]
            corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]) @ np.array([[c, s], [-s, c]]) + [x, y]
            ax.add_patch(patches.Polygon(corners, closed=True, fc="0.55", ec="0.3"))
        else:
            ax.add_patch(patches.Circle((x, y), size[k, 0], fc="0.55", ec="0.3"))
    margin = 0.1 * h
    ax.set_xlim(-h - margin, h + margin)
    ax.set_ylim(-h - margin, h + margin)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def plot_trajectories(runs: Mapping[str, Episodes] | Episodes, config: EnvConfig, path: str | Path,
                      episodes: int | Sequence[int] = 6, title: str = "", columns: int = 3) -> Path:
    """Trajectories of several episodes over their maps; one panel per episode (world).

    `runs` maps a label (method) to its `Episodes` (recorded with trajectories) on the same worlds;
    `episodes` is a count (the first ones) or a list of episode indices."""
    if isinstance(runs, Episodes):
        runs = {"policy": runs}
    first = next(iter(runs.values()))
    index = list(range(min(episodes, len(first)))) if isinstance(episodes, int) else list(episodes)
    rows = max(1, math.ceil(len(index) / columns))
    cols = min(columns, len(index))
    panel_height = 3.4 + (0.16 * len(runs) if len(runs) > 1 else 0.0)  # room for one title line per method
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, panel_height * rows + 0.5), squeeze=False)
    for ax in axes.ravel()[len(index):]:
        ax.axis("off")
    radius = geometry(config.robot).radius
    for ax, i in zip(axes.ravel(), index):
        draw_world(ax, config, first.obstacle_pos[i], first.obstacle_yaw[i])
        start, goal = first.start[i], first.goal[i]
        ax.add_patch(patches.Circle(start, radius, fill=False, ec="k", lw=1.0))
        ax.arrow(start[0], start[1], 1.6 * radius * math.cos(first.heading[i]), 1.6 * radius * math.sin(first.heading[i]),
                 head_width=0.06, color="k", lw=0.8, length_includes_head=True)
        ax.add_patch(patches.Circle(goal, config.goal_radius, fc="gold", ec="darkgoldenrod", alpha=0.7))
        ax.plot(*goal, marker="*", color="darkgoldenrod", ms=8)
        notes = []
        for color, (label, run) in zip(COLORS, runs.items()):
            xy = run.path(i)
            ax.plot(xy[:, 0], xy[:, 1], color=color, lw=1.4, label=label)
            outcome = Outcome(int(run.outcome[i]))
            if outcome != Outcome.SUCCESS:
                ax.plot(*xy[-1], marker="x", color=color, ms=7, mew=2)
            notes.append(f"{label}: {OUTCOME_NAMES[outcome]}" + (
                f" {run.path_length[i]:.1f} m" if outcome == Outcome.SUCCESS else ""))
        ax.set_title(f"episode {i}: " + notes[0] if len(notes) == 1 else f"episode {i}\n" + "\n".join(notes),
                     fontsize=7)
    handles, labels = axes.ravel()[0].get_legend_handles_labels()
    if len(runs) > 1:
        fig.legend(handles, labels, loc="lower center", ncol=len(runs), fontsize=8, frameon=False)
    fig.suptitle(title or "held-out episodes", fontsize=10)
    fig.tight_layout(rect=(0, 0.04 if len(runs) > 1 else 0, 1, 1))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def read_metrics(run_dir_or_csv: str | Path) -> dict[str, np.ndarray]:
    """The columns of a run's `metrics.csv` as float arrays."""
    path = Path(run_dir_or_csv)
    path = path / "metrics.csv" if path.is_dir() else path
    if not path.exists():
        raise FileNotFoundError(f"no metrics.csv at {path}")
    with path.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no rows")

    def number(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return float("nan")

    return {key: np.array([number(r[key]) for r in rows]) for key in rows[0]}


CURVES = (("episode_success", "success rate of finished episodes"), ("episode_return", "episode return"),
          ("episode_length", "episode length (steps)"), ("critic_loss", "critic loss"),
          ("actor_loss", "actor loss"), ("q", "mean Q"), ("policy_loss", "policy loss"),
          ("value_loss", "value loss"), ("entropy", "entropy"), ("alpha", "entropy temperature"),
          ("steps_per_second", "env steps / s"))


def plot_learning_curves(run_dir_or_csv: str | Path, path: str | Path, smooth: int = 1, title: str = "") -> Path:
    """Learning curves (success, return, length, losses, throughput: whichever the run logged)
    against env steps; `smooth` > 1 adds a running mean over that many chunks."""
    metrics = read_metrics(run_dir_or_csv)
    steps = metrics["env_steps"]
    present = [(k, label) for k, label in CURVES if k in metrics and np.isfinite(metrics[k]).any()]
    cols = 3
    rows = max(1, math.ceil(len(present) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    for ax in axes.ravel()[len(present):]:
        ax.axis("off")
    for ax, (key, label) in zip(axes.ravel(), present):
        y = metrics[key]
        ax.plot(steps, y, color="tab:blue", lw=1.0, alpha=0.5 if smooth > 1 else 1.0)
        if smooth > 1 and len(y) >= smooth:
            ok = np.where(np.isfinite(y), y, np.nanmean(y))
            ax.plot(steps[smooth - 1:], np.convolve(ok, np.ones(smooth) / smooth, mode="valid"), color="tab:blue")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("env steps", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(title or f"learning curves: {Path(run_dir_or_csv)}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path

"""Episode animations: a few held-out episodes drawn step by step over their maps.

`record(env, policy, keys)` plays the episodes in one jitted scan and keeps every step's robot
pose, lidar scan, obstacle poses, goal and outcome (`Frames`); `animate(frames, config, path)`
writes them as a GIF (Pillow) or an MP4 (where ffmpeg is installed), one panel per episode. A
panel freezes at its episode's last step and names the outcome. `draw_frame` draws one step on a
matplotlib axis and `render_rgb` returns it as an image (the Gymnasium adapter's `render`).
"""

from __future__ import annotations

import functools
import math
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from navjax.config import EnvConfig
from navjax.env import NavEnv, Outcome
from navjax.evaluate.episodes import _advance, _obstacle_gap, _pose, _reset, playable
from navjax.policies import Policy, jit_parts, play
from navjax.robot.model import geometry
from navjax.sensors import lidar

FORMATS = (".gif", ".mp4")


def check_path(path: str | Path) -> Path:
    """The animation path, or a one-line ValueError for a suffix that cannot be written here."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"animation path {str(path)!r}; allowed suffixes: {', '.join(FORMATS)}")
    if path.suffix.lower() == ".mp4" and shutil.which("ffmpeg") is None:
        raise ValueError(f"{str(path)!r}: writing .mp4 needs ffmpeg, which is not installed; use .gif")
    return path


@struct.dataclass
class Frames:
    """Per-step records of N episodes, numpy arrays with a leading (T + 1, N) axis pair."""

    xy: np.ndarray  # (T+1, N, 2) footprint centre
    heading: np.ndarray  # (T+1, N)
    ranges: np.ndarray  # (T+1, N, R) the scan the policy saw (m)
    obstacle_pos: np.ndarray  # (T+1, N, K, 2)
    obstacle_yaw: np.ndarray  # (T+1, N, K)
    goal: np.ndarray  # (T+1, N, 2)
    outcome: np.ndarray  # (T+1, N) Outcome; RUNNING until the episode's last step
    steps: np.ndarray  # (N,) steps each episode took

    def __len__(self) -> int:
        return self.xy.shape[1]


def _snapshot(env: NavEnv, state) -> dict:
    xy, heading = _pose(env, state)
    nav = state.pipeline_state
    return {"xy": xy, "heading": heading, "ranges": state.obs[:, : env.config.lidar.num_rays] * env.config.lidar.range_max,
            "obstacle_pos": nav.obstacles.pos, "obstacle_yaw": nav.obstacles.yaw, "goal": nav.goal,
            "outcome": state.info["outcome"]}


@functools.partial(jax.jit, static_argnums=(0, 1))
def _record(env: NavEnv, act, bundle, keys: jax.Array):
    def body(carry, _):
        state, gap = carry
        state, gap = _advance(env, state, play(act, bundle, state.obs), gap)
        return (state, gap), _snapshot(env, state)

    state = _reset(env, keys)
    first = _snapshot(env, state)
    (final, _), steps = jax.lax.scan(body, (state, _obstacle_gap(env, state)), None, length=env.config.max_steps)
    frames = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, steps)
    return frames, final.pipeline_state.steps


def record(env: NavEnv, policy: Policy, keys: jax.Array) -> Frames:
    """Play one episode per key with `policy` (a `PolicyBundle` or a plain `act(obs)`) and keep
    every step (a world stays frozen after its episode ends)."""
    frames, steps = _record(env, *jit_parts(playable(env, policy)), keys)
    return Frames(**{k: np.asarray(v) for k, v in frames.items()}, steps=np.asarray(steps))


def beam_angles(config: EnvConfig) -> np.ndarray:
    """Planar angle of each lidar beam relative to the robot's heading (rad)."""
    d = lidar.beam_directions(config.lidar)
    return np.arctan2(d[:, 1], d[:, 0])


_OUTCOME_TEXT = {Outcome.RUNNING: "", Outcome.SUCCESS: "success", Outcome.COLLISION_WALL: "hit wall",
                 Outcome.COLLISION_OBSTACLE: "hit obstacle", Outcome.TIMEOUT: "timeout", Outcome.TUMBLE: "tumbled"}
_OUTCOME_COLOR = {Outcome.SUCCESS: "tab:green", Outcome.TIMEOUT: "tab:orange"}


def draw_frame(ax, config: EnvConfig, xy, heading, ranges, obstacle_pos, obstacle_yaw, goal, outcome=0,
               trail=None, title: str = "") -> None:
    """One step of one world on `ax`: walls, obstacles at their current poses, the goal, lidar
    beams to their returns, the robot's footprint and heading, the path so far and the outcome."""
    from matplotlib import patches

    from navjax.evaluate.plots import draw_world

    ax.clear()
    draw_world(ax, config, np.asarray(obstacle_pos), np.asarray(obstacle_yaw))
    x, y = float(xy[0]), float(xy[1])
    angles = heading + beam_angles(config)
    ranges = np.asarray(ranges)
    hit = ranges < config.lidar.range_max * 0.999
    ends = np.stack([x + ranges * np.cos(angles), y + ranges * np.sin(angles)], -1)
    for (ex, ey), returned in zip(ends, hit):
        ax.plot([x, ex], [y, ey], color="tab:red" if returned else "0.8", lw=0.4, alpha=0.4)
    ax.plot(ends[hit, 0], ends[hit, 1], ".", color="tab:red", ms=2)
    ax.add_patch(patches.Circle(goal, config.goal_radius, fc="gold", ec="darkgoldenrod", alpha=0.7))
    if trail is not None and len(trail) > 1:
        ax.plot(trail[:, 0], trail[:, 1], color="tab:cyan", lw=1.0)
    radius = geometry(config.robot).radius
    ax.add_patch(patches.Circle((x, y), radius, fc="tab:blue", ec="tab:blue", zorder=5))
    ax.plot([x, x + 1.6 * radius * math.cos(heading)], [y, y + 1.6 * radius * math.sin(heading)], color="navy",
            lw=1.5, zorder=6)
    outcome = Outcome(int(outcome))
    text = _OUTCOME_TEXT[outcome]
    ax.set_title(f"{title}  {text}".strip(), fontsize=8, color=_OUTCOME_COLOR.get(outcome, "tab:red" if text else "k"))


def render_rgb(config: EnvConfig, size: int = 400, **frame) -> np.ndarray:
    """`draw_frame` of one step as an (size, size, 3) uint8 image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 4), dpi=size / 4)
    draw_frame(ax, config, **frame)
    fig.tight_layout()
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image


def frame_count(frames: Frames, stride: int = 1) -> int:
    """Frames `animate` writes: every `stride`-th step up to the longest episode's end, which is
    always shown."""
    last = int(frames.steps.max())
    return len(range(0, last, stride)) + 1


def animate(frames: Frames, config: EnvConfig, path: str | Path, stride: int = 1, fps: float | None = None,
            dpi: int = 80) -> Path:
    """Write `frames` as an animation at `path` (.gif, or .mp4 with ffmpeg), one panel per episode.

    Every `stride`-th control step is drawn; `fps` defaults to real time (1 / (control_dt *
    stride)). Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import animation

    path = check_path(path)
    if not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride={stride!r}; must be a positive integer")
    n = len(frames)
    last = int(frames.steps.max())
    times = list(range(0, last, stride)) + [last]
    fig, axes = plt.subplots(1, n, figsize=(3.2 * n, 3.4), squeeze=False)
    axes = axes.ravel()

    def draw(t):
        for i, ax in enumerate(axes):
            ti = min(t, int(frames.steps[i]))
            draw_frame(ax, config, frames.xy[ti, i], float(frames.heading[ti, i]), frames.ranges[ti, i],
                       frames.obstacle_pos[ti, i], frames.obstacle_yaw[ti, i], frames.goal[ti, i],
                       frames.outcome[ti, i], trail=frames.xy[: ti + 1, i],
                       title=f"episode {i}  t={ti * config.control_dt:.1f} s")
        return list(axes)

    fig.tight_layout()
    movie = animation.FuncAnimation(fig, draw, frames=times, blit=False)
    fps = fps or 1.0 / (config.control_dt * stride)
    writer = animation.PillowWriter(fps=fps) if path.suffix.lower() == ".gif" else animation.FFMpegWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    movie.save(str(path), writer=writer, dpi=dpi)
    plt.close(fig)
    return path

"""Episode animations (`navjax.evaluate.animate`): recorded steps, frame count, a moving robot."""

import numpy as np
import pytest
from PIL import Image

import navjax
from navjax.evaluate.animate import animate, frame_count, record
from navjax.world.layout import eval_keys

pytestmark = pytest.mark.usefixtures("fast_compiles")

ROBOT_RGB = np.array([31, 119, 180])  # matplotlib's tab:blue, the footprint's fill


def forward(obs):
    """Full speed ahead: the robot drives straight until it hits something or the time is up."""
    return np.tile(np.array([1.0, 0.0], np.float32), (obs.shape[0], 1))


def robot_centroid(frame: np.ndarray) -> np.ndarray:
    near = np.linalg.norm(frame.astype(float) - ROBOT_RGB, axis=-1) < 40
    assert near.sum() > 20, "no robot pixels in the frame"
    rows, cols = np.nonzero(near)
    return np.array([cols.mean(), rows.mean()])


def test_gif_has_one_frame_per_drawn_step_and_the_robot_moves(tmp_path):
    env = navjax.make_env("empty", time_limit=4.0)
    frames = record(env, forward, eval_keys(1, 0))
    steps = int(frames.steps[0])
    assert 1 <= steps <= env.config.max_steps
    # the recorded footprint moved at the commanded speed until the episode's end, then froze
    travelled = np.linalg.norm(frames.xy[steps, 0] - frames.xy[0, 0])
    assert travelled == pytest.approx(steps * env.config.control_dt * env.config.robot.v_max, rel=0.05)
    np.testing.assert_array_equal(frames.xy[-1, 0], frames.xy[steps, 0])
    path = animate(frames, env.config, tmp_path / "run.gif", stride=2)
    gif = Image.open(path)
    assert gif.n_frames == frame_count(frames, stride=2) == len(range(0, steps, 2)) + 1
    gif.seek(0)
    first = robot_centroid(np.asarray(gif.convert("RGB")))
    gif.seek(gif.n_frames - 1)
    last = robot_centroid(np.asarray(gif.convert("RGB")))
    assert np.linalg.norm(last - first) > 20  # pixels
    gif.close()


def test_bad_animation_paths_are_refused(tmp_path):
    env = navjax.make_env("empty", time_limit=1.0)
    frames = record(env, forward, eval_keys(1, 0))
    with pytest.raises(ValueError, match="allowed suffixes: .gif, .mp4"):
        animate(frames, env.config, tmp_path / "run.avi")
    with pytest.raises(ValueError, match="stride=0"):
        animate(frames, env.config, tmp_path / "run.gif", stride=0)

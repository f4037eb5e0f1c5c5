"""The ROS 2 node run for real, over DDS on loopback: `python -m navjax.deploy.ros2 RUN_DIR` (a
process of its own, as deployed) drives `navjax.deploy.sim_node`'s simulated TurtleBot3 through
ROS messages alone, to held-out goals about as often as `navjax.evaluate` says the policy
reaches them; stale and bad messages do what `navjax.deploy.ros2` documents.

Skipped, with one line why, where the ROS 2 Python packages cannot be imported (`pip install -e
'.[ros]'`)."""

from __future__ import annotations

import dataclasses
import fcntl
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

try:
    import rclpy
    from geometry_msgs.msg import Twist  # noqa: F401
    from nav_msgs.msg import Odometry  # noqa: F401
    from sensor_msgs.msg import LaserScan  # noqa: F401
except Exception as error:  # ImportError, or OSError from a missing middleware library
    pytest.skip(f"ROS 2 Python packages not importable ({str(error).splitlines()[0]}); pip install -e '.[ros]'",
                allow_module_level=True)

import navjax
from navjax.deploy.sim_node import SimNode, SimRobot
from navjax.env import Outcome
from navjax.world.layout import eval_keys

EPISODES = 10  # held-out worlds of the closed-loop comparison
SPARE = 6  # further held-out worlds for the stale and bad message checks
STALE_AFTER = 0.5
REPLY_TIMEOUT = 20.0  # s: a loaded 2-core machine, and the node's first command compiles


@pytest.fixture(scope="module")
def domain():
    """A ROS_DOMAIN_ID no other navjax test process holds (a lock file per id), and discovery on
    this host only, so that parallel runs never hear each other and no traffic leaves loopback."""
    ids = list(range(1, 101))
    random.Random(os.getpid()).shuffle(ids)
    for domain_id in ids:
        lock = open(Path(tempfile.gettempdir()) / f"navjax-ros-domain-{domain_id}.lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
        os.environ.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        yield domain_id
        for key, value in saved.items():
            os.environ.pop(key) if value is None else os.environ.__setitem__(key, value)
        lock.close()
        return
    pytest.fail("every ROS_DOMAIN_ID 1-100 is held by another test process")


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A small PPO policy trained on `empty` (about 20 s of CPU with the suite's compile settings)."""
    from learner_checks import most_optimizations_disabled

    from navjax.agents import ppo
    from navjax.training import train

    config = dataclasses.replace(ppo.PPOConfig(), num_envs=256, total_steps=256 * 32 * 24, chunk_iterations=8,
                                 policy_hidden=(32, 32), value_hidden=(64, 64))
    path = tmp_path_factory.mktemp("ros2-run")
    with most_optimizations_disabled():
        train(ppo.make_agent(navjax.make_env("empty"), config), seed=0, run_dir=path, eval_episodes=0, progress=False)
    return path


@pytest.fixture(scope="module")
def env(run_dir):
    from navjax.checkpoint import read_meta
    from navjax.evaluate.run_dirs import env_for_run

    return env_for_run(read_meta(run_dir)[1], dynamics="kinematic")


@pytest.fixture(scope="module")
def evaluated(run_dir, env):
    """`navjax.evaluate`'s outcome of each of the held-out worlds the closed loop plays."""
    from navjax.evaluate import evaluate
    from navjax.inference import load_policy

    result = evaluate(env, load_policy(run_dir), EPISODES + SPARE, timing=False, spl=False)
    return np.asarray(result.episodes.outcome)


class PolicyNode:
    """`python -m navjax.deploy.ros2 RUN_DIR --stamped` in a process of its own; its log lines."""

    def __init__(self, run_dir: Path, log: Path):
        self.log_path = log
        self.process = subprocess.Popen(
            [sys.executable, "-m", "navjax.deploy.ros2", str(run_dir), "--stamped", "--stale-after", str(STALE_AFTER)],
            stdout=subprocess.DEVNULL, stderr=log.open("w"),
            env={**os.environ, "ROS_LOG_DIR": str(log.parent), "RCUTILS_LOGGING_BUFFERED_STREAM": "0"})

    def lines(self) -> list[str]:
        return self.log_path.read_text().splitlines()

    def count(self, needle: str) -> int:
        return sum(needle in line for line in self.lines())

    def stop(self) -> int:
        self.process.terminate()
        try:
            return self.process.wait(20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            return self.process.wait(20)


@pytest.fixture(scope="module")
def loop(domain, run_dir, env, tmp_path_factory):
    """The policy node and the simulated robot, discovered each other, the node's first command
    compiled (one warm-up episode on a validation world)."""
    from navjax.world.layout import validation_keys

    policy = PolicyNode(run_dir, tmp_path_factory.mktemp("ros2-log") / "policy.log")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    sim = SimNode(SimRobot(env), stamped=True, context=context)
    try:
        found = sim.spin_until(lambda: sim.node.count_subscribers("/scan") > 0
                               and sim.node.count_publishers("/cmd_vel") > 0 or policy.process.poll() is not None, 120)
        assert found and policy.process.poll() is None, f"the policy node did not come up: {policy.lines()[-3:]}"
        start_episode(sim, validation_keys(1)[0])
        assert sim.cycle(120), f"no command for the first scan: {policy.lines()[-3:]}"
        yield sim, policy
    finally:
        sim.close()
        rclpy.try_shutdown(context=context)
        assert policy.stop() in (0, -15), policy.lines()[-3:]


def start_episode(sim: SimNode, key) -> None:
    """Reset the world, publish its pose, then send its goal (the node drops a goal on an odometry jump)."""
    sim.odom_offset = (0.0, 0.0)
    sim.robot.reset(key)
    sim.publish(scan=False)
    sim.spin_until(lambda: False, 0.1)
    goals = sim.goals
    sim.send_goal(sim.robot.goal)
    assert sim.spin_until(lambda: sim.goals > goals, 5), "the sim did not receive its goal"


def finish(sim: SimNode, limit: int | None = None) -> Outcome:
    """Lock-step cycles until the episode ends (or `limit` cycles); every scan must be answered.
    An ended episode gets one more scan, of the final pose (at the goal, the node says `reached`)."""
    cycles = 0
    while sim.robot.outcome == Outcome.RUNNING and (limit is None or cycles < limit):
        assert sim.cycle(REPLY_TIMEOUT), "a scan was not answered"
        cycles += 1
    if sim.robot.outcome != Outcome.RUNNING:
        assert sim.cycle(REPLY_TIMEOUT), "the final scan was not answered"
    return sim.robot.outcome


def spare_world(evaluated, index: int):
    """The index-th held-out world past the comparison's that `navjax.evaluate` saw the policy reach."""
    reached = [EPISODES + i for i in range(SPARE) if evaluated[EPISODES + i] == Outcome.SUCCESS]
    assert len(reached) > index, f"the policy reached only {len(reached)} of the {SPARE} spare worlds"
    return eval_keys(EPISODES + SPARE)[reached[index]]


def test_closed_loop_over_dds_reaches_goals_as_often_as_evaluate(loop, evaluated):
    sim, policy = loop
    keys = eval_keys(EPISODES)
    outcomes, reached_before, answered_before = [], policy.count("navjax policy: reached"), sim.replies
    for key in keys:
        start_episode(sim, key)
        outcomes.append(finish(sim))
    closed = np.mean([o == Outcome.SUCCESS for o in outcomes])
    reference = np.mean(evaluated[:EPISODES] == Outcome.SUCCESS)
    print(f"closed loop over DDS: {closed:.0%} of {EPISODES} held-out worlds; navjax.evaluate: {reference:.0%}; "
          f"round trip median {1e3 * np.median(sim.round_trips):.2f} ms")
    assert reference >= 0.8, f"the test policy is too weak to compare with: {reference:.0%}"
    assert closed >= reference - 0.10, (outcomes, evaluated[:EPISODES])
    assert sim.replies - answered_before > 10 * EPISODES  # every scan answered (finish), and many of them
    # the node saw each goal reached that the world scored (its own goal test, from odometry)
    assert policy.count("navjax policy: reached") - reached_before == round(closed * EPISODES)


def test_scans_that_stop_stop_the_robot_then_it_drives_on(loop, evaluated):
    sim, policy = loop
    start_episode(sim, spare_world(evaluated, 0))
    finish(sim, limit=5)
    assert sim.command[0] > 0 and sim.robot.outcome == Outcome.RUNNING
    stale_lines, last_scan = policy.count("navjax policy: stale"), time.perf_counter()
    period = sim.robot.env.config.control_dt
    while time.perf_counter() - last_scan < STALE_AFTER + 1.0:  # odometry only, in real time
        deadline = time.perf_counter() + period
        sim.publish(scan=False)
        sim.spin_until(lambda: time.perf_counter() >= deadline, period + 1)
        sim.robot.step(*sim.command)
    stops = [t - last_scan for t, v, omega in sim.received if t > last_scan and v == 0 and omega == 0]
    # the node times staleness from its receipt of the last scan, a round trip before `last_scan`
    assert stops and STALE_AFTER - 0.1 <= stops[0] <= STALE_AFTER + period + 0.5, stops[:3]
    assert sim.command == (0.0, 0.0) and sim.robot.velocity == (0.0, 0.0)
    assert policy.count("navjax policy: stale (last scan") == stale_lines + 1
    deadline = time.perf_counter() + period  # scans again: one real-time period takes every stop in flight
    sim.publish()
    sim.spin_until(lambda: time.perf_counter() >= deadline, period + 1)
    sim.robot.step(*sim.command)
    assert finish(sim) == Outcome.SUCCESS


def test_nan_and_inf_readings_drive_on_and_a_mostly_nan_scan_stops(loop, evaluated):
    sim, policy = loop
    rng = np.random.default_rng(0)
    start_episode(sim, spare_world(evaluated, 1))
    finish(sim, limit=5)
    line = "bad scan (scan with 70 % NaN readings; at most 50 % allowed): stopped"
    ranges, before = sim.robot.ranges.copy(), policy.count(line)
    ranges[rng.choice(len(ranges), 252, replace=False)] = np.nan  # 70 % NaN
    assert sim.cycle(REPLY_TIMEOUT, ranges=ranges) and sim.command == (0.0, 0.0)
    assert policy.count(line) == before + 1
    while sim.robot.outcome == Outcome.RUNNING:  # from here on 10 % NaN and 10 % +inf in every scan
        ranges = sim.robot.ranges.copy()
        beams = rng.choice(len(ranges), 72, replace=False)
        ranges[beams[:36]], ranges[beams[36:]] = np.nan, np.inf
        assert sim.cycle(REPLY_TIMEOUT, ranges=ranges) and sim.command != (0.0, 0.0)
    assert sim.robot.outcome == Outcome.SUCCESS


def test_a_scan_of_another_beam_count_is_answered_with_a_stop(loop, evaluated):
    sim, policy = loop
    start_episode(sim, spare_world(evaluated, 2))
    finish(sim, limit=5)
    assert sim.command[0] > 0
    line = "bad scan (scan of 180 beams; expected 360): stopped"
    before = policy.count(line)
    assert sim.cycle(REPLY_TIMEOUT, ranges=sim.robot.ranges[::2]) and sim.command == (0.0, 0.0)
    assert policy.count(line) == before + 1
    assert finish(sim) == Outcome.SUCCESS


def test_an_odometry_jump_drops_the_goal_until_a_new_one_comes(loop, evaluated):
    sim, policy = loop
    start_episode(sim, spare_world(evaluated, 3))
    finish(sim, limit=5)
    jumps = policy.count("navjax policy: odometry jumped")
    sim.odom_offset = (1.0, 0.0)  # odometry jumps a metre (a reset, a wheel slip)
    for _ in range(5):
        assert sim.cycle(REPLY_TIMEOUT) and sim.command == (0.0, 0.0)
    assert policy.count("navjax policy: odometry jumped") == jumps + 1
    assert sim.robot.outcome == Outcome.RUNNING
    x, y = sim.robot.goal
    line = f"goal ({x + 1:.2f}, {y:.2f}) in 'odom'"
    before = policy.count(line)
    sim.send_goal(sim.robot.goal)  # the same goal, in the jumped odometry frame
    assert sim.spin_until(lambda: policy.count(line) > before, 5)
    assert finish(sim) == Outcome.SUCCESS


def test_a_goal_in_another_frame_is_refused(loop, evaluated):
    sim, policy = loop
    line = "goal in frame 'map' refused: goals must be in the odometry frame 'odom': stopped"
    refused, goals = policy.count(line), sim.goals
    sim.robot.reset(spare_world(evaluated, 0))
    sim.publish(scan=False)
    sim.spin_until(lambda: False, 0.1)
    sim.send_goal(sim.robot.goal, frame="map")
    sim.spin_until(lambda: False, 0.2)
    for _ in range(5):
        assert sim.cycle(REPLY_TIMEOUT) and sim.command == (0.0, 0.0)
    assert policy.count(line) == refused + 1
    assert sim.robot.steps == 0 and sim.goals == goals  # the robot never moved; the sim refused it too
    start_episode(sim, spare_world(evaluated, 0))
    assert finish(sim) == Outcome.SUCCESS

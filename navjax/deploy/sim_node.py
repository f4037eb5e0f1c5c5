"""A simulated TurtleBot3 as a ROS 2 node: `python -m navjax.deploy.sim_node [--run RUN_DIR]`.

It steps one navjax world (the `kinematic` robot or the MJX `wheels` one) on the commands that
arrive on `/cmd_vel` and publishes what a TurtleBot3 bringup publishes:

- `/scan` (sensor_msgs/LaserScan, frame `base_scan`, sensor-data QoS): an LDS-01 sweep of the
  world, `Lds01`'s 360 beams counter-clockwise from the lidar's forward axis (angle_min 0,
  increment 1 degree), range_min 0.12 m, range_max 3.5 m, following REP 117: +inf where nothing
  is within range_max, -inf nearer than range_min; optional Gaussian noise (`--noise`, m).
- `/odom` (nav_msgs/Odometry, frame `odom`, child frame `base_footprint`): the pose of the axle
  midpoint and the robot's (v, omega). The sim's `odom` is the world frame: its odometry is exact.

A goal comes on `/goal_pose` (geometry_msgs/PoseStamped in `odom`; other frames are ignored with
one line) and replaces the world's own; `--send-goal` publishes the world's own goal there at the
start of each episode, so the sim and `python -m navjax.deploy.ros2` close the loop by themselves.
The transforms are the messages' frames: `odom` -> `base_footprint` is /odom itself;
base_footprint -> base_link -> base_scan are the fixed offsets of the robot model
(docs/deployment.md). No /tf is published: tf2_msgs is not on the package registry.

Time. `--rate R` steps one control period (the world's control_dt, 0.2 s) every control_dt / R
seconds with the last command received (R = 1: real time, as a robot). `--lockstep` publishes a
scan, waits for the command it causes (up to `--reply-timeout`) and steps at once: the world
advances as fast as the policy answers, each command applied for exactly one control period, as
in training and in `navjax.evaluate`. Either way an episode's clock starts at the first non-zero
command (the robot stands until commanded), and it ends as the env's episode does (goal reached,
collision, time-out); the next episode is the next held-out world (`--world`, `--episodes`).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from navjax.config import DYNAMICS, LidarConfig
from navjax.env import NavEnv, Outcome
from navjax.robot.actions import from_velocity
from navjax.sensors import lidar


@dataclasses.dataclass(frozen=True)
class Lds01:
    """The TurtleBot3's LDS-01 lidar as the sim publishes it."""

    beams: int = 360
    """Beams per sweep, evenly spaced over the full turn from angle 0 (the lidar's forward axis)."""
    range_min: float = LidarConfig.range_min
    range_max: float = LidarConfig.range_max
    """Measurable range (m), the LDS-01's as navjax's lidar config holds it; outside it a reading is
    -inf (too near) or +inf (nothing), REP 117."""
    noise_std: float = 0.0
    """Standard deviation of Gaussian noise added to every measured reading (m)."""
    scan_time: float = 0.2
    """Seconds per sweep (5 Hz), as the driver reports it."""

    @property
    def angle_increment(self) -> float:
        return 2 * math.pi / self.beams

    def directions(self) -> np.ndarray:
        """Unit beam directions (beams, 3) in the lidar's frame."""
        angles = self.angle_increment * np.arange(self.beams)
        return np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], -1).astype(np.float32)

    def readings(self, distances: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Ray distances (m) as the driver reports them: noise, then REP 117's +inf / -inf."""
        r = np.asarray(distances, np.float64)
        hit = r <= self.range_max
        if rng is not None and self.noise_std > 0:
            r = r + self.noise_std * rng.standard_normal(r.shape)
        out = np.where(hit, r, np.inf)
        out = np.where(hit & (out < self.range_min), -np.inf, out)
        return np.where(hit & (out > self.range_max), np.inf, out).astype(np.float32)


class SimRobot:
    """One world of `env`, stepped on (v, omega) commands; no ROS. `reset(key)` first."""

    def __init__(self, env: NavEnv, lds: Lds01 = Lds01(), seed: int = 0):
        self.env, self.lds = env, lds
        self._reset, self._step = jax.jit(env.reset), jax.jit(env.step)
        self._sense = jax.jit(self._sense_fn)
        self._directions = jnp.asarray(lds.directions())
        self._rng = np.random.default_rng(seed)
        self.state = None

    def _sense_fn(self, nav):
        dyn = self.env.dynamics
        origin, rot = dyn.lidar_frame(nav.robot)
        scene = lidar.make_scene(self.env.config, nav.obstacles)
        if dyn.planar:
            c, s, bx, by = rot[0, 0], rot[1, 0], self._directions[:, 0], self._directions[:, 1]
            distances = lidar.cast_planar(origin, jnp.stack([c * bx - s * by, s * bx + c * by], -1), scene)
        else:
            distances = lidar.cast(origin, self._directions @ rot.T, scene)
        return distances, dyn.pose(nav.robot), dyn.velocity(nav.robot)

    def reset(self, key: jax.Array) -> None:
        """Start an episode in the world of `key` (a key of `navjax.world.layout.eval_keys`: a held-out world)."""
        self.state = self._reset(key)
        self.outcome, self.started = Outcome.RUNNING, False
        self._observe()

    def _observe(self) -> None:
        distances, pose, velocity = self._sense(self.state.pipeline_state)
        self.ranges = self.lds.readings(np.asarray(distances), self._rng)
        self.pose, self.velocity = tuple(float(c) for c in pose), tuple(float(c) for c in velocity)

    @property
    def goal(self) -> tuple[float, float]:
        return tuple(float(c) for c in np.asarray(self.state.pipeline_state.goal))

    @property
    def steps(self) -> int:
        return int(self.state.pipeline_state.steps)

    def set_goal(self, goal) -> None:
        """Replace the world's goal (x, y in the world, which is the sim's odom frame)."""
        nav = self.state.pipeline_state
        goal = jnp.asarray(goal, jnp.float32)
        distance = jnp.linalg.norm(goal - self.env.footprint(nav))
        nav = nav.replace(goal=goal, goal_distance=distance, initial_goal_distance=distance)
        self.state = self.state.replace(pipeline_state=nav.replace(waypoint=self.env.target(nav)))

    def step(self, v: float, omega: float) -> Outcome:
        """Drive one control period with (v, omega), clipped to the robot's limits as the env clips
        actions; nothing happens before the first non-zero command or after the episode ended."""
        if self.outcome != Outcome.RUNNING or (not self.started and v == 0 and omega == 0):
            return self.outcome
        self.started = True
        action = from_velocity(np.float32(v), np.float32(omega), self.env.config.robot)
        self.state = self._step(self.state, jnp.asarray(action, jnp.float32))
        self.outcome = Outcome(int(self.state.info["outcome"]))
        self._observe()
        return self.outcome


def quaternion_z(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by `yaw` about z."""
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


class SimNode:
    """`SimRobot` on ROS 2 topics: `publish()` sends /odom then /scan, commands and goals arrive
    through `spin_once` / `cycle`. `context` is an initialised rclpy Context (None: the default)."""

    def __init__(self, robot: SimRobot, *, stamped: bool = False, context=None, name: str = "navjax_sim",
                 scan_topic: str = "/scan", odom_topic: str = "/odom", goal_topic: str = "/goal_pose",
                 cmd_topic: str = "/cmd_vel", odom_frame: str = "odom"):
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan

        self.robot, self.odom_frame, self._LaserScan, self._Odometry = robot, odom_frame, LaserScan, Odometry
        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.scan_pub = self.node.create_publisher(LaserScan, scan_topic, qos_profile_sensor_data)
        self.odom_pub = self.node.create_publisher(Odometry, odom_topic, 10)
        self.goal_pub = self.node.create_publisher(PoseStamped, goal_topic, 10)
        self._PoseStamped = PoseStamped
        self.cmd_topic = cmd_topic
        self.node.create_subscription(TwistStamped if stamped else Twist, cmd_topic, self._on_cmd, 10)
        self.node.create_subscription(PoseStamped, goal_topic, self._on_goal, 10)
        self.stamped = stamped
        self.command, self.commands, self.goals, self.replies = (0.0, 0.0), 0, 0, 0
        self.received: collections.deque = collections.deque(maxlen=10_000)  # (time.perf_counter(), v, omega)
        self.odom_offset = (0.0, 0.0)  # where the world's origin lies in the published odom frame (m)
        self.round_trips: list[float] = []  # seconds from a scan's publish to the command answering it
        self._scan_stamp = self._published_at = None

    def log(self, text: str) -> None:
        self.node.get_logger().info(text)

    def _on_cmd(self, msg) -> None:
        """Any command is the robot's command; the answer to the last scan is the one stamped with
        its stamp (TwistStamped) or, unstamped, the first command after it."""
        twist = getattr(msg, "twist", msg)
        self.command, self.commands = (float(twist.linear.x), float(twist.angular.z)), self.commands + 1
        self.received.append((time.perf_counter(), *self.command))
        answers = self._published_at is not None and (not self.stamped or msg.header.stamp == self._scan_stamp)
        if answers:
            self.round_trips.append(time.perf_counter() - self._published_at)
            self._published_at, self.replies = None, self.replies + 1

    def _on_goal(self, msg) -> None:
        if msg.header.frame_id != self.odom_frame:
            self.log(f"goal in frame {msg.header.frame_id!r} ignored: goals must be in {self.odom_frame!r}")
            return
        dx, dy = self.odom_offset
        self.robot.set_goal((msg.pose.position.x - dx, msg.pose.position.y - dy))
        self.goals += 1

    def send_goal(self, goal, frame: str | None = None) -> None:
        """Publish a world point as a goal on /goal_pose, in the odom frame (or `frame`)."""
        goal = (goal[0] + self.odom_offset[0], goal[1] + self.odom_offset[1])
        msg = self._PoseStamped()
        msg.header.frame_id = self.odom_frame if frame is None else frame
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
        msg.pose.orientation.w = 1.0
        self.goal_pub.publish(msg)

    def odometry(self):
        """The robot's Odometry message (its position shifted by `odom_offset`: set it to make odometry jump)."""
        msg, (x, y, yaw), (v, omega) = self._Odometry(), self.robot.pose, self.robot.velocity
        offset = self.odom_offset
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id, msg.child_frame_id = self.odom_frame, "base_footprint"
        msg.pose.pose.position.x, msg.pose.pose.position.y = x + offset[0], y + offset[1]
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion_z(yaw)
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, omega
        return msg

    def laser_scan(self, ranges=None):
        """The LaserScan of the robot's current sweep (or of `ranges`, any length)."""
        lds, msg = self.robot.lds, self._LaserScan()
        ranges = self.robot.ranges if ranges is None else np.asarray(ranges, np.float32)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.header.frame_id = "base_scan"
        msg.angle_min, msg.angle_increment = 0.0, 2 * math.pi / len(ranges)
        msg.angle_max = msg.angle_increment * (len(ranges) - 1)
        msg.scan_time, msg.time_increment = lds.scan_time, lds.scan_time / len(ranges)
        msg.range_min, msg.range_max = lds.range_min, lds.range_max
        msg.ranges = ranges.tolist()
        return msg

    def publish(self, scan=True, ranges=None) -> None:
        """/odom, then (unless `scan` is False) /scan: the sweep, or `ranges` in its place."""
        self.odom_pub.publish(self.odometry())
        if scan:
            msg = self.laser_scan(ranges)
            self._scan_stamp, self._published_at = msg.header.stamp, time.perf_counter()
            self.scan_pub.publish(msg)

    def spin_until(self, done, timeout: float) -> bool:
        """Process callbacks until `done()` or `timeout` seconds pass; whether `done()`."""
        end = time.monotonic() + timeout
        while not done():
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))
        return True

    def cycle(self, reply_timeout: float = 1.0, **publish) -> bool:
        """One lock-step period: publish, wait for the command answering the scan (up to
        `reply_timeout` s), then step the robot with the last command received; whether it came."""
        before = self.replies
        self.publish(**publish)
        replied = self.spin_until(lambda: self.replies > before, reply_timeout)
        self.robot.step(*self.command)
        return replied

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m navjax.deploy.sim_node", description=__doc__.splitlines()[0])
    parser.add_argument("--run", help="simulate the world a training run's policy was trained on (its env config)")
    parser.add_argument("--scenario", default="arena", help="scenario without --run (navjax.scenarios)")
    parser.add_argument("--dynamics", default="kinematic", choices=DYNAMICS)
    parser.add_argument("--world", type=int, default=0, help="first held-out world (index into eval_keys)")
    parser.add_argument("--episodes", type=int, default=1, help="worlds played one after the other")
    parser.add_argument("--noise", type=float, default=0.0, help="scan noise standard deviation (m)")
    parser.add_argument("--rate", type=float, default=1.0, help="simulated seconds per wall second")
    parser.add_argument("--lockstep", action="store_true", help="step as soon as the command of a scan arrives")
    parser.add_argument("--reply-timeout", type=float, default=1.0, help="--lockstep: wait this long for a command (s)")
    parser.add_argument("--send-goal", action="store_true", help="publish each world's own goal on the goal topic")
    parser.add_argument("--stamped", action="store_true", help="/cmd_vel is TwistStamped (ROS 2 Jazzy TurtleBot3)")
    args = parser.parse_args(argv)
    for name in ("rate", "reply_timeout"):
        if not getattr(args, name) > 0:
            parser.error(f"--{name.replace('_', '-')}={getattr(args, name)}; must be > 0")
    if args.episodes < 1 or args.world < 0 or args.noise < 0:
        parser.error(f"--episodes={args.episodes} --world={args.world} --noise={args.noise}; need >= 1, >= 0, >= 0")
    return args


def make_world(args: argparse.Namespace) -> NavEnv:
    """The env to simulate: a run's (with --run) or a scenario's, on the chosen dynamics."""
    from navjax.env import make_env

    if args.run:
        from navjax.checkpoint import read_meta
        from navjax.evaluate.run_dirs import env_for_run

        return env_for_run(read_meta(args.run)[1], dynamics=args.dynamics)
    return make_env(args.scenario, dynamics=args.dynamics)


def play(sim: SimNode, keys, lockstep: bool, rate: float, reply_timeout: float, send_goal: bool) -> list[Outcome]:
    """Play one episode per key, one after the other; the outcomes."""
    outcomes, period = [], sim.robot.env.config.control_dt
    for i, key in enumerate(keys):
        sim.robot.reset(key)
        if send_goal:  # after the new pose: the policy node drops a goal when odometry jumps
            sim.publish(scan=False)
            sim.spin_until(lambda: False, 0.05)
            sim.send_goal(sim.robot.goal)
        while sim.robot.outcome == Outcome.RUNNING:
            if lockstep:
                sim.cycle(reply_timeout)
                continue
            deadline = time.monotonic() + period / rate
            sim.publish()
            sim.spin_until(lambda: time.monotonic() >= deadline, period / rate + 1)
            sim.robot.step(*sim.command)
        outcomes.append(sim.robot.outcome)
        sim.log(f"episode {i}: {sim.robot.outcome.name.lower()} after {sim.robot.steps} steps")
        sim.cycle(reply_timeout)  # the final pose, so that the policy node sees the goal reached
    return outcomes


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        import rclpy
    except ImportError as error:
        print(f"error: ROS 2 Python packages not found ({error.name}); pip install 'navjax[ros]'", file=sys.stderr)
        return 2
    from navjax.world.layout import eval_keys

    env = make_world(args)
    robot = SimRobot(env, Lds01(noise_std=args.noise))
    rclpy.init()
    sim = SimNode(robot, stamped=args.stamped)
    keys = eval_keys(args.world + args.episodes)[args.world:]
    try:
        sim.log("waiting for a node that subscribes to the scan and publishes commands")
        sim.spin_until(lambda: sim.node.count_subscribers(sim.scan_pub.topic_name) > 0
                       and sim.node.count_publishers(sim.cmd_topic) > 0, math.inf)
        outcomes = play(sim, keys, args.lockstep, args.rate, args.reply_timeout, args.send_goal)
        wins = sum(o == Outcome.SUCCESS for o in outcomes)
        sim.log(f"{wins} of {len(outcomes)} episodes reached the goal")
    except KeyboardInterrupt:
        pass
    finally:
        sim.close()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""A ROS 2 node that drives a robot with a trained policy: `python -m navjax.deploy.ros2 RUN_DIR`.

Subscribes to `/scan` (sensor_msgs/LaserScan), `/odom` (nav_msgs/Odometry) and `/goal_pose`
(geometry_msgs/PoseStamped, in the odometry's frame), and publishes `/cmd_vel`
(geometry_msgs/Twist, or TwistStamped with `--stamped`, as ROS 2 Jazzy's TurtleBot3 expects,
stamped with the stamp of the scan the command answers).
Each scan is answered at once by one command, computed from it, the latest odometry and the
goal: the LDS-01's 5 Hz is the policy's control rate (1 / control_dt). Nothing else publishes
but a watchdog at that rate, which publishes zero velocity while no scan has arrived for
`--stale-after` seconds (by the node's clock at receipt, so unsynchronised sensor clocks do not
matter). `rclpy` is imported only here, when the node starts.

What each message does (`Controller`; one log line when the status changes):

| input | behaviour |
|---|---|
| no goal, odometry or scan yet | zero velocity (`waiting`) |
| goal reached | zero velocity, the goal is dropped (`reached`); waits for the next goal |
| scans stop for more than `--stale-after` (0.5 s) | zero velocity at the control rate (`stale`); drives on when scans return |
| NaN / +inf / -inf readings | REP 117: +inf and NaN read as no return, -inf as too near (`navjax.deploy`); a scan with more than `--max-nan` (half) of its beams NaN is a bad scan |
| a scan with another beam count than the first (`--beams`), or one that misses a trained bearing | bad scan: answered with zero velocity (`bad scan`), drives on at the next good one |
| odometry that moves more than `--max-odom-jump` (0.3 m) between two messages | the goal is dropped, zero velocity (`odometry jumped`) until a new goal arrives |
| a goal in another frame than the odometry's (`odom`) | ignored, the current goal dropped, zero velocity (`goal refused`): there is no TF lookup here |

The decisions live in `Controller`, which has no ROS dependency.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from typing import Sequence

import numpy as np

WAITING, DRIVING, REACHED, STALE = "waiting", "driving", "reached", "stale"
BAD_SCAN, ODOM_JUMP, GOAL_REFUSED = "bad scan", "odometry jumped", "goal refused"


def yaw_of(q) -> float:
    """Heading (rad) of a quaternion with fields x, y, z, w."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


class Controller:
    """What to command at each scan or tick, from the latest scan, pose and goal (times in seconds).

    `stale_after`: seconds without a good scan before it stops; `beams`: the beam count a scan must
    have (None: the first scan's); `max_nan`: the largest fraction of NaN readings a good scan has;
    `max_odom_jump`: metres two consecutive odometry poses may be apart; `odom_frame`: the frame
    goals must be in (the odometry's own frame, once a message named it)."""

    def __init__(self, bridge, stale_after: float = 0.5, beams: int | None = None, max_nan: float = 0.5,
                 max_odom_jump: float = 0.3, odom_frame: str = "odom"):
        self.bridge, self.stale_after, self.beams = bridge, stale_after, beams
        self.max_nan, self.max_odom_jump, self.odom_frame = max_nan, max_odom_jump, odom_frame
        self.scan = self.scan_time = self.pose = self.goal = None
        self.hold: tuple[str, str] | None = None  # (status, reason) that keeps the robot stopped
        self.bad_scan: str | None = None
        self._new_reference = False  # a new goal: the next odometry is not compared with the last

    def on_scan(self, scan, now: float) -> str | None:
        """Take a scan; a bad one is not kept and gives the one-line reason (None if good)."""
        problem = self._check(scan)
        self.bad_scan = problem
        if problem is None:
            self.scan, self.scan_time = scan, now
            if self.beams is None:
                self.beams = len(scan.ranges)
        return problem

    def _check(self, scan) -> str | None:
        n = len(scan.ranges)
        if self.beams is not None and n != self.beams:
            return f"scan of {n} beams; expected {self.beams}"
        nan = float(np.mean(np.isnan(np.asarray(scan.ranges, np.float64)))) if n else 1.0
        if nan > self.max_nan:
            return f"scan with {100 * nan:.0f} % NaN readings; at most {100 * self.max_nan:.0f} % allowed"
        try:
            self.bridge.resample(scan)
        except ValueError as error:
            return str(error).splitlines()[0]
        return None

    def on_odom(self, pose: Sequence[float], frame: str | None = None) -> str | None:
        """Take an odometry pose (x, y, yaw); a jump drops the goal and gives the one-line reason."""
        pose = tuple(float(c) for c in pose)
        previous, self.pose = self.pose, pose
        if frame:
            self.odom_frame = frame
        if previous is None or self._new_reference:
            self._new_reference = False
            return None
        jump = math.hypot(pose[0] - previous[0], pose[1] - previous[1])
        if jump > self.max_odom_jump and self.goal is not None:
            self.goal, self.hold = None, (ODOM_JUMP, f"odometry jumped {jump:.2f} m (more than "
                                                     f"{self.max_odom_jump:g} m); goal dropped, send a new one")
            return self.hold[1]
        return None

    def on_goal(self, goal: Sequence[float], frame: str | None = None) -> str | None:
        """Take a goal (x, y); one in another frame is refused (the one-line reason), stopping the robot."""
        if frame is not None and frame != self.odom_frame:
            self.goal, self.hold = None, (GOAL_REFUSED, f"goal in frame {frame!r} refused: goals must be in "
                                                        f"the odometry frame {self.odom_frame!r}")
            return self.hold[1]
        self.goal, self.hold = (float(goal[0]), float(goal[1])), None
        self.bridge.reset()
        self._new_reference = True  # a goal sent just before or after an odometry reset is kept
        return None

    def stale(self, now: float) -> bool:
        return self.scan_time is None or now - self.scan_time > self.stale_after

    def tick(self, now: float) -> tuple[float, float, str]:
        """(v, omega, status): zero unless DRIVING."""
        if self.bad_scan is not None:
            self.bridge.reset()
            return 0.0, 0.0, BAD_SCAN
        if self.goal is None and self.hold is not None:
            return 0.0, 0.0, self.hold[0]
        if self.scan is None or self.pose is None or self.goal is None:
            return 0.0, 0.0, WAITING
        if self.stale(now):
            self.bridge.reset()
            return 0.0, 0.0, STALE
        if self.bridge.reached(self.pose, self.goal):
            self.goal = None
            return 0.0, 0.0, REACHED
        v, omega = self.bridge.step(self.scan, self.pose, self.goal)
        return v, omega, DRIVING

    def reason(self, status: str, now: float) -> str:
        """The one log line of a status."""
        if status == BAD_SCAN:
            return f"bad scan ({self.bad_scan}): stopped"
        if status in (ODOM_JUMP, GOAL_REFUSED) and self.hold is not None:
            return f"{self.hold[1]}: stopped"
        if status == STALE:
            age = "no scan yet" if self.scan_time is None else f"last scan {now - self.scan_time:.2f} s ago"
            return f"stale ({age}, more than {self.stale_after:g} s): stopped"
        return status


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m navjax.deploy.ros2", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="training run directory (or its checkpoints/ folder)")
    parser.add_argument("--scan-topic", default="/scan")
    parser.add_argument("--odom-topic", default="/odom")
    parser.add_argument("--goal-topic", default="/goal_pose")
    parser.add_argument("--cmd-topic", default="/cmd_vel")
    parser.add_argument("--stamped", action="store_true", help="publish TwistStamped (ROS 2 Jazzy TurtleBot3)")
    parser.add_argument("--stale-after", type=float, default=0.5, help="stop when the last scan is older (s)")
    parser.add_argument("--beams", type=int, default=None, help="beams a scan must have (default: the first scan's)")
    parser.add_argument("--max-nan", type=float, default=0.5, help="largest fraction of NaN readings in a good scan")
    parser.add_argument("--max-odom-jump", type=float, default=0.3, help="drop the goal when odometry jumps more (m)")
    parser.add_argument("--odom-frame", default="odom", help="goals' frame until an odometry message names its own")
    parser.add_argument("--rule", default="nearest", choices=("nearest", "sector_min"), help="beam resampling rule")
    parser.add_argument("--mount-yaw", type=float, default=0.0, help="lidar yaw relative to the base (rad)")
    parser.add_argument("--seed", type=int, default=0, help="which policy of a --seeds K run")
    parser.add_argument("--latency-report", type=int, default=0, metavar="N",
                        help="log the median and p99 scan-to-cmd_vel time every N scans (0: never)")
    args = parser.parse_args(argv)
    checks = ((args.stale_after > 0, "--stale-after", args.stale_after), (0 <= args.max_nan <= 1, "--max-nan", args.max_nan),
              (args.max_odom_jump > 0, "--max-odom-jump", args.max_odom_jump),
              (args.beams is None or args.beams > 0, "--beams", args.beams),
              (args.latency_report >= 0, "--latency-report", args.latency_report))
    for ok, flag, value in checks:
        if not ok:
            parser.error(f"{flag}={value} is out of range")
    return args


def latency_line(seconds: Sequence[float]) -> str:
    """The one log line of `--latency-report`."""
    ms = 1e3 * np.asarray(seconds)
    return (f"scan to cmd_vel over the last {len(ms)} scans: median {np.median(ms):.3f} ms, "
            f"p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms")


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> None:
    args = parse_args(argv)
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from rclpy.signals import SignalHandlerOptions
        from sensor_msgs.msg import LaserScan
    except ImportError as error:
        print(f"error: ROS 2 Python packages not found ({error.name}); pip install 'navjax[ros]' "
              f"or source a ROS 2 install, e.g. `source /opt/ros/jazzy/setup.bash`", file=sys.stderr)
        raise SystemExit(2)

    from navjax.checkpoint import CheckpointError
    from navjax.deploy import Bridge, Scan
    from navjax.inference import low_latency_cpu

    low_latency_cpu()  # one observation at a time: no thread hand-off per JAX call
    try:
        bridge = Bridge.from_run(args.run_dir, rule=args.rule, mount_yaw=args.mount_yaw, seed=args.seed)
    except (CheckpointError, ValueError) as error:
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    controller = Controller(bridge, args.stale_after, args.beams, args.max_nan, args.max_odom_jump, args.odom_frame)

    # Ctrl-C and SIGTERM end the spin here, with the context still up to publish the last stop
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    node = Node("navjax_policy")
    log = node.get_logger()
    seconds = lambda: node.get_clock().now().nanoseconds * 1e-9  # noqa: E731
    publisher = node.create_publisher(TwistStamped if args.stamped else Twist, args.cmd_topic, 10)
    last = {"status": None}
    latencies: list[float] = []

    def publish(v: float, omega: float, status: str, now: float, stamp=None) -> None:
        msg = TwistStamped() if args.stamped else Twist()
        twist = msg.twist if args.stamped else msg
        if args.stamped:  # the time of the scan the command answers; the watchdog's: now
            msg.header.stamp = node.get_clock().now().to_msg() if stamp is None else stamp
            msg.header.frame_id = "base_link"
        twist.linear.x, twist.angular.z = float(v), float(omega)
        if status != last["status"]:  # logged before the command goes out: the log is in causal order
            log.info(f"navjax policy: {controller.reason(status, now)}")
            last["status"] = status
        publisher.publish(msg)

    def on_scan(msg) -> None:
        start = time.perf_counter()
        now = seconds()
        controller.on_scan(Scan.from_msg(msg), now)
        publish(*controller.tick(now), now, msg.header.stamp)
        if args.latency_report:
            latencies.append(time.perf_counter() - start)
            if len(latencies) == args.latency_report:
                log.info(latency_line(latencies))
                latencies.clear()

    def on_odom(msg) -> None:  # a jump stops the robot at the next scan's command
        p = msg.pose.pose
        controller.on_odom((p.position.x, p.position.y, yaw_of(p.orientation)), msg.header.frame_id)

    def on_goal(msg) -> None:  # so does a refused goal
        x, y, frame = msg.pose.position.x, msg.pose.position.y, msg.header.frame_id
        if controller.on_goal((x, y), frame) is None:
            log.info(f"navjax policy: goal ({x:.2f}, {y:.2f}) in {frame!r}")

    def watchdog() -> None:
        now = seconds()
        if controller.stale(now):
            publish(0.0, 0.0, STALE if controller.scan_time is not None else WAITING, now)

    node.create_subscription(Odometry, args.odom_topic, on_odom, 10)
    node.create_subscription(LaserScan, args.scan_topic, on_scan, qos_profile_sensor_data)
    node.create_subscription(PoseStamped, args.goal_topic, on_goal, 10)
    node.create_timer(bridge.config.control_dt, watchdog)
    log.info(f"navjax policy {bridge.policy!r}: one command per scan, stops after {args.stale_after:g} s without one")
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        publisher.publish(TwistStamped() if args.stamped else Twist())  # leave the robot stopped
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()

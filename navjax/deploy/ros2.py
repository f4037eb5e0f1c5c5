"""A ROS 2 node that drives a robot with a trained policy: `python -m navjax.deploy.ros2 RUN_DIR`.

Subscribes to `/scan` (sensor_msgs/LaserScan), `/odom` (nav_msgs/Odometry) and `/goal_pose`
(geometry_msgs/PoseStamped, in the odometry frame), and publishes `/cmd_vel`
(geometry_msgs/Twist, or TwistStamped with `--stamped`, as ROS 2 Jazzy's TurtleBot3 expects) at
the policy's control rate (1 / control_dt). It publishes zero velocity while it has no goal, odometry or
scan yet, when the goal is reached (then it waits for the next goal) and while the last scan is
older than `--stale-after` seconds (by the node's clock at receipt, so unsynchronised sensor
clocks do not matter). `rclpy` is imported only here, when the node starts.

The decisions live in `Controller`, which has no ROS dependency, so they are tested without ROS.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Sequence


WAITING, DRIVING, REACHED, STALE = "waiting", "driving", "reached", "stale"


def yaw_of(q) -> float:
    """Heading (rad) of a quaternion with fields x, y, z, w."""
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


class Controller:
    """What to command at each tick, from the latest scan, pose and goal (times in seconds)."""

    def __init__(self, bridge, stale_after: float = 0.5):
        self.bridge, self.stale_after = bridge, stale_after
        self.scan = self.scan_time = self.pose = self.goal = None

    def on_scan(self, scan, now: float) -> None:
        self.scan, self.scan_time = scan, now

    def on_odom(self, pose: Sequence[float]) -> None:
        self.pose = tuple(float(c) for c in pose)

    def on_goal(self, goal: Sequence[float]) -> None:
        self.goal = (float(goal[0]), float(goal[1]))
        self.bridge.reset()

    def tick(self, now: float) -> tuple[float, float, str]:
        """(v, omega, status): zero unless DRIVING."""
        if self.scan is None or self.pose is None or self.goal is None:
            return 0.0, 0.0, WAITING
        if now - self.scan_time > self.stale_after:
            self.bridge.reset()
            return 0.0, 0.0, STALE
        if self.bridge.reached(self.pose, self.goal):
            self.goal = None
            return 0.0, 0.0, REACHED
        v, omega = self.bridge.step(self.scan, self.pose, self.goal)
        return v, omega, DRIVING


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m navjax.deploy.ros2", description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="training run directory (or its checkpoints/ folder)")
    parser.add_argument("--scan-topic", default="/scan")
    parser.add_argument("--odom-topic", default="/odom")
    parser.add_argument("--goal-topic", default="/goal_pose")
    parser.add_argument("--cmd-topic", default="/cmd_vel")
    parser.add_argument("--stamped", action="store_true", help="publish TwistStamped (ROS 2 Jazzy TurtleBot3)")
    parser.add_argument("--stale-after", type=float, default=0.5, help="stop when the last scan is older (s)")
    parser.add_argument("--rule", default="nearest", choices=("nearest", "sector_min"), help="beam resampling rule")
    parser.add_argument("--mount-yaw", type=float, default=0.0, help="lidar yaw relative to the base (rad)")
    parser.add_argument("--seed", type=int, default=0, help="which policy of a --seeds K run")
    return parser.parse_args(argv)


def main(argv=None) -> None:
    args = parse_args(argv)
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.node import Node
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
    except ImportError as error:
        print(f"error: ROS 2 Python packages not found ({error.name}); source a ROS 2 install first, "
              f"e.g. `source /opt/ros/humble/setup.bash`", file=sys.stderr)
        raise SystemExit(2)

    from navjax.checkpoint import CheckpointError
    from navjax.deploy import Bridge, Scan

    try:
        bridge = Bridge.from_run(args.run_dir, rule=args.rule, mount_yaw=args.mount_yaw, seed=args.seed)
    except (CheckpointError, ValueError) as error:
        print(f"error: {str(error).splitlines()[0]}", file=sys.stderr)
        raise SystemExit(2)
    controller = Controller(bridge, args.stale_after)

    rclpy.init()
    node = Node("navjax_policy")
    seconds = lambda: node.get_clock().now().nanoseconds * 1e-9  # noqa: E731
    node.create_subscription(LaserScan, args.scan_topic, lambda m: controller.on_scan(Scan.from_msg(m), seconds()),
                             qos_profile_sensor_data)
    node.create_subscription(Odometry, args.odom_topic, lambda m: controller.on_odom(
        (m.pose.pose.position.x, m.pose.pose.position.y, yaw_of(m.pose.pose.orientation))), 10)
    node.create_subscription(PoseStamped, args.goal_topic,
                             lambda m: controller.on_goal((m.pose.position.x, m.pose.position.y)), 10)
    publisher = node.create_publisher(TwistStamped if args.stamped else Twist, args.cmd_topic, 10)
    last = {"status": None}

    def tick():
        v, omega, status = controller.tick(seconds())
        msg = TwistStamped() if args.stamped else Twist()
        twist = msg.twist if args.stamped else msg
        if args.stamped:
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.header.frame_id = "base_link"
        twist.linear.x, twist.angular.z = float(v), float(omega)
        publisher.publish(msg)
        if status != last["status"]:
            node.get_logger().info(f"navjax policy: {status}")
            last["status"] = status

    node.create_timer(bridge.config.control_dt, tick)
    node.get_logger().info(f"navjax policy {bridge.policy!r} at {1 / bridge.config.control_dt:.1f} Hz")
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

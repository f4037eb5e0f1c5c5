"""Scan-to-command latency of the ROS 2 policy node over loopback DDS.

    python benchmarks/ros2_latency.py [RUN_DIR] [--scans 1000] [--json benchmarks/ros2_latency.json]

Starts `python -m navjax.deploy.ros2 RUN_DIR --stamped --latency-report SCANS` in a process of its
own, as deployed, and drives it with `navjax.deploy.sim_node`'s simulated TurtleBot3 in lock-step
on held-out worlds (each scan waits for the command it causes) until the node has answered two
windows of SCANS scans. Two times per scan, each as median, p99 and max over the second window
(the first holds the node's compilation):

- in the node: from the scan callback's start to the command's publish (what `--latency-report` logs);
- round trip: from the sim publishing the scan to the sim receiving the command stamped with it
  (both DDS hops and the sim's own rclpy overhead: an upper bound on the time from a scan's arrival);
- for reference, `Bridge.step` (observation, policy, command) called in a loop in this process.

Without RUN_DIR it trains the small PPO policy of tests/test_ros2.py first (about 20 s of CPU).
ROS_DOMAIN_ID is this process's id modulo 100 plus 1 unless set; discovery stays on this host.
Needs the `ros` extra (`pip install -e '.[ros]'`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", nargs="?", help="training run (default: train a small PPO policy on `empty`)")
    parser.add_argument("--scans", type=int, default=1000, help="scans per measured window (>= 1000 for a p99)")
    parser.add_argument("--json", default=str(Path(__file__).with_suffix(".json")), help="where to write the results")
    args = parser.parse_args(argv)
    if args.scans < 100:
        parser.error(f"--scans={args.scans}; must be >= 100")
    return args


def train_small(path: Path) -> Path:
    import jax

    import navjax
    from navjax.agents import ppo
    from navjax.training import train

    jax.config.update("jax_disable_most_optimizations", True)
    config = dataclasses.replace(ppo.PPOConfig(), num_envs=256, total_steps=256 * 32 * 24, chunk_iterations=8,
                                 policy_hidden=(32, 32), value_hidden=(64, 64))
    train(ppo.make_agent(navjax.make_env("empty"), config), seed=0, run_dir=path, eval_episodes=0, progress=False)
    jax.config.update("jax_disable_most_optimizations", False)
    return path


def stats(seconds) -> dict:
    ms = 1e3 * np.asarray(seconds)
    return {"scans": int(len(ms)), "median_ms": round(float(np.median(ms)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3), "max_ms": round(float(ms.max()), 3)}


def bridge_alone(run_dir: Path, sim, calls: int) -> dict:
    """`Bridge.step` on the sim's current scan in a loop in this process: the node's computation
    without DDS, rclpy or waking up."""
    from navjax.deploy import Bridge, Scan

    bridge = Bridge.from_run(str(run_dir))
    scan = Scan.from_msg(sim.laser_scan())
    pose, goal = sim.robot.pose, sim.robot.goal
    bridge.step(scan, pose, goal)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        bridge.step(scan, pose, goal)
        times.append(time.perf_counter() - start)
    return stats(times)


WINDOW = re.compile(r"over the last (\d+) scans: median ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms")


def main(argv=None) -> dict:
    args = parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy

    from navjax.checkpoint import read_meta
    from navjax.deploy.sim_node import SimNode, SimRobot, play
    from navjax.evaluate.run_dirs import env_for_run
    from navjax.world.layout import eval_keys

    scratch = Path(tempfile.mkdtemp(prefix="ros2-latency-"))
    run_dir = Path(args.run_dir) if args.run_dir else train_small(scratch / "run")
    log = scratch / "policy.log"
    node = subprocess.Popen([sys.executable, "-m", "navjax.deploy.ros2", str(run_dir), "--stamped",
                             "--latency-report", str(args.scans)], stdout=subprocess.DEVNULL, stderr=log.open("w"),
                            env={**os.environ, "ROS_LOG_DIR": str(scratch), "RCUTILS_LOGGING_BUFFERED_STREAM": "0"})
    windows = lambda: [m.groups() for m in map(WINDOW.search, log.read_text().splitlines()) if m]  # noqa: E731
    rclpy.init()
    sim = SimNode(SimRobot(env_for_run(read_meta(run_dir)[1], dynamics="kinematic")), stamped=True)
    try:
        if not sim.spin_until(lambda: sim.node.count_publishers("/cmd_vel") > 0 or node.poll() is not None, 180):
            raise SystemExit("error: the policy node did not come up within 180 s")
        outcomes, keys, started = [], eval_keys(200), time.perf_counter()
        while len(windows()) < 2:
            if node.poll() is not None or len(outcomes) == len(keys):
                raise SystemExit(f"error: the policy node exited or went silent: {log.read_text().splitlines()[-1:]}")
            outcomes += play(sim, keys[len(outcomes):len(outcomes) + 1], lockstep=True, rate=1.0, reply_timeout=30.0,
                             send_goal=True)
        wall = time.perf_counter() - started
        scans, median, p99, worst = windows()[1]
        result = {
            "in_node": {"scans": int(scans), "median_ms": float(median), "p99_ms": float(p99), "max_ms": float(worst)},
            "round_trip": stats(sim.round_trips[-int(scans):]),
            "bridge_alone": bridge_alone(run_dir, sim, int(scans)),
            "episodes": len(outcomes), "successes": sum(o.name == "SUCCESS" for o in outcomes),
            "wall_seconds": round(wall, 1), "load_average_1min": round(os.getloadavg()[0], 2),
            "cpu_count": os.cpu_count(), "run_dir": str(run_dir) if args.run_dir else "small PPO on `empty`",
            "command": "python benchmarks/ros2_latency.py" + (f" {args.run_dir}" if args.run_dir else ""),
        }
    finally:
        sim.close()
        rclpy.try_shutdown()
        node.terminate()
        node.wait(30)
    print("| scan to cmd_vel | scans | median (ms) | p99 (ms) | max (ms) |\n|---|---|---|---|---|")
    for key, name in (("in_node", "in the node: scan callback to cmd_vel publish"),
                      ("round_trip", "round trip: sim publishes the scan to sim receives its cmd_vel"),
                      ("bridge_alone", "`Bridge.step` alone, in a loop (no DDS)")):
        r = result[key]
        print(f"| {name} | {r['scans']} | {r['median_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} |")
    print(f"{result['episodes']} episodes ({result['successes']} reached the goal), {result['wall_seconds']} s, "
          f"load average {result['load_average_1min']} on {result['cpu_count']} CPUs")
    Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()

"""Train DQN on a navjax scenario: `python train/dqn.py --num-envs 512`. `--help` lists every flag.

The policy picks one row of the env's action table: turtlebot3_drlnav's five (v, omega) actions by
default, or paper 001's four with `--env action_set=paper001 robot.v_min=-0.22` (backward needs the
negative speed; `navjax.config.ACTION_TABLES`).
"""

from navjax.cli import main

if __name__ == "__main__":
    main("dqn")

"""Train DQN on a navjax scenario: `python train/dqn.py --num-envs 512`. `--help` lists every flag.

The policy picks one of turtlebot3_drlnav's five (v, omega) actions (`navjax.robot.DISCRETE_ACTIONS`).
"""

from navjax.cli import main

if __name__ == "__main__":
    main("dqn")

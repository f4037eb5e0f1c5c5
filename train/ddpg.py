"""Train DDPG on a navjax scenario: `python train/ddpg.py --num-envs 512`. `--help` lists every flag."""

from navjax.cli import main

if __name__ == "__main__":
    main("ddpg")

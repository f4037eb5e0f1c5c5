"""Train PPO on a navjax scenario: `python train/ppo.py`. `--help` lists every flag."""

from navjax.cli import main

if __name__ == "__main__":
    main("ppo")

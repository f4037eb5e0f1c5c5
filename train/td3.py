"""Train TD3 on a navjax scenario: `python train/td3.py --num-envs 512`. `--help` lists every flag."""

from navjax.agents import td3
from navjax.cli import main

if __name__ == "__main__":
    main("td3", td3.TD3Config, td3.make_agent)

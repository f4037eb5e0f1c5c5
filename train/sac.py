"""Train SAC on a navjax scenario: `python train/sac.py`. `--help` lists every flag."""

from navjax.agents import sac
from navjax.cli import main

if __name__ == "__main__":
    main("sac", sac.SACConfig, sac.make_agent)

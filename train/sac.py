"""Train SAC on a navjax scenario: `python train/sac.py`. `--help` lists every flag."""

from navjax.cli import main

if __name__ == "__main__":
    main("sac")

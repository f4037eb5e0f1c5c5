"""Training any `Agent`: the host driver (`driver.train`), run directories, metrics logs, the
K-seed program and the multi-seed summary."""

from navjax.training.driver import train
from navjax.training.rundir import RunError

__all__ = ["RunError", "train"]

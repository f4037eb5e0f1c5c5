"""Training a run (`navjax.spec.RunSpec`): the host driver (`driver.train`,
`driver.train_spec`), run directories, metrics logs, the K-seed program and the multi-seed summary."""

from navjax.training.driver import train, train_spec
from navjax.training.rundir import RunError
from navjax.spec import RunSpec, build

__all__ = ["RunError", "RunSpec", "build", "train", "train_spec"]

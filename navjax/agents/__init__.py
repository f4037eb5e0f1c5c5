"""Pure-JAX learners, each a module of module-level functions over `flax.struct` states (`init`,
`act`, `update`, `policy`, and `make_agent` -> the `Agent` of `base.py` that `navjax.training.train`
runs). The policy artifact and the registry of network kinds are in `policy.py`; shared machinery:
`offpolicy.py` (the collection, replay and n-step loop TD3, DDPG, SAC and DQN call), `replay.py`,
`networks.py`, `normalizer.py`, `losses.py`, `exploration.py`, `distributions.py`."""

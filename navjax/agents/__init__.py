"""Pure-JAX learners, each an `Agent` (`base.py`: init / train_chunk / policy) that
`navjax.training.train` runs. The policy artifact and the registry of network kinds are in
`policy.py`; shared machinery: `offpolicy.py` (TD3, DDPG, SAC's loop), `replay.py`, `networks.py`,
`normalizer.py`, `losses.py`, `exploration.py`, `distributions.py`."""

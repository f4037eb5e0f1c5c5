"""DDPG (Lillicrap et al., 2016): TD3's update with one critic, no target smoothing and no delay.

Exploration defaults to paper 000's Ornstein-Uhlenbeck noise (theta 0.15, sigma 0.2).
"""

from __future__ import annotations

import dataclasses

from navjax.agents import td3


@dataclasses.dataclass(frozen=True)
class DDPGConfig(td3.TD3Config):
    policy_delay: int = 1
    target_noise: float = 0.0
    target_noise_clip: float = 0.0
    num_critics: int = 1
    exploration: str = "ou"
    n_step: int = 1
    """Classic one-step DDPG (paper 000)."""


make_learner = td3.make_learner


def make_agent(env, config: DDPGConfig = DDPGConfig()):
    """DDPG on any brax-API env, as an `Agent` for `navjax.training.train`."""
    return td3.make_agent(env, config, name="ddpg")


def train(env, config: DDPGConfig = DDPGConfig(), **options) -> dict:
    """Train DDPG on `env` and return the held-out evaluation; `options` are `navjax.training.train`'s."""
    from navjax.training import train as run

    return run(make_agent(env, config), **options)

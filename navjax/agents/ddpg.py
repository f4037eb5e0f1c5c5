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


init, act, update, policy = td3.init, td3.act, td3.update, td3.policy
start, train_chunk = td3.start, td3.train_chunk


def make_agent(env, config: DDPGConfig = DDPGConfig()):
    """DDPG on any brax-API env, as an `Agent` for `navjax.training.train`."""
    return td3.make_agent(env, config, name="ddpg")

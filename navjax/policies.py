"""The one policy protocol: what every consumer of a policy takes.

A `Policy` is either

* a `PolicyBundle` (`navjax.agents.policy`): the artifact every learner's `policy(state)` returns,
  checkpoints store and `navjax.inference.load_policy(run).bundle` restores, or
* a plain callable `act(obs (N, O)) -> actions (N, A)`, deterministic, in [-1, 1]^A: a scripted
  controller (`navjax.controllers.scripted_policy`), a loaded or exported policy
  (`navjax.inference`), another library's network.

An optional `algorithm` attribute (a string) names a policy in evaluation reports. The evaluator
(`navjax.evaluate`), export (`navjax.inference.export`) and the robot bridge
(`navjax.deploy.Bridge`) take either. Inside jitted code a bundle travels as a traced argument,
so every bundle of one network spec shares one compilation; a callable is a jit static
(compiled once per callable object, so pass the same object to reuse a compilation).
"""

from __future__ import annotations

from typing import Callable, Union

import jax
import jax.numpy as jnp

from navjax.agents.policy import PolicyBundle

Act = Callable[[jax.Array], jax.Array]
"""A plain policy: observations (N, O) -> actions (N, A)."""
Policy = Union[PolicyBundle, Act]


def act_of(policy: Policy) -> Act:
    """The policy as a plain `act(obs (N, O)) -> actions (N, A)` (a bundle's `act`)."""
    return policy.act if isinstance(policy, PolicyBundle) else policy


def bundle_of(policy: Policy) -> PolicyBundle | None:
    """The bundle a policy is or carries (`.bundle`); None for any other callable."""
    if isinstance(policy, PolicyBundle):
        return policy
    carried = getattr(policy, "bundle", None)
    return carried if isinstance(carried, PolicyBundle) else None


def jit_parts(policy: Policy) -> tuple[Act | None, PolicyBundle | None]:
    """`(act, bundle)` for jitted code, exactly one of them None: `act` a jit static, `bundle`
    a traced argument. `play(act, bundle, obs)` plays them."""
    bundle = bundle_of(policy)
    return (None, bundle) if bundle is not None else (policy, None)


def play(act: Act | None, bundle: PolicyBundle | None, obs: jax.Array) -> jax.Array:
    """The actions of the policy `jit_parts` split into `(act, bundle)`."""
    return bundle.act(obs) if bundle is not None else act(obs)


def check_policy(policy: Policy, observation_size: int, action_size: int) -> None:
    """One-line ValueError unless `policy` maps (N, observation_size) float32 observations to
    (N, action_size) actions (checked by tracing, nothing runs)."""
    if not (isinstance(policy, PolicyBundle) or callable(policy)):
        raise ValueError(f"policy {policy!r}; allowed: a PolicyBundle or a callable obs (N, O) -> actions (N, A)")
    if isinstance(policy, PolicyBundle) and policy.network.observation_size != observation_size:
        raise ValueError(f"policy bundle takes {policy.network.observation_size} observations; "
                         f"this env gives {observation_size}")
    batch = 2
    try:
        actions = jax.eval_shape(act_of(policy), jax.ShapeDtypeStruct((batch, observation_size), jnp.float32))
    except Exception as error:  # the policy's own error, shortened to its first line
        raise ValueError(f"policy {_name(policy)} fails on observations of shape ({batch}, {observation_size}): "
                         f"{str(error).splitlines()[0] if str(error) else type(error).__name__}") from None
    shape = getattr(actions, "shape", None)
    if shape != (batch, action_size):
        raise ValueError(f"policy {_name(policy)} returns actions of shape {shape} for observations of shape "
                         f"({batch}, {observation_size}); allowed: ({batch}, {action_size})")


def _name(policy: Policy) -> str:
    return getattr(policy, "__name__", None) or type(policy).__name__

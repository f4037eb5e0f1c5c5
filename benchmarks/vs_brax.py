"""navjax against brax's own trainers (`brax.training.agents.sac` and `.ppo`) on the same navjax env.

    python benchmarks/vs_brax.py [--methods brax-sac navjax-sac-n1 ...] [--seeds 3] [--eval-every 2]
                                 [--episodes 200] [--json benchmarks/vs_brax.json]

Rows, each over `--seeds` seeds, one after the other on this machine, on `arena`:

- `brax-sac` beside `navjax-sac-n1` (navjax SAC with brax's 1-step targets), `navjax-sac-n5`
  (navjax SAC's defaults) and `navjax-td3-n5` (the main job's first stage);
- `brax-ppo` beside `navjax-ppo`.

The env is the same for both: brax gets `wrap_env_fn=nav_training_wrapper`, which steps and
auto-resets with navjax's `VecEnv` (each finished world draws a fresh layout; brax's own
AutoResetWrapper would return every world to its first layout forever) and passes navjax's
time-out flag as brax's `truncation`. brax gets navjax's settings wherever it has the knob:

- SAC: 256 worlds, batch 512, one gradient update per step of all worlds, learning rate 1e-3,
  discount 0.99, tau 0.005, 10 000 warm-up transitions, observation normalisation, actor
  128-128 and critics 256-256 (ReLU). The replay holds the whole run (navjax: a 2^20 ring): once
  full, brax's `UniformSamplingQueue` shifts its whole buffer on every insert, which took brax SAC
  here from about 35 k to 4.6 k env steps/s at 1.05 M steps (`--brax-sac-replay 1048576`). brax's
  own: one constant learning rate
  (navjax decays its rates), a fixed alpha learning rate of 3e-4, the usual -|A| target entropy
  (navjax: -4), 1-step targets, a state-independent std.
- PPO: 512 worlds x 32 steps per iteration, 8 minibatches, 4 epochs, learning rate, discount,
  GAE lambda, clip range, entropy cost, gradient clip, observation normalisation, policy 64-64 and
  value 128-128 (ReLU). brax's own: time-outs are dropped from the loss (navjax bootstraps them
  from V(last_obs)); softplus(std) + 0.001 with its default init (navjax: a tanh-bounded log-std
  and a x0.01 output layer); a sample estimate of the squashed distribution's entropy; observation
  statistics updated before the epochs (navjax: after); one host-driven pmap epoch at a time.

Scoring is the same for every row: the policy after a training epoch (brax) or chunk (navjax),
at least `--eval-every` training seconds after the last one scored, plays the same `--episodes`
held-out worlds (the evaluation stream, seed 0) in navjax's jitted evaluator. brax's time is its
own `training/walltime` (its training epochs, compile included; its setup and evaluation are
not); navjax's clock runs from building the learner, compile included, and stops while scoring.
brax's own evaluator is switched off (its params are captured instead). The table gives the median
and range over seeds of t90, t95 and the final success, and the ratios of brax's median t95 to
navjax's.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math

import jax
import jax.numpy as jnp

import navjax  # noqa: F401  (first: restores jax.device_put_replicated for brax)
from brax.envs.base import Env, State
from navjax.wrappers import VecEnv
from vs_sb3 import common_arguments, navjax_config, run_methods, run_navjax, score

METHODS = ("brax-sac", "navjax-sac-n1", "navjax-sac-n5", "navjax-td3-n5", "brax-ppo", "navjax-ppo")
BUDGETS = {"brax-sac": 6_144_000, "brax-ppo": 5_079_040}
"""brax's env-step budgets: navjax SAC's and navjax PPO's defaults (about 3 min and 1.5 min of brax here)."""
REPLAY = {"brax-sac": 0}
"""brax SAC's replay capacity; 0: the whole budget, so that it never fills (see the docstring)."""


def sac_replay() -> int:
    return REPLAY["brax-sac"] or BUDGETS["brax-sac"]


# -- brax ------------------------------------------------------------------------------------------


class NavTrainingWrapper(Env):
    """A NavEnv batched for brax's trainers: `reset(keys (n, 2))`, `step(state, actions (n, A))`.

    Stepping and auto-reset are navjax's `VecEnv.step` (fresh layout per finished world, the same
    reset batching as navjax's training); on top it keeps the info fields brax's trainers read:
    `truncation` (navjax's time-out flag), `steps`, `episode_done`, `episode_metrics`."""

    def __init__(self, env):
        self.env = env

    observation_size = property(lambda self: self.env.observation_size)
    action_size = property(lambda self: self.env.action_size)
    backend = property(lambda self: self.env.backend)

    def reset(self, rng: jax.Array) -> State:
        state = jax.vmap(self.env.reset)(rng)
        zero = jnp.zeros(rng.shape[:-1])
        state.info.update(steps=zero, episode_done=zero, episode_metrics={"sum_reward": zero, "length": zero},
                          nan_reset=zero)
        return state

    def step(self, state: State, action: jax.Array) -> State:
        info = dict(state.info)
        extra = {k: info.pop(k) for k in ("steps", "episode_done", "episode_metrics")}
        new = VecEnv(self.env, action.shape[0]).step(state.replace(info=info), action)
        new.info.pop("last_obs")
        new.info.pop("episode")
        keep = 1.0 - extra["episode_done"]
        metrics = extra["episode_metrics"]
        new.info.update(steps=extra["steps"] * keep + 1.0, episode_done=new.done,
                        episode_metrics={"sum_reward": metrics["sum_reward"] * keep + new.reward,
                                         "length": metrics["length"] * keep + 1.0})
        return new


def nav_training_wrapper(env, episode_length=None, action_repeat=1, randomization_fn=None):
    """`wrap_env_fn` for brax's trainers (episode length and action repeat come from the NavEnv)."""
    del episode_length, randomization_fn
    if action_repeat != 1:
        raise ValueError(f"action_repeat={action_repeat}; navjax's env steps once per action, so it must be 1")
    return NavTrainingWrapper(env)


def brax_policy(kind: str, make_policy, params, env):
    """A brax policy as a navjax `PolicyBundle` whose params are brax's (a traced argument, so
    every checkpoint of one run shares one compiled evaluation)."""
    from navjax.agents import normalizer as norm_lib
    from navjax.agents.policy import (ActionLayout, NetworkSpec, ObservationLayout, PolicyBundle,
                                      POLICY_KINDS, register_policy_kind)

    if kind not in POLICY_KINDS:
        key = jax.random.PRNGKey(0)
        register_policy_kind(kind, build=lambda spec: None,
                             act=lambda module, p, obs: make_policy(p, deterministic=True)(obs, key)[0])
    network = NetworkSpec(kind, (), env.observation_size, env.action_size)
    return PolicyBundle(params, norm_lib.init(env.observation_size), network,
                        ObservationLayout(env.observation_size), ActionLayout(env.action_size))


class CapturingEvaluator:
    """Stands in for brax's `acting.Evaluator` inside `sac.train`: keeps each epoch's policy params
    (on the host) instead of running brax's own evaluation."""

    captured: list = []

    def __init__(self, *args, **kwargs):
        pass

    def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
        CapturingEvaluator.captured.append(jax.device_get(policy_params))
        return dict(training_metrics)


@contextlib.contextmanager
def capturing_evaluator():
    from brax.training.agents.sac import train as sac_train

    original, sac_train.acting.Evaluator = sac_train.acting.Evaluator, CapturingEvaluator
    CapturingEvaluator.captured = []
    try:
        yield CapturingEvaluator.captured
    finally:
        sac_train.acting.Evaluator = original


def sac_networks(actor_hidden, critic_hidden):
    """brax's SAC networks with navjax's separate actor and critic sizes."""
    from brax.training.agents.sac import networks

    def make(observation_size, action_size, preprocess_observations_fn, **_):
        actor = networks.make_sac_networks(observation_size, action_size, preprocess_observations_fn,
                                           hidden_layer_sizes=actor_hidden)
        critic = networks.make_sac_networks(observation_size, action_size, preprocess_observations_fn,
                                            hidden_layer_sizes=critic_hidden)
        return networks.SACNetworks(policy_network=actor.policy_network, q_network=critic.q_network,
                                    parametric_action_distribution=actor.parametric_action_distribution)

    return make


def epochs(total_steps: int, steps_per_iteration: int, eval_every: float, steps_per_second: float) -> int:
    """brax's `num_evals`: enough epochs that one lasts about `eval_every` seconds at
    `steps_per_second` (brax's rates measured on this project's 2-core CPU: SAC 40 k, PPO 65 k)."""
    return max(2, min(total_steps // steps_per_iteration, round(total_steps / steps_per_second / eval_every)) + 1)


def run_brax_sac(env, seed: int, eval_every: float) -> tuple:
    """(make_policy, [((brax training seconds, env steps), policy params)] after each epoch)."""
    from brax.training.agents.sac import train as sac_train

    config = navjax_config("sac", 1)
    marks = []
    with capturing_evaluator() as captured:
        make_policy, _, _ = sac_train.train(
            environment=env, num_timesteps=BUDGETS["brax-sac"], episode_length=env.config.max_steps,
            wrap_env_fn=nav_training_wrapper, num_envs=config.num_envs, learning_rate=config.critic_lr,
            discounting=config.gamma, seed=seed, batch_size=config.batch_size,
            num_evals=epochs(BUDGETS["brax-sac"], config.num_envs, eval_every, 40_000),
            normalize_observations=config.normalize_obs, tau=config.tau, min_replay_size=config.warmup_steps,
            max_replay_size=sac_replay(), grad_updates_per_step=config.updates_per_step,
            deterministic_eval=True, network_factory=sac_networks(config.actor_hidden, config.critic_hidden),
            progress_fn=lambda step, metrics: marks.append((metrics.get("training/walltime", 0.0), int(step))))
        params = list(captured)
    return make_policy, list(zip(marks, params))


def run_brax_ppo(env, seed: int, eval_every: float) -> tuple:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo_train
    from flax import linen as nn

    config = navjax_config("ppo", 0)
    marks, params = [], []
    make_policy, _, _ = ppo_train.train(
        environment=env, num_timesteps=BUDGETS["brax-ppo"], episode_length=env.config.max_steps,
        wrap_env_fn=nav_training_wrapper, num_envs=config.num_envs, unroll_length=config.unroll_length,
        batch_size=config.num_envs // config.num_minibatches, num_minibatches=config.num_minibatches,
        num_updates_per_batch=config.update_epochs, learning_rate=config.learning_rate,
        entropy_cost=config.entropy_coef, discounting=config.gamma, gae_lambda=config.gae_lambda,
        clipping_epsilon=config.clip_epsilon, max_grad_norm=config.max_grad_norm,
        normalize_observations=config.normalize_obs, reward_scaling=config.reward_scale,
        vf_loss_coefficient=config.value_coef, normalize_advantage=config.normalize_advantage,
        network_factory=functools.partial(ppo_networks.make_ppo_networks,
                                          policy_hidden_layer_sizes=config.policy_hidden,
                                          value_hidden_layer_sizes=config.value_hidden, activation=nn.relu),
        num_evals=epochs(BUDGETS["brax-ppo"], config.num_envs * config.unroll_length, eval_every, 65_000),
        run_evals=False, num_eval_envs=8, seed=seed,
        policy_params_fn=lambda step, _, p: params.append(jax.device_get(p[:2])),
        progress_fn=lambda step, metrics: marks.append((metrics.get("training/walltime", 0.0), int(step))))
    # policy_params_fn runs once more than progress_fn: before the first epoch (step 0, not timed).
    return make_policy, list(zip([(0.0, 0), *marks], params))


def run_brax(method: str, env, episodes: int, eval_every: float, seed: int) -> list:
    make_policy, epochs_ = (run_brax_sac if method == "brax-sac" else run_brax_ppo)(env, seed, eval_every)
    curve, last = [], -1e9
    for i, ((seconds, steps), params) in enumerate(epochs_):
        if seconds - last >= eval_every or i == len(epochs_) - 1:
            last = seconds
            success = score(env, brax_policy(method, make_policy, params, env), episodes)
            curve.append((seconds, steps, success))
            print(f"  {method:<14} seed {seed} {seconds:7.1f} s {steps:>10,} steps  success {success:.3f}", flush=True)
    return curve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    common_arguments(parser, METHODS)
    parser.add_argument("--brax-sac-steps", type=int, default=BUDGETS["brax-sac"], help="brax SAC's env steps")
    parser.add_argument("--brax-ppo-steps", type=int, default=BUDGETS["brax-ppo"], help="brax PPO's env steps")
    parser.add_argument("--brax-sac-replay", type=int, default=0,
                        help="brax SAC's replay capacity (default 0: --brax-sac-steps, so it never fills)")
    args = parser.parse_args()
    for flag in ("brax_sac_steps", "brax_ppo_steps"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')}={getattr(args, flag)}; must be >= 1")
    if args.brax_sac_replay < 0:
        parser.error(f"--brax-sac-replay={args.brax_sac_replay}; must be >= 0 (0: the whole run)")
    BUDGETS.update({"brax-sac": args.brax_sac_steps, "brax-ppo": args.brax_ppo_steps})
    REPLAY.update({"brax-sac": args.brax_sac_replay})

    def run(method, env, seed):
        if method.startswith("brax"):
            return run_brax(method, env, args.episodes, args.eval_every, seed)
        return run_navjax(method, env, args.episodes, args.eval_every, args.navjax_seconds, seed)

    results = run_methods(parser, args, run, {"brax_steps": BUDGETS, "brax_replay": sac_replay()})
    for base, ours in (("brax-sac", "navjax-sac-n1"), ("brax-sac", "navjax-sac-n5"), ("brax-sac", "navjax-td3-n5"),
                       ("brax-ppo", "navjax-ppo")):
        if base in results and ours in results:
            a, b = results[ours]["summary"]["t95"]["median"], results[base]["summary"]["t95"]["median"]
            verdict = ("not comparable: navjax's median seed did not reach 95 %" if math.isinf(a) else
                       f"> {results[base]['summary']['final_seconds']['median'] / a:.1f}x sooner (brax's median "
                       "seed never reached 95 %)" if math.isinf(b) else f"{b / a:.1f}x sooner")
            print(f"{ours} against {base}: {verdict}")


if __name__ == "__main__":
    main()

"""navjax PPO and brax's PPO (`brax.training.agents.ppo.train`) side by side on the same navjax env.

    python benchmarks/vs_brax_ppo.py                       # arena, 512 envs, PPOConfig().total_steps
    python benchmarks/vs_brax_ppo.py --total-steps 2000000 --json /tmp/vs_brax.json

Both learners get the same scenario, number of worlds, env-step budget, rollout shape (512 worlds x
32 steps per iteration, 8 minibatches, 4 epochs), learning rate, discount, GAE lambda, clip range,
entropy cost, gradient clip, observation normalisation and network sizes (policy 64-64, value
128-128, ReLU). Each is timed from the call that builds it to its last update, JIT compilation
included (`wall_s`); `steps_per_s` is env steps over that, `steady_steps_per_s` leaves out the first
chunk (brax: the first epoch), which holds the compilation. Each final policy is then evaluated,
deterministically, by navjax's `evaluate_policy` on the same held-out worlds.

The env is the same for both: brax gets `wrap_env_fn=nav_training_wrapper`, which auto-resets the
way navjax's VecEnv does (each finished world draws a fresh layout; brax's own AutoResetWrapper
would return every world to its first layout forever) and passes navjax's time-out flag as
brax's `truncation`. What still differs is each library's own algorithm:
- time-outs: navjax bootstraps them from V(last_obs); brax (default `bootstrap_on_timeout=False`)
  drops truncated steps from the loss;
- the policy: navjax bounds log-std by a tanh and starts the output layer small (x0.01); brax
  uses softplus(std) + 0.001 and its default init; brax's entropy term is a sample estimate of the
  squashed distribution's entropy, navjax's the pre-squash Gaussian's;
- brax updates its observation statistics before the epochs, navjax after them;
- brax drives each epoch from the host with pmap, navjax one jit'd `lax.scan` chunk of 10 iterations.

Writes a table to stdout and the numbers to `--json`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import tyro

import navjax  # noqa: F401  (first: restores jax.device_put_replicated for brax)
from brax.envs.base import Env, State
from flax import linen as nn
from navjax.agents import ppo
from navjax.training.program import Program
from navjax.evaluate import evaluate_policy
from navjax.wrappers import VecEnv


@dataclasses.dataclass
class Args:
    scenario: str = "arena"
    num_envs: int = 512
    total_steps: int = 0
    """Env steps for each learner; 0 means navjax's PPOConfig().total_steps."""
    eval_episodes: int = 1000
    seed: int = 0
    json: str = "benchmarks/vs_brax_ppo.json"
    """Where to write the results ('' skips the file)."""
    skip_brax: bool = False
    skip_navjax: bool = False


class NavTrainingWrapper(Env):
    """A NavEnv batched for brax's trainer: `reset(keys (n, 2))`, `step(state, actions (n, A))`.

    Stepping and auto-reset are navjax's `VecEnv.step` (fresh layout per finished world, same
    reset batching as navjax's training); on top it keeps the info fields brax's trainer reads:
    `truncation` (navjax's time-out flag), `steps`, `episode_done`, `episode_metrics`.
    """

    def __init__(self, env):
        self.env = env

    observation_size = property(lambda self: self.env.observation_size)
    action_size = property(lambda self: self.env.action_size)
    backend = property(lambda self: self.env.backend)

    def reset(self, rng: jax.Array) -> State:
        state = jax.vmap(self.env.reset)(rng)
        zero = jnp.zeros(rng.shape[:-1])
        state.info.update(steps=zero, episode_done=zero, episode_metrics={"sum_reward": zero, "length": zero})
        return state

    def step(self, state: State, action: jax.Array) -> State:
        vec = VecEnv(self.env, action.shape[0])
        info = dict(state.info)
        extra = {k: info.pop(k) for k in ("steps", "episode_done", "episode_metrics")}
        new = vec.step(state.replace(info=info), action)
        new.info.pop("last_obs")
        new.info.pop("episode")
        keep = 1.0 - extra["episode_done"]
        metrics = extra["episode_metrics"]
        new.info.update(
            steps=extra["steps"] * keep + 1.0, episode_done=new.done,
            episode_metrics={"sum_reward": metrics["sum_reward"] * keep + new.reward,
                             "length": metrics["length"] * keep + 1.0})
        return new


def nav_training_wrapper(env, episode_length=None, action_repeat=1, randomization_fn=None):
    """`wrap_env_fn` for brax's ppo.train (episode length and action repeat come from the NavEnv)."""
    del episode_length, randomization_fn
    if action_repeat != 1:
        raise ValueError("action_repeat must be 1")
    return NavTrainingWrapper(env)


def run_navjax(env, config: ppo.PPOConfig, seed: int) -> tuple[dict, callable]:
    start = time.time()
    agent = ppo.make_agent(env, config)
    program = Program(agent)
    state = program.init(seed)
    marks = []
    for _ in range(agent.total_chunks):
        state, metrics = program.train_chunk(state)
        jax.block_until_ready(metrics)
        marks.append(time.time())
    wall = time.time() - start
    steps = agent.total_chunks * agent.steps_per_chunk
    steady = (steps - agent.steps_per_chunk) / (marks[-1] - marks[0]) if len(marks) > 1 else float("nan")
    bundle = program.policies(state)[0]
    return {"env_steps": steps, "wall_s": wall, "steps_per_s": steps / wall, "steady_steps_per_s": steady}, \
        bundle


def run_brax(env, config: ppo.PPOConfig, seed: int, total_steps: int) -> tuple[dict, callable]:
    from brax.training.agents.ppo import networks as brax_networks
    from brax.training.agents.ppo import train as brax_ppo

    # brax splits training into num_evals - 1 host-driven epochs: one per navjax chunk (10 iterations),
    # which also makes its step count equal navjax's (total_steps is a whole number of chunks).
    num_evals = math.ceil(total_steps / (config.chunk_iterations * config.steps_per_iteration)) + 1
    marks = []
    start = time.time()
    make_policy, params, _ = brax_ppo.train(
        environment=env, num_timesteps=total_steps, episode_length=env.config.max_steps,
        wrap_env_fn=nav_training_wrapper,
        num_envs=config.num_envs, unroll_length=config.unroll_length,
        batch_size=config.num_envs // config.num_minibatches, num_minibatches=config.num_minibatches,
        num_updates_per_batch=config.update_epochs, learning_rate=config.learning_rate,
        entropy_cost=config.entropy_coef, discounting=config.gamma, gae_lambda=config.gae_lambda,
        clipping_epsilon=config.clip_epsilon, max_grad_norm=config.max_grad_norm,
        normalize_observations=config.normalize_obs, reward_scaling=config.reward_scale,
        vf_loss_coefficient=config.value_coef, normalize_advantage=config.normalize_advantage,
        network_factory=functools.partial(brax_networks.make_ppo_networks,
                                          policy_hidden_layer_sizes=config.policy_hidden,
                                          value_hidden_layer_sizes=config.value_hidden, activation=nn.relu),
        num_evals=num_evals, run_evals=False, num_eval_envs=8, seed=seed,
        progress_fn=lambda step, metrics: marks.append((step, time.time())),
    )
    wall = time.time() - start
    steps = marks[-1][0]
    steady = (steps - marks[0][0]) / (marks[-1][1] - marks[0][1]) if len(marks) > 1 else float("nan")
    policy = make_policy(params, deterministic=True)
    key = jax.random.PRNGKey(0)
    return {"env_steps": int(steps), "wall_s": wall, "steps_per_s": steps / wall, "steady_steps_per_s": steady}, \
        lambda obs: policy(obs, key)[0]


def main(args: Args) -> dict:
    env = navjax.make_env(args.scenario)
    config = dataclasses.replace(ppo.PPOConfig(), num_envs=args.num_envs)
    chunk = config.chunk_iterations * config.steps_per_iteration
    # Whole chunks for both, so that navjax and brax run exactly the same number of env steps.
    total = -(-(args.total_steps or config.total_steps) // chunk) * chunk
    config = dataclasses.replace(config, total_steps=total)
    results = {"scenario": args.scenario, "num_envs": args.num_envs, "total_steps": config.total_steps,
               "seed": args.seed, "eval_episodes": args.eval_episodes, "devices": str(jax.devices()),
               "ppo_config": dataclasses.asdict(config)}
    runs = [("navjax", lambda: run_navjax(env, config, args.seed))] if not args.skip_navjax else []
    if not args.skip_brax:
        runs.append(("brax", lambda: run_brax(env, config, args.seed, config.total_steps)))
    for name, run in runs:
        print(f"training {name} PPO ...", flush=True)
        timing, act = run()
        summary = evaluate_policy(env, act, args.eval_episodes, args.seed)
        results[name] = {**{k: round(v, 1) if isinstance(v, float) else v for k, v in timing.items()},
                         "success_rate": summary["success_rate"], "success_ci95": summary["success_ci95"],
                         "collision_rate": summary["collision_rate"], "timeout_rate": summary["timeout_rate"],
                         "mean_return": summary["mean_return"], "path_length_success": summary["path_length_success"],
                         "travel_time_success": summary["travel_time_success"]}
        print(f"  {name}: {results[name]}", flush=True)
    print(table(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return results


def table(results: dict) -> str:
    lines = [f"PPO on `{results['scenario']}`, {results['num_envs']} envs, {results['total_steps']:,} env steps "
             f"(held-out success over {results['eval_episodes']} episodes)", "",
             "| learner | env steps | wall time (s, incl. compile) | env steps/s | steady env steps/s "
             "| held-out success (95% CI) |", "|---|---|---|---|---|---|"]
    for name in ("navjax", "brax"):
        if name in results:
            r = results[name]
            low, high = r["success_ci95"]
            lines.append(f"| {name} PPO | {r['env_steps']:,} | {r['wall_s']:.0f} | {r['steps_per_s']:,.0f} | "
                         f"{r['steady_steps_per_s']:,.0f} | {r['success_rate']:.3f} ({low:.3f}-{high:.3f}) |")
    return "\n".join(lines)


if __name__ == "__main__":
    main(tyro.cli(Args))
    sys.exit(0)

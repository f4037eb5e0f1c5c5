"""navjax's learners against Stable-Baselines3 on the same task: held-out success against wall time.

Every method trains on `arena` (the main job's scenario), one after the other on this machine:

- navjax TD3 (the main job: `python train/td3.py --num-envs 512` defaults), SAC and PPO (defaults);
- SB3 TD3 and SAC (PyTorch, one env, one update per env step), each with SB3's defaults and with
  the network sizes navjax's config uses, on a Gymnasium view of one navjax world (`NavGym`: the
  same reward, observation, worlds and episode rules; each `step` is one jitted navjax step).

Each method's current deterministic policy is scored on the same 200 held-out worlds
(`navjax.evaluate`, the evaluation key stream) every `--eval-every` seconds of training; the clock
stops while it is scored, so the curves are success against training time (compile and SB3's
Python overhead included, evaluation excluded). The table gives the training time at which
held-out success first reached 90 % and 95 %, the final success and the speed-up of navjax's
main job over SB3 TD3 on time-to-95 %.

    python benchmarks/vs_sb3.py [--methods navjax-td3 sb3-td3 ...] [--sb3-seconds 900]
                                [--eval-every 5] [--episodes 200] [--json benchmarks/vs_sb3.json]

Needs the `bench` extra (`pip install -e ".[bench]"`: stable-baselines3, gymnasium, torch).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from typing import Any, Callable

import numpy as np

METHODS = ("navjax-td3", "navjax-sac", "navjax-ppo", "sb3-td3", "sb3-td3-navjax-net", "sb3-sac", "sb3-sac-navjax-net")


class Clock:
    """Training time: wall time with the evaluation pauses taken out."""

    def __init__(self):
        self.start, self.paused = time.perf_counter(), 0.0

    def now(self) -> float:
        return time.perf_counter() - self.start - self.paused

    def pause(self, fn: Callable[[], Any]) -> Any:
        tick = time.perf_counter()
        try:
            return fn()
        finally:
            self.paused += time.perf_counter() - tick


# -- navjax ----------------------------------------------------------------------------------------


def run_navjax(name: str, env, episodes: int, eval_every: float, seed: int) -> list[tuple[float, int, float]]:
    """(training seconds, env steps, held-out success) after each chunk of a default run."""
    from navjax.agents import ppo, sac, td3
    from navjax.evaluate import evaluate
    from navjax.training.program import Program

    module = {"navjax-td3": td3, "navjax-sac": sac, "navjax-ppo": ppo}[name]
    config = {"navjax-td3": td3.TD3Config, "navjax-sac": sac.SACConfig, "navjax-ppo": ppo.PPOConfig}[name]()
    # Shorter chunks than the CLI's only make the curve finer: every iteration computes the same.
    iterations = max(1, round(config.chunk_iterations / 4)) if name != "navjax-ppo" else config.chunk_iterations
    config = dataclasses.replace(config, chunk_iterations=iterations)
    clock = Clock()
    agent = module.make_agent(env, config)
    program = Program(agent)
    state = program.init(seed)
    curve, last = [], -1e9
    for chunk in range(1, agent.total_chunks + 1):
        state, metrics = program.train_chunk(state)
        metrics["episodes"].block_until_ready()
        if clock.now() - last >= eval_every or chunk == agent.total_chunks:
            last = clock.now()
            bundle = program.policies(state)[0]
            success = clock.pause(lambda: evaluate(env, bundle, episodes, seed, spl=False, timing=False,
                                                   record=False).summary["success_rate"])
            curve.append((last, chunk * agent.steps_per_chunk, success))
            print(f"  {name:<20} {last:7.1f} s {chunk * agent.steps_per_chunk:>10,} steps  success {success:.3f}",
                  flush=True)
    return curve


# -- Stable-Baselines3 -----------------------------------------------------------------------------


def make_gym_env(env, seed: int):
    """One navjax world as a Gymnasium env; every episode draws a fresh training world."""
    import gymnasium
    import jax

    class NavGym(gymnasium.Env):
        metadata = {"render_modes": []}

        def __init__(self):
            self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (env.observation_size,), np.float32)
            self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (env.action_size,), np.float32)
            self._reset, self._step = jax.jit(env.reset), jax.jit(env.step)
            self._key = jax.random.PRNGKey(seed)
            self.state = None

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self._key, sub = jax.random.split(self._key)
            self.state = self._reset(sub)
            return np.asarray(self.state.obs), {}

        def step(self, action):
            self.state = self._step(self.state, np.asarray(action, np.float32))
            done, truncated = float(self.state.done), float(self.state.info["truncation"])
            info = {"success": int(self.state.info["outcome"]) == 1}
            return (np.asarray(self.state.obs), float(self.state.reward), bool(done and not truncated),
                    bool(truncated), info)

    return NavGym()


class SB3Controller:
    """An SB3 model's deterministic policy as a host controller for `navjax.evaluate` (batched predict)."""

    name = "sb3"

    def __init__(self, model):
        self.model = model

    def reset(self, worlds) -> None:
        pass

    def act(self, xy, yaw, obs, active) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]


def run_sb3(name: str, env, episodes: int, eval_every: float, seconds: float, seed: int) -> list:
    import torch
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from navjax.agents import sac, td3
    from navjax.evaluate import evaluate

    torch.set_num_threads(2)
    gym_env = make_gym_env(env, seed)
    navjax_net = name.endswith("navjax-net")
    if name.startswith("sb3-td3"):
        config = td3.TD3Config()
        kwargs = dict(policy_kwargs={"net_arch": {"pi": list(config.actor_hidden), "qf": list(config.critic_hidden)}}
                      ) if navjax_net else {}
        # SB3's TD3 explores with no noise by default; Gaussian 0.1 is the setting its docs use.
        noise = NormalActionNoise(np.zeros(env.action_size), 0.1 * np.ones(env.action_size))
        model = TD3("MlpPolicy", gym_env, action_noise=noise, seed=seed, device="cpu", **kwargs)
    else:
        config = sac.SACConfig()
        kwargs = dict(policy_kwargs={"net_arch": {"pi": list(config.actor_hidden), "qf": list(config.critic_hidden)}}
                      ) if navjax_net else {}
        model = SAC("MlpPolicy", gym_env, seed=seed, device="cpu", **kwargs)

    clock = Clock()
    curve = []

    class Scorer(BaseCallback):
        last = -1e9

        def _on_step(self) -> bool:
            if clock.now() - self.last >= eval_every:
                self.last = clock.now()
                success = clock.pause(lambda: evaluate(env, SB3Controller(self.model), episodes, seed, spl=False,
                                                       timing=False, record=False).summary["success_rate"])
                curve.append((self.last, self.num_timesteps, success))
                print(f"  {name:<20} {self.last:7.1f} s {self.num_timesteps:>10,} steps  success {success:.3f}",
                      flush=True)
            return clock.now() < seconds

    model.learn(total_timesteps=10**9, callback=Scorer())
    return curve


# -- the table -------------------------------------------------------------------------------------


def first_time(curve, level: float) -> float | None:
    return next((t for t, _, s in curve if s >= level), None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--sb3-seconds", type=float, default=900.0, help="training time budget of each SB3 run")
    parser.add_argument("--eval-every", type=float, default=5.0, help="training seconds between held-out scores")
    parser.add_argument("--episodes", type=int, default=200, help="held-out worlds per score")
    parser.add_argument("--scenario", default="arena")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default="")
    args = parser.parse_args()

    import navjax

    env = navjax.make_env(args.scenario)
    results = {}
    for name in args.methods:
        print(f"{name}:", flush=True)
        if name.startswith("navjax"):
            curve = run_navjax(name, env, args.episodes, args.eval_every, args.seed)
        else:
            curve = run_sb3(name, env, args.episodes, args.eval_every, args.sb3_seconds, args.seed)
        results[name] = {"curve": curve, "t90": first_time(curve, 0.90), "t95": first_time(curve, 0.95),
                         "final_success": curve[-1][2], "final_seconds": curve[-1][0], "final_steps": curve[-1][1]}
        if args.json:  # after every method, so an interrupted run keeps what it measured
            with open(args.json, "w") as f:
                json.dump({"scenario": args.scenario, "episodes": args.episodes, "eval_every": args.eval_every,
                           "sb3_seconds": args.sb3_seconds, "results": results}, f, indent=2)

    fmt = lambda t: f"{t:8.1f}" if t is not None else "       -"  # noqa: E731
    print(f"\n{'method':<22}{'t90 (s)':>9}{'t95 (s)':>9}{'final':>8}{'at (s)':>9}{'env steps':>12}")
    for name, r in results.items():
        print(f"{name:<22}{fmt(r['t90'])}{fmt(r['t95'])}{r['final_success']:>8.3f}{r['final_seconds']:>9.1f}"
              f"{r['final_steps']:>12,}")
    print()
    for algo in ("td3", "sac"):
        base, ours = results.get(f"sb3-{algo}", {}).get("t95"), results.get(f"navjax-{algo}", {}).get("t95")
        if base and ours:
            print(f"navjax {algo.upper()} reaches 95 % held-out {base / ours:.1f}x sooner than SB3 {algo.upper()}")


if __name__ == "__main__":
    main()

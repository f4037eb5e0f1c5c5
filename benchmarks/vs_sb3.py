"""navjax's TD3 and SAC against Stable-Baselines3's, like for like: held-out success against wall time.

    python benchmarks/vs_sb3.py [--methods navjax-td3-n5 sb3-td3-n5 ...] [--seeds 3]
                                [--navjax-seconds 90] [--sb3-seconds 200] [--eval-every 2]
                                [--episodes 200] [--json benchmarks/vs_sb3.json]

Rows: {navjax, sb3} x {td3, sac} x {1-step, 5-step returns} (`-n1`, `-n5`), each over `--seeds`
seeds, one after the other on this machine, all on `arena` (the main job's scenario).
`navjax-td3-n5` is the main job's first stage exactly (`python train/td3.py --num-envs 512`).

- navjax: the learner's defaults (512 worlds for TD3, 256 for SAC, one update per step of all
  worlds) with `n_step` set, until `--navjax-seconds` of training or the learner's step budget
  (TD3: twice its default, so the time decides); chunks of a quarter of the CLI's length, so the
  curve is finer (every iteration computes the same). Every seed compiles its programs (jit's
  caches are cleared between seeds), as a run of its own would.
- SB3 2.9 (PyTorch, CPU, 2 threads; one env, one update per env step) on a Gymnasium view of one
  navjax world (`NavGym`: the same reward, observation, worlds and episode rules; each `step` is
  one jitted navjax step), with `n_steps` set, navjax's network sizes, and SAC's initial
  temperature (0.1) and target entropy (-4), navjax's choices for this task. The rest is SB3's
  own, as it does best here: learning rate (TD3 1e-3 as navjax's; SAC 3e-4 against navjax's
  1e-3, decayed), batch 256 (navjax SAC: 512, for 256 worlds), 100 warm-up steps, tau 0.005 and
  gamma 0.99 (as navjax's), TD3's target noise and policy delay (as navjax's), TD3's Gaussian
  exploration 0.1 (the value SB3's docs use; navjax: 0.2) and raw observations (navjax
  normalises them). `--sb3-navjax-settings` gives SB3 navjax's exploration 0.2 and observation
  normalisation too (`VecNormalize`, the same formula, clip and epsilon as navjax's normaliser):
  on TD3 that made SB3 slower (docs/results.md). What differs by design is the parallelism: 512 /
  256 worlds and one update per step of all of them, against one env and one update per env step.

Every `--eval-every` seconds of training, each method's current deterministic policy is scored on
the same `--episodes` held-out worlds (the evaluation stream, seed 0) by the same jitted evaluator:
SB3's actor is copied into a navjax `PolicyBundle` (its Linear layers and `VecNormalize` statistics;
checked against `model.predict`). The clock stops while scoring, so the curves are success
against training time (compile and SB3's Python overhead included). The table gives, over seeds,
the median and range of the training time at which held-out success first reached 90 % and 95 %
and of the final success; the headline ratios divide SB3's median t95 by navjax's at the same
n-step. A seed that never reached a level counts as later than its budget.

Needs the `bench` extra (`pip install -e ".[bench]"`: stable-baselines3, gymnasium, torch).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from typing import Any, Callable

import numpy as np

METHODS = tuple(f"{side}-{algo}-n{n}" for algo in ("td3", "sac") for side in ("navjax", "sb3") for n in (1, 5))
MAIN_JOB = "navjax-td3-n5"
EVAL_SEED = 0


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


def parse(method: str) -> tuple[str, str, int]:
    """`navjax-td3-n5` -> ("navjax", "td3", 5); no `-nN` (PPO) -> n-step 0."""
    side, algo, *n = method.split("-")
    return side, algo, int(n[0][1:]) if n else 0


def navjax_config(algo: str, n_step: int):
    """The learner's defaults, with `n_step` for the off-policy ones."""
    from navjax.agents import ppo, sac, td3

    if algo == "ppo":
        return ppo.PPOConfig()
    config = td3.TD3Config() if algo == "td3" else sac.SACConfig()
    return dataclasses.replace(config, n_step=n_step)


def score(env, bundle, episodes: int) -> float:
    from navjax.evaluate import evaluate

    return evaluate(env, bundle, episodes, EVAL_SEED, spl=False, timing=False, record=False).summary["success_rate"]


# -- navjax ----------------------------------------------------------------------------------------


def run_navjax(method: str, env, episodes: int, eval_every: float, seconds: float, seed: int) -> list:
    """(training seconds, env steps, held-out success) after chunks, until `seconds` or the run's end."""
    import jax

    from navjax.agents import ppo, sac, td3
    from navjax.training.program import Program

    _, algo, n_step = parse(method)
    config = navjax_config(algo, n_step)
    if algo != "ppo":  # PPO's chunks (10 iterations) are short already
        config = dataclasses.replace(config, chunk_iterations=max(1, round(config.chunk_iterations / 4)))
    if algo == "td3":
        # Twice TD3's default steps, so that the time budget ends the run; nothing in TD3 depends on
        # its step budget, so the first 4.1 M steps are the main job's first stage exactly.
        config = dataclasses.replace(config, total_steps=2 * config.total_steps)
    jax.clear_caches()  # every seed compiles, as a run of its own would
    clock = Clock()
    agent = {"td3": td3, "sac": sac, "ppo": ppo}[algo].make_agent(env, config)
    program = Program(agent)
    state = program.init(seed)
    curve, last = [], -1e9
    for chunk in range(1, agent.total_chunks + 1):
        state, metrics = program.train_chunk(state)
        metrics["episodes"].block_until_ready()
        end = clock.now() >= seconds or chunk == agent.total_chunks
        if clock.now() - last >= eval_every or end:
            last = clock.now()
            success = clock.pause(lambda: score(env, program.policies(state)[0], episodes))
            curve.append((last, chunk * agent.steps_per_chunk, success))
            print(f"  {method:<14} seed {seed} {last:7.1f} s {chunk * agent.steps_per_chunk:>10,} steps  "
                  f"success {success:.3f}", flush=True)
        if end:
            break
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
            return (np.asarray(self.state.obs), float(self.state.reward), bool(done and not truncated),
                    bool(truncated), {})

    return NavGym()


def sb3_bundle(model, vec_normalize, algo: str):
    """SB3's deterministic actor as a navjax `PolicyBundle`: tanh(MLP(normalised obs)), the same
    function `model.predict(..., deterministic=True)` computes (TD3: `actor.mu`; SAC: `tanh` of
    `actor.mu(actor.latent_pi(.))`)."""
    import jax.numpy as jnp
    import torch

    from navjax.agents import normalizer as norm_lib
    from navjax.agents.policy import ActionLayout, NetworkSpec, ObservationLayout, PolicyBundle

    layers = list(model.actor.mu) if algo == "td3" else [*model.actor.latent_pi, model.actor.mu]
    linears = [m for m in layers if isinstance(m, torch.nn.Linear)]
    params = {"params": {"MLP_0": {f"Dense_{i}": {"kernel": jnp.asarray(m.weight.detach().numpy().T),
                                                    "bias": jnp.asarray(m.bias.detach().numpy())}
                                   for i, m in enumerate(linears)}}}
    obs_size, action_size = linears[0].in_features, linears[-1].out_features
    rms = getattr(vec_normalize, "obs_rms", None)  # None: SB3 trained on raw observations
    normalizer = norm_lib.init(obs_size) if rms is None else norm_lib.Normalizer(
        mean=jnp.asarray(rms.mean, jnp.float32), var=jnp.asarray(rms.var, jnp.float32),
        count=jnp.asarray(rms.count, jnp.float32))
    network = NetworkSpec("deterministic_tanh_mlp", tuple(m.out_features for m in linears[:-1]), obs_size,
                          action_size, normalize_obs=rms is not None)
    return PolicyBundle(params, normalizer, network, ObservationLayout(obs_size), ActionLayout(action_size))


def check_bundle(bundle, model, vec_normalize, env) -> None:
    """The copied actor acts as SB3's own `predict` does, on observations of fresh worlds."""
    import jax

    obs = np.asarray(jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(1), 64)).obs)
    ours = np.asarray(bundle.act(obs))
    theirs = model.predict(vec_normalize.normalize_obs(obs) if hasattr(vec_normalize, "obs_rms") else obs,
                           deterministic=True)[0]
    if not np.allclose(ours, theirs, atol=1e-4):
        raise AssertionError(f"SB3 actor copy differs from model.predict by {np.abs(ours - theirs).max():.2e}")


def run_sb3(method: str, env, episodes: int, eval_every: float, seconds: float, seed: int,
            navjax_settings: bool = False) -> list:
    import torch
    from stable_baselines3 import SAC, TD3
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(2)
    _, algo, n_step = parse(method)
    config = navjax_config(algo, n_step)
    vec = DummyVecEnv([lambda: make_gym_env(env, seed)])
    if navjax_settings:
        vec = VecNormalize(vec, norm_obs=True, norm_reward=False, clip_obs=10.0, epsilon=1e-8, gamma=config.gamma)
    common = dict(policy_kwargs={"net_arch": {"pi": list(config.actor_hidden), "qf": list(config.critic_hidden)}},
                  gamma=config.gamma, tau=config.tau, n_steps=n_step, seed=seed, device="cpu")
    if algo == "td3":
        scale = config.exploration_noise if navjax_settings else 0.1
        noise = NormalActionNoise(np.zeros(env.action_size), scale * np.ones(env.action_size))
        model = TD3("MlpPolicy", vec, action_noise=noise, policy_delay=config.policy_delay,
                    target_policy_noise=config.target_noise, target_noise_clip=config.target_noise_clip, **common)
    else:
        model = SAC("MlpPolicy", vec, ent_coef=f"auto_{config.init_alpha}", target_entropy=config.target_entropy,
                    **common)

    clock = Clock()
    curve = []

    class Scorer(BaseCallback):
        last, checked = -1e9, False

        def _on_step(self) -> bool:
            end = clock.now() >= seconds
            if clock.now() - self.last >= eval_every or end:
                self.last = clock.now()

                def held_out() -> float:
                    bundle = sb3_bundle(self.model, vec, algo)
                    if not self.checked:
                        check_bundle(bundle, self.model, vec, env)
                        self.checked = True
                    return score(env, bundle, episodes)

                success = clock.pause(held_out)
                curve.append((self.last, self.num_timesteps, success))
                print(f"  {method:<14} seed {seed} {self.last:7.1f} s {self.num_timesteps:>10,} steps  "
                      f"success {success:.3f}", flush=True)
            return not end

    model.learn(total_timesteps=10**9, callback=Scorer())
    return curve


# -- the table -------------------------------------------------------------------------------------


def first_time(curve, level: float) -> float:
    """Training seconds at which success first reached `level`; inf if it never did."""
    return next((t for t, _, s in curve if s >= level), math.inf)


def spread(values: list[float]) -> dict:
    return {"median": float(np.median(values)), "min": float(min(values)), "max": float(max(values))}


def finite(value: Any) -> Any:
    """`value` with every infinite float (a level never reached) as None, for JSON."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(v) for v in value]
    return None if isinstance(value, float) and math.isinf(value) else value


def cell(stats: dict, digits: int = 1) -> str:
    fmt = lambda v: "-" if math.isinf(v) else f"{v:.{digits}f}"  # noqa: E731
    return f"{fmt(stats['median'])} [{fmt(stats['min'])}, {fmt(stats['max'])}]"


def summarize(runs: list[dict]) -> dict:
    return {"t90": spread([first_time(r["curve"], 0.90) for r in runs]),
            "t95": spread([first_time(r["curve"], 0.95) for r in runs]),
            "final_success": spread([r["curve"][-1][2] for r in runs]),
            "final_seconds": spread([r["curve"][-1][0] for r in runs]),
            "final_steps": spread([r["curve"][-1][1] for r in runs])}


def ratio_line(results: dict, algo: str, n: int) -> str | None:
    ours, base = results.get(f"navjax-{algo}-n{n}"), results.get(f"sb3-{algo}-n{n}")
    if not ours or not base:
        return None
    a, b = ours["summary"]["t95"]["median"], base["summary"]["t95"]["median"]
    if math.isinf(a):
        return f"{algo.upper()} {n}-step: navjax's median seed did not reach 95 %"
    if math.isinf(b):
        budget = base["summary"]["final_seconds"]["median"]
        return (f"{algo.upper()} {n}-step: navjax reaches 95 % held-out > {budget / a:.1f}x sooner "
                "(SB3's median seed never did)")
    return (f"{algo.upper()} {n}-step: navjax reaches 95 % held-out {b / a:.1f}x sooner than SB3 "
            f"(median t95 {a:.1f} s vs {b:.1f} s)")


def common_arguments(parser: argparse.ArgumentParser, methods: tuple[str, ...]) -> None:
    """The flags every peer comparison takes (`vs_sb3.py`, `vs_brax.py`)."""
    parser.add_argument("--methods", nargs="+", default=list(methods), choices=methods)
    parser.add_argument("--seeds", type=int, default=3, help="training seeds per method (0, 1, ...)")
    parser.add_argument("--navjax-seconds", type=float, default=90.0, help="training time budget of each navjax run")
    parser.add_argument("--eval-every", type=float, default=2.0, help="training seconds between held-out scores")
    parser.add_argument("--episodes", type=int, default=200, help="held-out worlds per score")
    parser.add_argument("--scenario", default="arena")
    parser.add_argument("--json", default="")


def run_methods(parser: argparse.ArgumentParser, args, run: Callable, meta: dict) -> dict:
    """Every method over every seed, `run(method, env, seed) -> curve`, one after the other; the
    JSON (`meta` plus the curves and their summaries) is rewritten after every run, so an
    interrupted benchmark keeps what it measured. Then the table."""
    import navjax

    for name in ("seeds", "episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name}={getattr(args, name)}; must be >= 1")
    env = navjax.make_env(args.scenario)
    results: dict[str, dict] = {}
    for method in args.methods:
        runs = []
        for seed in range(args.seeds):
            print(f"{method}, seed {seed}:", flush=True)
            runs.append({"seed": seed, "curve": run(method, env, seed)})
            results[method] = {"runs": runs, "summary": summarize(runs)}
            if args.json:
                with open(args.json, "w") as f:
                    json.dump({"scenario": args.scenario, "episodes": args.episodes, "eval_seed": EVAL_SEED,
                               "eval_every": args.eval_every, "navjax_seconds": args.navjax_seconds, **meta,
                               "date": time.strftime("%Y-%m-%d"), "results": finite(results)}, f, indent=1)

    print(f"\nmedian [min, max] over {args.seeds} seed(s); '-': not reached within the budget")
    print(f"{'method':<22}{'t90 (s)':>22}{'t95 (s)':>22}{'final success':>26}{'env steps':>12}")
    for method, r in results.items():
        s = r["summary"]
        label = method + (" (main job)" if method == MAIN_JOB else "")
        print(f"{label:<22}{cell(s['t90']):>22}{cell(s['t95']):>22}{cell(s['final_success'], 3):>26}"
              f"{int(s['final_steps']['median']):>12,}")
    print()
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    common_arguments(parser, METHODS)
    parser.add_argument("--sb3-seconds", type=float, default=200.0, help="training time budget of each SB3 run")
    parser.add_argument("--sb3-navjax-settings", action="store_true",
                        help="SB3 with navjax's exploration noise and observation normalisation")
    args = parser.parse_args()

    def run(method, env, seed):
        if method.startswith("navjax"):
            return run_navjax(method, env, args.episodes, args.eval_every, args.navjax_seconds, seed)
        return run_sb3(method, env, args.episodes, args.eval_every, args.sb3_seconds, seed, args.sb3_navjax_settings)

    results = run_methods(parser, args, run, {"sb3_seconds": args.sb3_seconds,
                                              "sb3_navjax_settings": args.sb3_navjax_settings})
    for algo in ("td3", "sac"):
        for n in (1, 5):
            line = ratio_line(results, algo, n)
            if line:
                print(line)


if __name__ == "__main__":
    main()

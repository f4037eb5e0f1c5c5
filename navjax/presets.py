"""Named paper settings for the train scripts: `python train/sac.py --preset paper003-sac-r1-env1`.

A preset is a partial run in `config.json`'s layout (`env`, `learner`, `run`: see `navjax.spec`)
holding a paper's own state, reward, world, limits and hyperparameters; the flags given beside
it win, as with `--config`. Each preset also says, in `chosen`, every place where its paper is
silent and navjax picked a value (`docs/results.md` quotes paper 003's beside its rows).

Paper 003 (SAC against DDPG): both learners get the paper's one set of hyperparameters (batch 256,
learning rate 1e-3, discount 0.99, target update 0.001, replay 2e5, three layers of 512), its 14
inputs (10 rays over 180 degrees, previous v and omega, goal distance and angle), its rewards R1
and R2 and its 10 cm goal threshold, in env1 (the larger, empty arena) and env2 (cylinders).
The env2 presets are the transfer's second stage: give them `--init-from` an env1 run.

Paper 001 (DQN, DDPG and TD3 among pedestrians): reward A, the 44 inputs (40 rays over a full turn,
goal distance and angle, previous v and omega), the 50 s timeout and 0.22 m/s, 2 rad/s limits; Table
1's networks (hidden size 512), AdamW, smooth-L1 critic loss, a 10^6 replay with priorities, batch
1024 and learning rate / tau 3e-4 for DDPG and TD3, batch 128 and 3e-3 for DQN with its four
actions (backward enabled) and epsilon from 1 to 0.05; in one fixed room (`paper001_room`) whose
pedestrians walk into the robot.

Paper 000 (DDPG against A*, RRT* and DQN in a narrow maze): the paper's state (the 40 x 40 occupancy
grid of the last scans, the goal as distance, sin and cos of its bearing, the last two commands),
its reward `ddpg_000`, its DDPG (two fully connected layers of 256 and 128 on the flattened state,
batch 64, a 10^5 replay, learning rates 1e-4 / 1e-3, tau 0.005, Ornstein-Uhlenbeck noise theta 0.15
sigma 0.2) and its budget (500 episodes of at most 1000 steps: 500 000 env steps), in one fixed maze
with 0.6 m doors (`maze000`, Env2) or the same maze with three movers (`maze000_dynamic`, Env3).
TD3, SAC, PPO and DQN get the same state, reward, networks, batch, replay and budget.

Paper 004 (DDPG with the progress reward): its speed limits (0.7 m/s, 1.5 rad/s) and learning rate
1e-4, among static (`cylinders`) or moving (`dynamic`) obstacles.
"""

from __future__ import annotations

import dataclasses

from navjax.config import RobotConfig


@dataclasses.dataclass(frozen=True)
class Preset:
    algorithm: str
    paper: str
    settings: dict
    """A partial config.json: {"env": {...}, "learner": {...}, "run": {...}}."""
    chosen: str
    """Where the paper is silent: what navjax chose."""


_003_SHARED = {"batch_size": 256, "actor_lr": 1e-3, "critic_lr": 1e-3, "gamma": 0.99, "tau": 0.001,
               "buffer_capacity": 200_000, "actor_hidden": [512, 512, 512], "critic_hidden": [512, 512, 512],
               # the paper's one-step updates at a constant rate, and navjax's budget, the same for both
               "n_step": 1, "lr_final_fraction": 1.0, "normalize_obs": True, "num_envs": 128, "updates_per_step": 1,
               "warmup_steps": 10_240, "chunk_iterations": 250, "total_steps": 256_000}
_003_LEARNER = {"sac": {**_003_SHARED, "alpha_lr": 1e-3, "target_update_every": 1}, "ddpg": _003_SHARED}
_003_CHOSEN = ("arena sizes (env1 5 x 5 m empty, env2 4 x 4 m with four 0.15 m cylinders, placed at random per "
               "world); 128 worlds with one update per step of all of them, 10 240 warm-up steps, 256 000 env steps (512 000 "
               "in env2); observation normalisation for both; DDPG's Ornstein-Uhlenbeck noise (theta 0.15, "
               "sigma 0.2, not decayed); SAC's temperature tuned toward an entropy of -4 from 0.1; the 50 s "
               "time limit; the kinematic robot")
_004_CHOSEN = ("the number of rays (10 over 180 degrees, as paper 003's robot); the worlds (`cylinders` static, "
               "`dynamic` with three moving obstacles); every DDPG hyperparameter but the learning rate "
               "(navjax's DDPG defaults); 4 096 000 env steps; the kinematic robot")


_001_SHARED = {"gamma": 0.99, "optimizer": "adamw", "weight_decay": 0.01, "critic_loss": "huber",
               "buffer_capacity": 1_000_000, "prioritized": True, "critic_hidden": [512, 512], "n_step": 1,
               "normalize_obs": False, "lr_final_fraction": 1.0,
               # navjax's budget: 2000 updates (3 seeds on 2 shared cores: TD3 60 min, DDPG 20, DQN 8)
               "num_envs": 256, "updates_per_step": 1, "warmup_steps": 10_240, "chunk_iterations": 250,
               "total_steps": 512_000}
_001_ACTOR_CRITIC = {**_001_SHARED, "batch_size": 1024, "actor_lr": 3e-4, "critic_lr": 3e-4, "tau": 3e-4,
                     "actor_hidden": [512, 512]}
_001_LEARNER = {"td3": _001_ACTOR_CRITIC, "ddpg": _001_ACTOR_CRITIC,
                "dqn": {**_001_SHARED, "batch_size": 128, "critic_lr": 3e-3, "tau": 3e-3, "epsilon_start": 1.0,
                        "epsilon_final": 0.05, "exploration_fraction": 0.25}}
_001_CHOSEN = ("the room (6 x 6 m, `crowd`'s four pieces of furniture placed once, start at the origin, random "
               "heading), its twelve pedestrians (0.10-0.30 m/s, social forces among themselves, blind to the robot) "
               "and the targets' 5 cm/s drift; two hidden layers of 512 (the paper gives the width only); AdamW's "
               "weight decay 0.01 (PyTorch's default); priorities for all three learners (the text: 'each algorithm "
               "is trained with a prioritized experience replay'); the DQN's four actions (forward and backward at "
               "0.22 m/s, turning in place at 1 rad/s) and a linear epsilon decay over the first quarter of the run "
               "(the paper: x 0.9995 per step); Table 1's batch sizes (its text says 128 / 64 elsewhere); "
               "1-step returns; no observation normalisation; TD3's Gaussian and DDPG's Ornstein-Uhlenbeck "
               "exploration at navjax's defaults; reward A's k = 10; 256 worlds and one update per step of "
               "all of them for 512 000 env steps (2000 updates at batch 1024; the paper trained for 8000 episodes); the kinematic robot")


_000_NET = [256, 128]
_000_SHARED = {"gamma": 0.99, "batch_size": 64, "buffer_capacity": 100_000, "actor_lr": 1e-4, "critic_lr": 1e-3,
               "tau": 0.005, "actor_hidden": _000_NET, "critic_hidden": _000_NET, "n_step": 1, "normalize_obs": False,
               "lr_final_fraction": 1.0,
               # the paper's budget: 500 episodes x at most 1000 steps = 500 000 env steps (50 worlds x 10 000)
               "num_envs": 50, "updates_per_step": 1, "warmup_steps": 10_000, "chunk_iterations": 100,
               "total_steps": 500_000}
_000_LEARNER = {"ddpg": _000_SHARED, "td3": _000_SHARED, "sac": _000_SHARED,
                "dqn": {key: value for key, value in _000_SHARED.items() if key not in ("actor_lr", "actor_hidden")},
                "ppo": {"gamma": 0.99, "policy_hidden": _000_NET, "value_hidden": _000_NET, "normalize_obs": False,
                        "num_envs": 50, "total_steps": 500_000}}
_000_CHOSEN = ("the maze (8 x 8 rooms of 2.5 m joined by 0.6 m doors, one fixed layout from PAPER000_MAZE_SEED, 20 % "
               "extra openings), start and goal drawn per episode 2-10 rooms apart; the grid's accumulation (the "
               "returns of the last 10 scans, hit probability 0.5) and the goal distance's scale (the arena "
               "diagonal); 50 worlds stepped together with one update per step of all of them (10 000 updates at "
               "batch 64; the paper does not say how often it updated), 10 000 random warm-up steps; 1-step "
               "returns; no observation normalisation; TD3, SAC, PPO and DQN at the paper's networks, batch and "
               "replay with navjax's defaults otherwise (DQN: turtlebot3_drlnav's five actions); the kinematic robot")


def _paper000(algorithm: str, world: str) -> Preset:
    return Preset(algorithm, "000", {
        "env": {"scenario": world},
        "learner": _000_LEARNER[algorithm],
        "run": {"finetune_dynamics": "", "eval_dynamics": ["kinematic"]}}, _000_CHOSEN)


def _paper001(algorithm: str) -> Preset:
    overrides = {"reward": "drlnav_a_001"}
    if algorithm == "dqn":
        overrides.update({"action_set": "paper001", "robot.v_min": -RobotConfig.v_max})  # backward at full speed
    return Preset(algorithm, "001", {
        "env": {"scenario": "paper001_room", "observation": "drlnav44", "overrides": overrides},
        "learner": _001_LEARNER[algorithm],
        "run": {"finetune_dynamics": "", "eval_dynamics": ["kinematic"]}}, _001_CHOSEN)


def _paper003(algorithm: str, reward: str, world: str) -> Preset:
    steps = {"total_steps": 512_000} if world == "env2" else {}
    return Preset(algorithm, "003", {
        "env": {"scenario": f"paper003_{world}", "observation": "front14", "overrides": {"reward": f"sac_{reward}_003"}},
        "learner": {**_003_LEARNER[algorithm], **steps},
        "run": {"finetune_dynamics": "", "eval_dynamics": ["kinematic"]}}, _003_CHOSEN)


def _paper004(world: str) -> Preset:
    return Preset("ddpg", "004", {
        "env": {"scenario": world, "observation": "front14",
                "overrides": {"reward": "progress_004", "robot.v_max": 0.7, "robot.omega_max": 1.5}},
        "learner": {"actor_lr": 1e-4, "critic_lr": 1e-4, "total_steps": 4_096_000},
        "run": {"finetune_dynamics": "", "eval_dynamics": ["kinematic"]}}, _004_CHOSEN)


PRESETS: dict[str, Preset] = {
    **{f"paper000-{a}{suffix}": _paper000(a, world) for a in ("ddpg", "td3", "sac", "ppo", "dqn")
       for suffix, world in (("", "maze000"), ("-dynamic", "maze000_dynamic"))},
    **{f"paper001-{a}": _paper001(a) for a in ("td3", "ddpg", "dqn")},
    **{f"paper003-{a}-{r}-{w}": _paper003(a, r, w) for a in ("sac", "ddpg") for r in ("r1", "r2") for w in ("env1", "env2")},
    "paper004-ddpg-static": _paper004("cylinders"),
    "paper004-ddpg-dynamic": _paper004("dynamic"),
}


def get(name: str, algorithm: str) -> Preset:
    """The preset `name` for a script training `algorithm`; a one-line ValueError otherwise."""
    if name not in PRESETS:
        raise ValueError(f"--preset {name!r} is not a preset; allowed: {', '.join(PRESETS)}")
    preset = PRESETS[name]
    if preset.algorithm != algorithm:
        raise ValueError(f"--preset {name} is a {preset.algorithm} setting; run it with train/{preset.algorithm}.py")
    return preset

"""`RunSpec`: every field checked when a spec is built, config.json's layout and its migration."""

import dataclasses
import json
import math

import pytest

from learner_checks import error_lines, run_cli
from navjax.spec import LEARNERS, RunOptions, RunSpec, learner_class, migrate

BAD = {
    # run options
    "seed": -1, "seeds": 0, "finetune_steps": -1, "eval_episodes": -1, "validation_episodes": -1,
    "validate_every": -1, "checkpoint_every": -1,
    # every learner
    "num_envs": 0, "total_steps": -5, "chunk_iterations": 0, "gamma": 1.5, "max_grad_norm": -1.0,
    "encoder_features": 0, "encoder_channels": (8, 0),
    # off-policy
    "warmup_steps": -1, "updates_per_step": 0, "batch_size": 0, "buffer_capacity": 0, "tau": 0.0, "n_step": 0,
    "critic_lr": 0.0, "actor_lr": -1e-3, "lr_final_fraction": 1.5, "weight_decay": -0.1, "priority_alpha": 2.0,
    "priority_beta": -0.5, "critic_hidden": (256, 0), "actor_hidden": (0,),
    # TD3 / DDPG
    "policy_delay": 0, "target_noise": -0.2, "target_noise_clip": -0.5, "exploration_noise": -0.1,
    "exploration_final": -1.0, "exploration_decay_updates": 0, "ou_theta": -0.15, "ou_sigma": -0.2, "num_critics": 0,
    # SAC
    "alpha_lr": 0.0, "init_alpha": 0.0, "target_entropy": math.nan, "target_update_every": 0,
    # DQN
    "epsilon_start": 1.5, "epsilon_final": -0.1, "exploration_fraction": 2.0, "initial_q": math.inf, "cells": -1,
    # PPO
    "learning_rate": 0.0, "clip_epsilon": 0.0, "entropy_coef": -0.01, "gae_lambda": 1.5, "log_std_min": math.nan,
    "log_std_max": math.inf, "num_minibatches": 0, "policy_init_scale": 0.0, "reward_scale": 0.0,
    "unroll_length": 0, "update_epochs": 0, "value_coef": -0.5, "policy_hidden": (64, 0), "value_hidden": (0,),
}
"""An out-of-bounds value for every numeric field a spec holds (a tuple field: one bad entry)."""


def numeric_fields(config) -> list[str]:
    numeric = (int, float)
    return [f.name for f in dataclasses.fields(config)
            if (isinstance(v := getattr(config, f.name), numeric) and not isinstance(v, bool))
            or (isinstance(v, tuple) and v and all(isinstance(x, numeric) for x in v))
            or f.name == "target_entropy"]


CASES = sorted({(algorithm, part, name) for algorithm in LEARNERS
                for part, config in (("learner", learner_class(algorithm)()), ("run", RunOptions()))
                for name in numeric_fields(config)})


def test_every_numeric_field_has_a_bad_value_here():
    missing = sorted({name for _, _, name in CASES} - set(BAD))
    assert not missing, f"add an out-of-bounds value for {missing}"


@pytest.mark.parametrize("algorithm, part, name", CASES)
def test_each_numeric_field_out_of_bounds_is_refused_with_one_line(algorithm, part, name):
    learner, run = learner_class(algorithm)(), RunOptions()
    RunSpec(algorithm=algorithm, learner=learner, run=run)  # the defaults are fine
    if part == "learner":
        learner = dataclasses.replace(learner, **{name: BAD[name]})
    else:
        run = dataclasses.replace(run, **{name: BAD[name]})
    with pytest.raises(ValueError) as error:
        RunSpec(algorithm=algorithm, learner=learner, run=run)
    message = str(error.value)
    assert "\n" not in message and message.startswith(f"--{name.replace('_', '-')}="), message
    assert "must be" in message


@pytest.mark.parametrize("change, needle", [
    (dict(algorithm="a2c"), "algorithm='a2c'; allowed: td3, ddpg, sac, ppo, dqn"),
    (dict(run=RunOptions(eval_dynamics=("kinematic", "rigid"))), "dynamics 'rigid'; allowed: kinematic, wheels, contact"),
    (dict(run=RunOptions(finetune_dynamics="wheels")), "--finetune-steps=0; a --finetune-dynamics stage needs >= 1"),
    (dict(learner=learner_class("td3")(optimizer="sgd")), "--optimizer='sgd'; allowed: adam, adamw"),
    (dict(learner=learner_class("td3")(critic_encoder="both")), "--critic-encoder='both'; allowed: separate, shared"),
    (dict(learner=learner_class("sac")()), "learner: a SACConfig; td3 takes TD3Config"),
])
def test_bad_choices_are_refused(change, needle):
    with pytest.raises(ValueError, match="^" + needle.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        RunSpec(**{"algorithm": "td3", "learner": learner_class("td3")(), **change})


def test_json_round_trip_and_version_1_migration():
    spec = RunSpec(algorithm="td3", learner=learner_class("td3")(num_envs=64, actor_hidden=(32, 32)),
                   run=RunOptions(seed=3, seeds=2, finetune_dynamics="wheels", finetune_steps=1000))
    data = json.loads(json.dumps(spec.to_json()))
    assert RunSpec.from_json(data) == spec
    old = {k: v for k, v in data.items() if k not in ("version", "run")}
    old.update(seed=3, seeds=2, finetune={"dynamics": "wheels", "env_steps": 1000},
               run={k: data["run"][k] for k in ("eval_episodes", "validation_episodes", "validate_every",
                                                 "checkpoint_every", "save_buffer", "eval_dynamics")})
    assert migrate(old) == {**data, "run": {k: data["run"][k] for k in old["run"]} | {
        "seed": 3, "seeds": 2, "finetune_dynamics": "wheels", "finetune_steps": 1000}}
    assert RunSpec.from_json(old) == spec
    with pytest.raises(ValueError, match="config version 3; this navjax reads versions 1 to 2"):
        RunSpec.from_json({**data, "version": 3})


def test_negative_total_steps_on_the_command_line_writes_nothing(tmp_path):
    result = run_cli("td3", "--total-steps", "-5", "--run-dir", str(tmp_path / "run"))
    assert result.returncode == 2 and error_lines(result.stderr) == ["error: --total-steps=-5; must be >= 1"]
    assert not (tmp_path / "run").exists()

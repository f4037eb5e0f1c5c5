"""navjax.inference: load -> act -> export -> load_exported, layouts, one-line errors."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import navjax
from navjax import checkpoint as ckpt
from navjax.agents import normalizer as norm_lib
from navjax.agents import policy as policy_lib
from navjax.agents import td3
from navjax.agents.policy import NetworkSpec, PolicyBundle
from navjax.inference import ObservationError, export, load_exported, load_policy
from navjax.training.program import Program

TINY = td3.TD3Config(num_envs=4, total_steps=4 * 8, warmup_steps=0, chunk_iterations=8, batch_size=8,
                     buffer_capacity=64, actor_hidden=(16, 16), critic_hidden=(16,), normalize_obs=True)


pytestmark = pytest.mark.usefixtures("fast_compiles")


def _meta(bundle: PolicyBundle, algorithm: str = "td3") -> dict:
    return {"algorithm": algorithm, **bundle.meta(), "seeds": 1,
            "env": {"scenario": "empty", "dynamics": "kinematic", "observation": "drlnav44"}}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A TD3 checkpoint written the way the run driver writes it (one chunk of real training, so
    the normaliser is not the identity), plus the trained bundle's own act and a batch of observations."""
    env = navjax.make_env("empty")
    program = Program(td3.make_agent(env, TINY))
    state, _ = program.train_chunk(program.init(0))
    run_dir = tmp_path_factory.mktemp("run")
    bundle = program.policies(state)[0]
    ckpt.save(ckpt.manager(run_dir), 32, state, bundle, _meta(bundle))
    obs = np.asarray(state.env_state.obs)
    obs = np.concatenate([obs, np.random.default_rng(0).uniform(0, 1, (12, obs.shape[1]))]).astype(np.float32)
    return {"dir": run_dir, "act": bundle.act, "obs": obs, "env": env}


def test_load_act_export_load_exported_give_identical_actions(run, tmp_path):
    policy = load_policy(run["dir"])
    obs = run["obs"]
    actions = np.asarray(policy(obs))
    assert actions.shape == (len(obs), 2) and np.all(np.abs(actions) <= 1)
    # The same function the trainer evaluates (same params and normaliser).
    np.testing.assert_allclose(actions, np.asarray(run["act"](jnp.asarray(obs))), atol=1e-6)
    # One observation or a batch; numpy, jax or list input; repeated calls are deterministic.
    single = np.asarray(policy(obs[3]))
    assert single.shape == (2,)
    np.testing.assert_allclose(single, actions[3], atol=1e-6)
    np.testing.assert_array_equal(np.asarray(policy(jnp.asarray(obs))), actions)
    np.testing.assert_array_equal(np.asarray(policy(obs[3].tolist())), single)
    # The checkpoints/ folder itself works too.
    np.testing.assert_array_equal(np.asarray(load_policy(Path(run["dir"]) / "checkpoints")(obs)), actions)

    path = export(run["dir"], tmp_path / "policy.jaxexport")
    exported = load_exported(path)
    assert (exported.observation_size, exported.action_size) == (44, 2)
    np.testing.assert_array_equal(np.asarray(exported(obs)), actions)
    np.testing.assert_array_equal(np.asarray(exported(obs[3])), single)
    np.testing.assert_array_equal(np.asarray(exported(obs[:5])), np.asarray(policy(obs[:5])))  # any batch size


def test_exported_artifact_runs_without_navjax_network_code(run, tmp_path):
    path = export(run["dir"], tmp_path / "p.jaxexport")
    # Plain jax.export: no flax module, no navjax import needed to call it.
    restored = jax.export.deserialize(bytearray(path.read_bytes()))
    assert "cpu" in restored.platforms
    out = restored.call(jnp.asarray(run["obs"]))
    np.testing.assert_array_equal(np.asarray(out), np.asarray(load_policy(run["dir"])(run["obs"])))


def test_policy_knows_its_layout(run):
    policy = load_policy(run["dir"])
    assert (policy.observation_size, policy.action_size, policy.algorithm, policy.step) == (44, 2, "td3", 32)
    layout = policy.observation_layout
    assert layout["lidar"] == [0, 40] and layout["goal_distance"] == 40 and layout["heading_error"] == 41
    assert layout["previous_v"] == 42 and layout["previous_omega"] == 43
    assert policy.action_layout["size"] == 2
    assert policy.action_layout["v"] == {"at_minus_1": 0.0, "at_plus_1": 0.22}  # TurtleBot3 Burger's top speed
    assert policy.action_layout["omega"]["at_plus_1"] == -policy.action_layout["omega"]["at_minus_1"] > 0
    assert "deterministic_tanh_mlp" in repr(policy)


@pytest.mark.parametrize("shape", [(43,), (2, 45), (3, 44, 1), (0, 44), ()])
def test_wrong_observation_shape_is_one_line(run, tmp_path, shape):
    policy = load_policy(run["dir"])
    with pytest.raises(ObservationError) as error:
        policy(np.zeros(shape, np.float32))
    message = str(error.value)
    assert "\n" not in message and f"shape {shape}" in message and "expected (44,) or (N, 44)" in message
    exported = load_exported(export(policy, tmp_path / "p.jaxexport"))
    with pytest.raises(ObservationError, match=r"expected \(44,\) or \(N, 44\)"):
        exported(np.zeros(shape, np.float32))


def _copy_checkpoint(run_dir: Path, tmp_path: Path) -> tuple[Path, Path]:
    dst = tmp_path / "copy"
    shutil.copytree(run_dir, dst, ignore=shutil.ignore_patterns("state", "buffer"))
    return dst, dst / "checkpoints" / "32"


def _one_line_error(path) -> str:
    with pytest.raises(ckpt.CheckpointError) as error:
        load_policy(path)
    message = str(error.value)
    assert "\n" not in message and len(message) < 400
    return message


def test_missing_checkpoint_is_one_line(tmp_path):
    assert "no run directory or checkpoint at" in _one_line_error(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    assert "no checkpoints found" in _one_line_error(tmp_path / "empty")
    with pytest.raises(ckpt.CheckpointError, match="no exported policy at"):
        load_exported(tmp_path / "nowhere.jaxexport")


# orbax leaves an un-awaited asyncio task behind when a read fails; harmless, but pytest reports it.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("damage", ["overwrite", "truncate", "manifest", "meta", "no_policy"])
def test_corrupt_checkpoint_is_one_line(run, tmp_path, damage):
    run_dir, step = _copy_checkpoint(run["dir"], tmp_path)
    data = next((step / "policy" / "d").iterdir())
    if damage == "overwrite":
        data.write_bytes(b"\x00not an array" * 40)
    elif damage == "truncate":
        data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    elif damage == "manifest":
        (step / "policy" / "manifest.ocdbt").write_bytes(b"xx")
    elif damage == "meta":
        (step / "meta" / "metadata").write_text('{"algorithm": "td')
    else:
        shutil.rmtree(step / "policy")
    message = _one_line_error(run_dir)
    assert str(step) in message
    assert ("corrupt or incomplete" if damage == "meta" else "could not be read") in message


def test_corrupt_export_and_unknown_kind_are_one_line(run, tmp_path):
    bad = tmp_path / "bad.jaxexport"
    bad.write_bytes(b"\x12\x34 definitely not flatbuffers")
    with pytest.raises(ckpt.CheckpointError, match="not a readable jax.export artifact"):
        load_exported(bad)
    run_dir, step = _copy_checkpoint(run["dir"], tmp_path)
    meta = step / "meta" / "metadata"
    meta.write_text(meta.read_text().replace("deterministic_tanh_mlp", "mystery_net"))
    message = _one_line_error(run_dir)
    assert "'mystery_net'" in message and "deterministic_tanh_mlp" in message


def _dense_forward(mlp: dict, x: np.ndarray, layers: int) -> np.ndarray:
    for i in range(layers):
        x = x @ np.asarray(mlp[f"Dense_{i}"]["kernel"]) + np.asarray(mlp[f"Dense_{i}"]["bias"])
        x = np.maximum(x, 0) if i < layers - 1 else x
    return x


def _random_normalizer(rng) -> norm_lib.Normalizer:
    return norm_lib.Normalizer(mean=jnp.asarray(rng.uniform(0, 1, 44), jnp.float32),
                               var=jnp.asarray(rng.uniform(0.1, 1, 44), jnp.float32), count=jnp.array(50.0))


def _normalised(obs: np.ndarray, norm: norm_lib.Normalizer) -> np.ndarray:
    return np.clip((obs - np.asarray(norm.mean)) / np.sqrt(np.asarray(norm.var) + 1e-8), -10, 10)


def test_tanh_gaussian_kind_acts_with_tanh_of_the_mean(tmp_path):
    """SAC/PPO checkpoints: an MLP with 2*A outputs, mean first; the action is tanh(mean)."""
    spec = NetworkSpec(kind="tanh_gaussian_mlp", hidden=(8, 8), observation_size=44, action_size=2,
                       normalize_obs=True)
    params = policy_lib.build_module(spec).init(jax.random.PRNGKey(1), jnp.zeros((1, 44)))
    rng = np.random.default_rng(2)
    norm = _random_normalizer(rng)
    bundle = dataclasses.replace(policy_lib.template(spec), params=params, normalizer=norm)
    ckpt.save(ckpt.manager(tmp_path), 7, {"x": jnp.zeros(3)}, bundle, _meta(bundle, "sac"))
    policy = load_policy(tmp_path)
    obs = rng.uniform(0, 1, (5, 44)).astype(np.float32)
    # By hand: normalise, dense layers with ReLU, keep the first A outputs, tanh.
    x = _dense_forward(params["params"]["MLP_0"], _normalised(obs, norm), 3)
    np.testing.assert_allclose(np.asarray(policy(obs)), np.tanh(x[:, :2]), atol=1e-5)
    assert policy.algorithm == "sac"


def test_a_new_kind_is_registered_in_one_place_and_loads(tmp_path):
    """One registration makes a kind buildable by learners and loadable by inference and export."""
    import flax.linen as nn

    class Linear(nn.Module):
        action_size: int

        @nn.compact
        def __call__(self, obs):
            return nn.Dense(self.action_size)(obs)

    policy_lib.register_policy_kind("test_linear_clip", build=lambda s: Linear(s.action_size),
                                    act=lambda module, params, obs: jnp.clip(module.apply(params, obs), -1, 1))
    try:
        spec = NetworkSpec(kind="test_linear_clip", hidden=(), observation_size=44, action_size=2)
        params = policy_lib.build_module(spec).init(jax.random.PRNGKey(3), jnp.zeros((1, 44)))
        bundle = dataclasses.replace(policy_lib.template(spec), params=params)
        ckpt.save(ckpt.manager(tmp_path / "run"), 1, {"x": jnp.zeros(1)}, bundle, _meta(bundle))
        obs = np.random.default_rng(4).uniform(0, 1, (6, 44)).astype(np.float32)
        dense = params["params"]["Dense_0"]
        expected = np.clip(obs @ np.asarray(dense["kernel"]) + np.asarray(dense["bias"]), -1, 1)
        np.testing.assert_allclose(np.asarray(load_policy(tmp_path / "run")(obs)), expected, atol=1e-5)
        exported = load_exported(export(tmp_path / "run", tmp_path / "linear.jaxexport"))
        np.testing.assert_allclose(np.asarray(exported(obs)), expected, atol=1e-5)
    finally:
        policy_lib.POLICY_KINDS.pop("test_linear_clip")

"""The host-side driver every `train/*.py` script shares.

It owns the run directory: `config.json`, `metrics.csv`, TensorBoard events, orbax checkpoints in
`checkpoints/`, and `eval.json` written by the held-out evaluation at the end. It calls the
algorithm's compiled chunk function in a loop and never touches the learning itself.

Run-directory rules, so that bad input never corrupts a run:
- a fresh run refuses a directory that already holds checkpoints (pass `--resume` or another dir);
- `--resume` refuses a directory whose checkpoints belong to another algorithm or that has none;
- a resumed run takes its configuration from `config.json`, cuts `metrics.csv` back to the
  restored step and continues, reproducing the uninterrupted run exactly (the replay buffer is
  checkpointed too unless `save_buffer=False`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import signal
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import jax


from navjax import checkpoint as ckpt
from navjax.env import NavEnv


class Algorithm(NamedTuple):
    """What the driver needs from a learner's trainer."""

    name: str
    init: Callable[[jax.Array], Any]
    """key -> training state (sharded)."""
    run_chunk: Callable[[Any], tuple[Any, dict]]
    """state -> (state, metrics) for one chunk of `steps_per_chunk` env steps."""
    steps_per_chunk: int
    total_chunks: int
    policy: Callable[[Any], Any]
    """state -> {'params': ..., 'normalizer': ...}: what `navjax.inference` restores."""
    act: Callable[[Any, jax.Array], jax.Array]
    """(policy item, raw obs batch) -> deterministic actions."""
    buffer: Callable[[Any], Any] | None = None
    """state -> replay buffer (saved as its own item), or None for on-policy learners."""
    with_buffer: Callable[[Any, Any], Any] | None = None
    """(state without buffer, buffer) -> state."""
    network: dict | None = None
    """JSON description of the policy network, for inference."""


class RunError(ValueError):
    """A bad run directory or flag: one line, raised before anything is written."""


def _config_json(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj):
        return {f.name: _config_json(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (tuple, list)):
        return [_config_json(x) for x in obj]
    return obj


def prepare_run_dir(run_dir: Path, algorithm: str, resume: bool) -> dict | None:
    """Check the run dir against the request; return the saved config when resuming."""
    config_path = run_dir / "config.json"
    saved = json.loads(config_path.read_text()) if config_path.exists() else None
    has_checkpoint = (run_dir / "checkpoints").is_dir() and any(
        p.name.isdigit() for p in (run_dir / "checkpoints").iterdir())
    if saved is not None and saved.get("algorithm") != algorithm and (has_checkpoint or resume):
        raise RunError(f"run dir {run_dir} holds a {saved.get('algorithm')!r} run, not {algorithm!r}; "
                       f"choose another --run-dir")
    if resume:
        if not has_checkpoint or saved is None:
            raise RunError(f"--resume: no checkpoint in {run_dir / 'checkpoints'}")
        return saved
    if has_checkpoint:
        raise RunError(f"run dir {run_dir} already holds checkpoints; pass --resume or choose another --run-dir")
    return None


class MetricsLog:
    """metrics.csv plus TensorBoard scalars."""

    def __init__(self, run_dir: Path, resume_step: int | None):
        self.path = run_dir / "metrics.csv"
        self.fields: list[str] | None = None
        if resume_step is not None and self.path.exists():
            with self.path.open() as f:
                rows = [r for r in csv.DictReader(f) if int(r["env_steps"]) <= resume_step]
            if rows:
                self.fields = list(rows[0].keys())
                with self.path.open("w", newline="") as f:
                    writer = csv.DictWriter(f, self.fields)
                    writer.writeheader()
                    writer.writerows(rows)
        elif self.path.exists():
            self.path.unlink()
        from tensorboardX import SummaryWriter

        self.tb = SummaryWriter(str(run_dir / "tensorboard"), purge_step=resume_step)

    def write(self, row: dict[str, float]) -> None:
        if self.fields is None:
            self.fields = list(row.keys())
            with self.path.open("w", newline="") as f:
                csv.DictWriter(f, self.fields).writeheader()
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields, extrasaction="ignore").writerow(row)
        step = int(row["env_steps"])
        for key, value in row.items():
            if key != "env_steps" and value == value:  # NaN: no episode ended in this chunk
                self.tb.add_scalar(key, value, step)
        self.tb.flush()

    def close(self) -> None:
        self.tb.close()


def summarize_chunk(metrics: dict, env_steps: int, elapsed: float, steps_per_second: float) -> dict[str, float]:
    metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
    episodes = metrics.pop("episodes")
    row = {"env_steps": env_steps, "wall_time": round(elapsed, 3), "steps_per_second": round(steps_per_second, 1),
           "episodes": episodes}
    for key in ("success", "return", "length"):
        value = metrics.pop(key)
        row[f"episode_{key}"] = value / episodes if episodes else float("nan")
    return {**row, **metrics}


def train(algorithm: Algorithm, *, env: NavEnv, eval_env: NavEnv | None, config: Any, env_spec: dict,
          seed: int = 0, run_dir: str | Path | None = None, resume: bool = False, eval_episodes: int = 1000,
          checkpoint_every: int = 0, save_buffer: bool = True, progress: bool = True,
          validation_episodes: int = 0, validate_every: int = 0) -> dict:
    """Train to the end (or until Ctrl-C), checkpoint, evaluate; return the evaluation summary.

    With `validation_episodes`, the policy is scored every `validate_every` env steps (0: every
    chunk) on validation worlds (a key stream disjoint from training's and the held-out one's), and
    the best-scoring policy so far is what checkpoints' `policy` item holds, what inference loads
    and what the final held-out evaluation reports. Off-policy actor-critics oscillate from one
    chunk to the next; this keeps the run's best policy instead of whichever came last.
    """
    from tqdm import tqdm

    run_dir = Path(run_dir) if run_dir else None
    saved = None
    if run_dir is not None:
        saved = prepare_run_dir(run_dir, algorithm.name, resume)
        run_dir.mkdir(parents=True, exist_ok=True)
        if saved is None:
            (run_dir / "config.json").write_text(json.dumps(
                {"algorithm": algorithm.name, "seed": seed, "env": env_spec,
                 "env_config": _config_json(getattr(env, "config", None)), "learner": _config_json(config)}, indent=2))
    elif resume:
        raise RunError("--resume needs --run-dir")

    state = algorithm.init(jax.random.PRNGKey(seed))
    chunk = 0
    mngr = ckpt.manager(run_dir) if run_dir is not None else None
    meta = {"algorithm": algorithm.name, "network": algorithm.network, "observation_size": env.observation_size,
            "action_size": env.action_size, "env": env_spec, "env_config": _config_json(getattr(env, "config", None))}
    split = algorithm.buffer is not None and algorithm.with_buffer is not None
    best = {"score": None, "env_steps": None, "policy": None}
    validate = validation_episodes > 0 and eval_env is not None
    validate_chunks = max(1, validate_every // algorithm.steps_per_chunk) if validate_every else 1
    if saved is not None:
        buffer_like = algorithm.buffer(state) if split and save_buffer else None
        state_like = algorithm.with_buffer(state, None) if split else state
        step, restored, buffer = ckpt.restore_training(mngr, state_like, buffer_like)
        if split:
            buffer = buffer if buffer is not None else algorithm.buffer(state)
            restored = algorithm.with_buffer(restored, buffer)
        state = jax.device_put(restored, jax.tree.map(lambda x: x.sharding, state))
        chunk = step // algorithm.steps_per_chunk
        _, saved_meta = ckpt.read_meta(run_dir)
        if saved_meta.get("validation_success") is not None:
            best.update(score=saved_meta["validation_success"], env_steps=saved_meta["selected_env_steps"],
                        policy=jax.device_get(ckpt.restore_policy(run_dir, algorithm.policy(state))))
    log = MetricsLog(run_dir, chunk * algorithm.steps_per_chunk if saved else None) if run_dir else None

    def chosen_policy(state):
        return best["policy"] if best["policy"] is not None else algorithm.policy(state)

    def save(state, chunk):
        if mngr is None:
            return
        buffer = algorithm.buffer(state) if split and save_buffer else None
        state_item = algorithm.with_buffer(state, None) if split else state
        info = {**meta, "validation_success": best["score"], "selected_env_steps": best["env_steps"]}
        ckpt.save(mngr, chunk * algorithm.steps_per_chunk, state_item, chosen_policy(state), info, buffer)

    def validation_score(state, env_steps) -> float:
        from navjax.evaluate import evaluate

        item = jax.device_get(algorithm.policy(state))  # a copy: run_chunk donates the state's buffers
        score = evaluate(eval_env, lambda obs: algorithm.act(item, obs), validation_episodes, seed, spl=False,
                         timing=False, record=False, validation=True).summary["success_rate"]
        if best["score"] is None or score > best["score"]:
            best.update(score=score, env_steps=env_steps, policy=item)
        return score

    interrupted = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
    every = max(1, checkpoint_every // algorithm.steps_per_chunk) if checkpoint_every else 0
    bar = tqdm(total=algorithm.total_chunks * algorithm.steps_per_chunk, initial=chunk * algorithm.steps_per_chunk,
               unit="step", unit_scale=True, disable=not progress, dynamic_ncols=True)
    start = time.time()
    try:
        while chunk < algorithm.total_chunks and not interrupted:
            tick = time.time()
            state, metrics = algorithm.run_chunk(state)
            metrics = jax.device_get(metrics)
            chunk += 1
            rate = algorithm.steps_per_chunk / (time.time() - tick)
            row = summarize_chunk(metrics, chunk * algorithm.steps_per_chunk, time.time() - start, rate)
            if validate:
                due = chunk % validate_chunks == 0 or chunk == algorithm.total_chunks
                row["validation_success"] = validation_score(state, row["env_steps"]) if due else float("nan")
            if log:
                log.write(row)
            bar.update(algorithm.steps_per_chunk)
            bar.set_postfix({"steps/s": f"{rate:,.0f}", "success": f"{row['episode_success']:.2f}",
                             "return": f"{row['episode_return']:.1f}"}, refresh=False)
            if every and chunk % every == 0 and chunk < algorithm.total_chunks:
                save(state, chunk)
    finally:
        bar.close()
        signal.signal(signal.SIGINT, previous)
    save(state, chunk)
    if log:
        log.close()
    if interrupted:
        print(f"interrupted at {chunk * algorithm.steps_per_chunk} steps; checkpoint saved, continue with --resume")
        return {}
    summary = {}
    if eval_episodes > 0:
        from navjax.evaluate import evaluate_policy, format_summary

        policy_item = chosen_policy(state)
        summary = evaluate_policy(eval_env or env, lambda obs: algorithm.act(policy_item, obs), eval_episodes, seed)
        summary = {"env_steps": chunk * algorithm.steps_per_chunk, "train_seconds": round(time.time() - start, 1),
                   "policy_env_steps": best["env_steps"] or chunk * algorithm.steps_per_chunk,
                   "validation_success": best["score"], **summary}
        print(format_summary(summary))
        if run_dir:
            (run_dir / "eval.json").write_text(json.dumps(summary, indent=2))
    return summary




def train_on(algorithm: Algorithm, vec, config: Any, *, eval_episodes: int = 1000, **options) -> dict:
    """`train` for an algorithm built on a batched env `vec`: held-out evaluation and validation
    run on the navjax env inside it, and are skipped for other brax envs."""
    nav = getattr(vec, "env", None)
    nav = nav if isinstance(nav, NavEnv) else None
    if nav is None and (eval_episodes or options.get("validation_episodes")):
        print("evaluation skipped: held-out worlds need a navjax env")
        eval_episodes, options["validation_episodes"] = 0, 0
    env_spec = options.pop("env_spec", None) or {}
    return train(algorithm, env=nav or vec, eval_env=nav, config=config, env_spec=env_spec,
                 eval_episodes=eval_episodes, **options)

"""The host driver that runs any `Agent` (`navjax.agents.base`): `train(agent, ...)`.

It owns the run directory (`config.json`, `metrics.csv`, TensorBoard events, orbax checkpoints
in `checkpoints/`, `eval.json`), calls the compiled chunk in a loop, validates and keeps each
seed's best policy, checkpoints, stops cleanly on Ctrl-C and evaluates on held-out worlds at the
end. It never touches the learning itself. Each step of that is one small function below.

A run may have a second stage (`finetune`): the same learner on another env, typically the MJX
`wheels` dynamics after a fast `kinematic` start. At the switch the networks, optimiser states,
normaliser and replay buffer carry over into fresh worlds, each seed's kept policy is chosen
again among the second stage's validations (on the new env), and the final evaluation scores it
on both dynamics. `init_from` starts a run from another run (`load_parent`): child seed k from
parent seed k's kept policy and latest critics, with fresh optimisers unless told to keep them.

A resumed run cuts `metrics.csv` back to the restored step and continues, reproducing the
uninterrupted run exactly (the replay buffer is checkpointed too unless `save_buffer=False`; a
run resumed without it collects `warmup_steps` of fresh transitions before updating again).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from navjax import checkpoint as ckpt
from navjax.agents.base import Agent, with_fresh_optimisers
from navjax.agents.policy import PolicyBundle
from navjax.env import NavEnv
from navjax.training import rundir
from navjax.training.logbook import MetricsLog, Timeline, chunk_rows
from navjax.training.program import Program, stack, unstack
from navjax.spec import VERSION, RunSpec, build, make_agent
from navjax.training.summary import combine_seeds, format_seeds


@dataclasses.dataclass
class Selection:
    """One seed's best policy so far by validation success (None until validated)."""

    score: float | None = None
    env_steps: int | None = None
    bundle: PolicyBundle | None = None

    def offer(self, score: float, env_steps: int, bundle: PolicyBundle) -> None:
        if self.score is None or score > self.score:
            self.score, self.env_steps, self.bundle = score, env_steps, bundle


@dataclasses.dataclass
class Run:
    """What the loop carries between chunks."""

    program: Program
    state: Any
    chunk: int
    selections: list[Selection]
    seeds: list[int]

    @property
    def env_steps(self) -> int:
        return self.chunk * self.program.agent.steps_per_chunk

    @property
    def stage(self) -> str:
        env = navjax_env(self.program.agent)
        return env.config.dynamics if env is not None else ""

    def chosen(self) -> list[PolicyBundle]:
        """Each seed's best validated policy, or its current one where none was validated."""
        current = self.program.policies(self.state)
        return [s.bundle if s.bundle is not None else c for s, c in zip(self.selections, current)]


FINETUNE_STREAM = 1
"""Key stream (`Program.init`) of the second stage's fresh worlds."""


@dataclasses.dataclass(frozen=True)
class ParentRun:
    """What a child run (`--init-from`) takes from its parent, for each of the child's seeds
    (a leading seed axis when there are several): the parent's latest learned part (networks,
    optimisers, normaliser) and its kept (validated) policy."""

    learned: Any
    kept: PolicyBundle
    seeds: int


def load_parent(parent: Agent, parent_dir: str | Path, seeds: int = 1) -> ParentRun:
    """Seeds 0 .. `seeds`-1 of `parent_dir`'s latest checkpoint, for a child of `seeds` seeds: child
    seed k starts from parent seed k. `parent` is the agent the parent run trained (built from its
    spec); its replay buffer is not read."""
    parent_seeds = RunSpec.load(parent_dir).run.seeds
    if seeds > parent_seeds:
        raise rundir.RunError(f"--init-from: {parent_dir} trained {parent_seeds} seed(s) and this run has "
                              f"--seeds {seeds}; child seed k starts from parent seed k, so use --seeds <= {parent_seeds}")
    program = Program(parent, parent_seeds)
    state_like = program.abstract_state()
    if parent.replay is not None:
        state_like = parent.with_replay(state_like, None)
    step, state, _ = ckpt.restore_training(ckpt.manager(Path(parent_dir)), state_like, None)
    kept = ckpt.restore_policy(parent_dir, program.abstract_policy(state_like), step)
    learned = jax.tree.map(np.asarray, parent.learned(state))
    kept = jax.tree.map(np.asarray, kept)
    if program.stacked:  # the first `seeds` of the parent's, stacked again only if the child has several
        pick = (lambda x: x[:seeds]) if seeds > 1 else (lambda x: x[0])
        learned, kept = jax.tree.map(pick, learned), jax.tree.map(pick, kept)
    return ParentRun(learned=learned, kept=kept, seeds=seeds)


def start_from_parent(agent: Agent, state: Any, parent: ParentRun, keep_optimiser: bool) -> Any:
    """A fresh `state` of `agent` holding `parent`'s learned part and kept policy. Its optimiser
    states and update counters (learning-rate, exploration and delay schedules) stay the fresh
    ones unless `keep_optimiser`."""
    child = agent.with_learned(state, parent.learned)
    if not keep_optimiser:
        child = with_fresh_optimisers(child, state)
    child = agent.with_policy(child, parent.kept)
    if not same_layout(child, state):
        raise rundir.RunError("--init-from: its networks do not match this run's (different algorithm options, "
                              "network sizes or observation size)" if not keep_optimiser else
                              "--init-from with --keep-optimiser: its networks or optimiser states do not match this "
                              "run's (different network sizes, optimizer or learning-rate schedule)")
    return child


def same_layout(a: Any, b: Any) -> bool:
    """The same tree structure with leaves of the same shapes and dtypes."""
    def shapes(tree: Any) -> list:
        return [(tuple(np.shape(x)), np.dtype(x.dtype).name) for x in jax.tree.leaves(tree)]

    return jax.tree.structure(a) == jax.tree.structure(b) and shapes(a) == shapes(b)


def check_learned_fits(agent: Agent, learned: Any, source: str) -> None:
    """A one-line error unless `learned` has exactly the shapes `agent` learns."""
    if not same_layout(agent.learned(agent.state_shape), learned):
        raise rundir.RunError(f"{source}: its networks do not match this run's (different algorithm options, "
                              f"network sizes or observation size)")


def switch_stage(run: Run, finetune: Agent, seed: int) -> None:
    """Carry the learner (and the replay buffer) into fresh worlds of `finetune`'s env."""
    old = run.program.agent
    program = Program(finetune, len(run.seeds))
    state = finetune.with_learned(program.init(seed, stream=FINETUNE_STREAM), old.learned(run.state))
    if old.replay and finetune.replay:
        buffer, fresh = old.replay(run.state), finetune.replay(state)
        shapes = lambda tree: [np.shape(x) for x in jax.tree.leaves(tree)]  # noqa: E731
        if shapes(buffer) == shapes(fresh):  # a replay of another capacity cannot carry over: warm up anew
            state = finetune.with_replay(state, buffer)
    run.program, run.state = program, program.place(state)
    run.selections = [Selection() for _ in run.seeds]


def navjax_env(agent: Agent) -> NavEnv | None:
    """The navjax env inside the agent's batched env (held-out worlds need one), or None."""
    inner = getattr(agent.env, "env", None)
    return inner if isinstance(inner, NavEnv) else None


def is_writer() -> bool:
    """Only process 0 writes files in a multi-process run."""
    return jax.process_index() == 0


def start_run_dir(run_dir: Path | None, agent: Agent, resume: bool, header: dict,
                  cleanup: contextlib.ExitStack) -> dict | None:
    """Check, lock (until `cleanup` closes) and, for a fresh run, create the run directory; return
    the saved config when resuming."""
    if run_dir is None:
        if resume:
            raise rundir.RunError("--resume needs --run-dir")
        return None
    saved = rundir.prepare(run_dir, agent.name, resume)
    if is_writer():
        cleanup.enter_context(rundir.lock(run_dir))
        if saved is None:
            rundir.write_config(run_dir, {**header, "learner": rundir.to_json(agent.config)})
    return saved


def checkpoint_meta(run: Run, header: dict) -> dict:
    bundle = run.chosen()[0]
    agent = run.program.agent
    return {**header, **bundle.meta(), "stage": run.stage, "observation_size": agent.env.observation_size,
            "action_size": agent.env.action_size, "seeds": len(run.seeds),
            "validation_success": [s.score for s in run.selections],
            "selected_env_steps": [s.env_steps for s in run.selections]}


def save(run: Run, mngr, header: dict, save_buffer: bool) -> None:
    if mngr is None:
        return
    agent = run.program.agent
    split = agent.replay is not None
    buffer = agent.replay(run.state) if split and save_buffer else None
    state = agent.with_replay(run.state, None) if split else run.state
    ckpt.save(mngr, run.env_steps, state, stack(run.chosen()), checkpoint_meta(run, header), buffer)


def restore(run: Run, mngr, run_dir: Path, save_buffer: bool) -> Run:
    """The latest checkpoint's state, chunk and policy selections."""
    agent = run.program.agent
    split = agent.replay is not None
    buffer_like = agent.replay(run.state) if split and save_buffer else None
    state_like = agent.with_replay(run.state, None) if split else run.state
    step, restored, buffer = ckpt.restore_training(mngr, state_like, buffer_like)
    if split:
        restored = agent.with_replay(restored, buffer if buffer is not None else agent.replay(run.state))
    run.state = run.program.place(restored)
    run.chunk = step // agent.steps_per_chunk
    _, meta = ckpt.read_meta(run_dir, step)
    scores, steps = meta.get("validation_success") or [], meta.get("selected_env_steps") or []
    if any(score is not None for score in scores):
        stored = unstack(ckpt.restore_policy(run_dir, stack(run.program.policies(run.state)), step), len(run.seeds))
        run.selections = [Selection(score, at, bundle if score is not None else None)
                          for score, at, bundle in zip(scores, steps, stored)]
    return run


def validate(run: Run, env: NavEnv, episodes: int, seed: int) -> list[float]:
    """Score each seed's current policy on the validation worlds and keep the best one."""
    from navjax.evaluate import evaluate

    scores = []
    for selection, bundle in zip(run.selections, run.program.policies(run.state)):
        score = evaluate(env, bundle, episodes, seed, spl=False, timing=False, record=False,
                         validation=True).summary["success_rate"]
        selection.offer(score, run.env_steps, bundle)
        scores.append(score)
    return scores


def stage_name(agent: Agent) -> str:
    """A stage's tag in `timeline.json`: its env's dynamics, or `train` for an env that is not navjax's."""
    env = navjax_env(agent)
    return env.config.dynamics if env is not None else "train"


def evaluation_envs(env: NavEnv, dynamics: tuple[str, ...]) -> dict[str, NavEnv]:
    """The env trained on last, then the same task on each other dynamics in `dynamics`."""
    envs = {env.config.dynamics: env}
    for name in dynamics:
        if name not in envs:
            envs[name] = NavEnv(dataclasses.replace(env.config, dynamics=name).validate())
    return envs


def final_evaluation(run: Run, envs: dict[str, NavEnv], episodes: int, seed: int, seconds: float,
                     batch: int | None = None) -> dict:
    """Each seed's chosen policy on the held-out worlds of each env: one summary (or the seeds and
    their mean) for the first, with every env's under `by_dynamics` when there are several. With
    `batch` (the validation's episodes), the worlds run that many at a time, in the programs the
    validations compiled."""
    from navjax.evaluate import evaluate_policy, format_summary

    results, chosen = {}, run.chosen()
    for dynamics, env in envs.items():
        summaries = []
        for selection, bundle, value in zip(run.selections, chosen, run.seeds):
            summary = evaluate_policy(env, bundle, episodes, seed, batch=batch)
            summaries.append({"seed": value, "dynamics": dynamics, "env_steps": run.env_steps,
                              "train_seconds": round(seconds, 1), "policy_env_steps": selection.env_steps or run.env_steps,
                              "validation_success": selection.score, **summary})
        if len(envs) > 1:
            print(f"held-out worlds, {dynamics} dynamics:")
        if len(summaries) == 1:
            print(format_summary(summaries[0]))
            results[dynamics] = summaries[0]
        else:
            results[dynamics] = combine_seeds(summaries)
            print(format_seeds(results[dynamics]))
    first = next(iter(results.values()))
    return {**first, "by_dynamics": results} if len(results) > 1 else first


def run_header(agent: Agent, spec: RunSpec | None, seed: int, seeds: int, env_spec: dict | None,
               run_options: dict | None, finetune: Agent | None) -> dict:
    """What config.json holds besides the learner, and every checkpoint's meta with it: the spec's
    (`RunSpec.to_json`), or for an agent trained without one the same layout from the options."""
    if spec is not None:
        return {k: v for k, v in spec.to_json().items() if k != "learner"}
    env = navjax_env(agent)
    stage2 = {}
    if finetune is not None:
        stage2 = {"finetune_dynamics": navjax_env(finetune).config.dynamics,
                  "finetune_steps": finetune.total_chunks * finetune.steps_per_chunk}
    return {"version": VERSION, "algorithm": agent.name, "env": env_spec or {},
            "env_config": rundir.to_json(getattr(env, "config", None)),
            "run": {"seed": seed, "seeds": seeds, **stage2, **rundir.to_json(run_options or {})}}


def train_spec(spec: RunSpec, run_dir: str | Path, resume: bool = False, progress: bool = True) -> dict:
    """Train the run `spec` describes in `run_dir` (`resume`: from its latest checkpoint there, whose
    spec `spec` should be: `RunSpec.load(run_dir)`); return the held-out evaluation summary."""
    built = build(spec)
    run = spec.run
    init_from = None
    if run.init_from and not resume:
        try:
            parent = RunSpec.load(run.init_from)
        except rundir.RunError as error:
            raise rundir.RunError(f"--init-from: {error}") from None
        if parent.algorithm != spec.algorithm:
            raise rundir.RunError(f"run dir {run.init_from} holds a {parent.algorithm!r} run, not "
                                  f"{spec.algorithm!r}; choose another --init-from directory")
        init_from = load_parent(make_agent(parent.algorithm, NavEnv(parent.env_config), parent.learner),
                                run.init_from, run.seeds)
    return train(built.agent, spec=spec, seed=run.seed, seeds=run.seeds, run_dir=run_dir, resume=resume,
                 eval_episodes=run.eval_episodes, checkpoint_every=run.checkpoint_every,
                 validation_episodes=run.validation_episodes, validate_every=run.validate_every,
                 save_buffer=run.save_buffer, progress=progress, finetune=built.finetune, init_from=init_from,
                 eval_dynamics=tuple(run.eval_dynamics), keep_optimiser=run.keep_optimiser)


def train(agent: Agent, **options) -> dict:
    """Train `agent` to the end (or until Ctrl-C), checkpoint, evaluate; return the evaluation summary.

    `seeds` learners train side by side in one program (seed values seed, seed+1, ...). With
    `validation_episodes`, each seed's policy is scored every `validate_every` env steps (0: every
    chunk) on validation worlds (a key stream disjoint from training's and the held-out one's);
    the best-scoring policy so far is what checkpoints' `policy` item holds, what inference loads
    and what the final held-out evaluation reports.

    `finetune` is a second stage: the same learner on another env (same steps per chunk), trained
    for its own `total_chunks` after `agent`'s, starting from what `agent` learned and its replay.
    `init_from` is a parent run (`load_parent`) whose learned part and kept policy replace the
    fresh networks at the start (its optimisers too with `keep_optimiser`). `eval_dynamics` adds
    dynamics the kept policy is also evaluated on at the end.

    The run directory is locked while training (`navjax.training.rundir.lock`).
    """
    with contextlib.ExitStack() as cleanup:  # holds the run directory's lock while training
        return _train(agent, cleanup, **options)


def _train(agent: Agent, cleanup: contextlib.ExitStack, *, seed: int = 0, seeds: int = 1,
           run_dir: str | Path | None = None, resume: bool = False,
           eval_episodes: int = 1000, checkpoint_every: int = 0, save_buffer: bool = True, progress: bool = True,
           validation_episodes: int = 0, validate_every: int = 0, env_spec: dict | None = None,
           finetune: Agent | None = None, init_from: ParentRun | None = None, keep_optimiser: bool = False,
           eval_dynamics: tuple[str, ...] = (), run_options: dict | None = None, spec: RunSpec | None = None) -> dict:
    from tqdm import tqdm

    timeline, begun = Timeline(), time.time()
    env = navjax_env(agent)
    if env is None and (eval_episodes or validation_episodes):
        print("evaluation skipped: held-out worlds need a navjax env")
        eval_episodes = validation_episodes = 0
    run_dir = Path(run_dir) if run_dir else None
    header = run_header(agent, spec, seed, seeds, env_spec, run_options, finetune)
    first_chunks = agent.total_chunks
    total_chunks = first_chunks + (finetune.total_chunks if finetune else 0)
    if finetune is not None:
        if finetune.steps_per_chunk != agent.steps_per_chunk or navjax_env(finetune) is None:
            raise rundir.RunError("finetune: the second stage needs a navjax env and the same env steps per chunk")
        check_learned_fits(finetune, agent.learned(agent.state_shape), "finetune")
    saved = start_run_dir(run_dir, agent, resume, header, cleanup)
    program = Program(agent, seeds)
    run = Run(program=program, state=program.init(seed), chunk=0, selections=[Selection() for _ in range(seeds)],
              seeds=program.seed_values(seed))
    if init_from is not None:
        if init_from.seeds != seeds:
            raise rundir.RunError(f"--init-from: the parent was loaded for {init_from.seeds} seed(s), this run has {seeds}")
        run.state = program.place(start_from_parent(agent, run.state, init_from, keep_optimiser))
    mngr = ckpt.manager(run_dir) if run_dir is not None else None
    if saved is not None:
        latest = mngr.latest_step()
        if finetune is not None and latest is not None and latest >= first_chunks * agent.steps_per_chunk:
            switch_stage(run, finetune, seed)
        run = restore(run, mngr, run_dir, save_buffer)
        env = navjax_env(run.program.agent) or env
    log = (MetricsLog(run_dir, run.env_steps if saved else None, tag_seeds=seeds > 1)
           if run_dir is not None and is_writer() else None)
    validate_chunks = max(1, validate_every // agent.steps_per_chunk) if validate_every else 1
    save_chunks = max(1, checkpoint_every // agent.steps_per_chunk) if checkpoint_every else 0

    interrupted = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(True))
    total = total_chunks * agent.steps_per_chunk
    timeline.add("setup", stage_name(agent), begun)
    bar = tqdm(total=total, initial=run.env_steps, unit="step", unit_scale=True,
               disable=not progress or not is_writer(), dynamic_ncols=True)
    start = time.time()
    try:
        while run.chunk < total_chunks and not interrupted:
            if finetune is not None and run.chunk == first_chunks and run.program.agent is agent:
                with timeline.span("switch", stage_name(finetune)):
                    switch_stage(run, finetune, seed)
                env = navjax_env(finetune)
                bar.write(f"stage 2 at {run.env_steps:,} env steps: fine-tuning on {env.config.dynamics} dynamics")
            stage = stage_name(run.program.agent)
            tick = time.time()
            with timeline.span("train", stage):
                run.state, metrics = run.program.train_chunk(run.state)
                metrics = jax.device_get(metrics)
            run.chunk += 1
            rate = seeds * agent.steps_per_chunk / (time.time() - tick)
            rows = chunk_rows(metrics, run.env_steps, time.time() - start, rate, run.seeds)
            if validation_episodes:
                due = run.chunk % validate_chunks == 0 or run.chunk in (first_chunks, total_chunks)
                with timeline.span("validate", stage):
                    scores = validate(run, env, validation_episodes, seed) if due else [float("nan")] * seeds
                for row, score in zip(rows, scores):
                    row["validation_success"] = score
            if log:
                log.write(rows)
            bar.update(agent.steps_per_chunk)
            bar.set_postfix({"steps/s": f"{rate:,.0f}", "success": f"{rows[0]['episode_success']:.2f}",
                             "return": f"{rows[0]['episode_return']:.1f}"}, refresh=False)
            if save_chunks and run.chunk % save_chunks == 0 and run.chunk < total_chunks:
                with timeline.span("checkpoint", stage):
                    save(run, mngr, header, save_buffer)
    finally:
        bar.close()
        signal.signal(signal.SIGINT, previous)
    stage = stage_name(run.program.agent)
    with timeline.span("checkpoint", stage):
        save(run, mngr, header, save_buffer)
    if log:
        log.close()
    summary = {}
    if interrupted:
        print(f"interrupted at {run.env_steps} steps; checkpoint saved, continue with --resume")
    elif eval_episodes > 0:
        env = navjax_env(run.program.agent)
        with timeline.span("evaluate", stage):
            summary = final_evaluation(run, evaluation_envs(env, eval_dynamics), eval_episodes, seed,
                                       time.time() - start, batch=validation_episodes or None)
        if run_dir is not None and is_writer():
            (run_dir / "eval.json").write_text(json.dumps(summary, indent=2))
    if run_dir is not None and is_writer():
        timeline.write(run_dir)
    return summary

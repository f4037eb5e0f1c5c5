"""A run's logs: `metrics.csv` and TensorBoard scalars (one row per chunk and seed), and
`timeline.json` (where the wall time went)."""

from __future__ import annotations

import contextlib
import csv
import json
import time
from pathlib import Path

import numpy as np

from navjax.agents.base import EPISODE_SUMS


def chunk_rows(metrics: dict, env_steps: int, elapsed: float, steps_per_second: float,
               seeds: list[int]) -> list[dict[str, float]]:
    """One row per seed from a chunk's metrics (host arrays; a leading seed axis when stacked)."""
    rows = []
    for i, seed in enumerate(seeds):
        values = {k: float(np.reshape(v, (-1,))[i] if np.ndim(v) else v) for k, v in metrics.items()}
        episodes = values.pop("episodes")
        row = {"env_steps": env_steps, "seed": seed, "wall_time": round(elapsed, 3),
               "steps_per_second": round(steps_per_second, 1), "episodes": episodes}
        for key in EPISODE_SUMS[1:]:
            value = values.pop(key)
            row[f"episode_{key}"] = value / episodes if episodes else float("nan")
        rows.append({**row, **values})
    return rows


class MetricsLog:
    """metrics.csv plus TensorBoard scalars (tagged `seed_S/...` when several seeds train)."""

    def __init__(self, run_dir: Path, resume_step: int | None, tag_seeds: bool):
        self.path = run_dir / "metrics.csv"
        self.fields: list[str] | None = None
        self.tag_seeds = tag_seeds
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

    def write(self, rows: list[dict[str, float]]) -> None:
        if self.fields is None:
            self.fields = list(rows[0].keys())
            with self.path.open("w", newline="") as f:
                csv.DictWriter(f, self.fields).writeheader()
        with self.path.open("a", newline="") as f:
            csv.DictWriter(f, self.fields, extrasaction="ignore").writerows(rows)
        for row in rows:
            prefix = f"seed_{row['seed']}/" if self.tag_seeds else ""
            for key, value in row.items():
                if key not in ("env_steps", "seed") and value == value:  # NaN: nothing to log this chunk
                    self.tb.add_scalar(prefix + key, value, int(row["env_steps"]))
        self.tb.flush()

    def close(self) -> None:
        self.tb.close()


class Timeline:
    """Wall-clock spans of a run's phases (`setup`, `train`, `validate`, `switch`, `checkpoint`,
    `evaluate`), each tagged with the stage's dynamics; `timeline.json` holds them in Unix seconds,
    so that they line up with other clocks (JAX's compile events, a benchmark's process)."""

    def __init__(self):
        self.spans: list[dict] = []

    def add(self, phase: str, stage: str, start: float) -> None:
        """A span from `start` (`time.time()`) to now."""
        self.spans.append({"phase": phase, "stage": stage, "start": round(start, 3), "end": round(time.time(), 3)})

    @contextlib.contextmanager
    def span(self, phase: str, stage: str):
        start = time.time()
        try:
            yield
        finally:
            self.add(phase, stage, start)

    def seconds(self) -> dict[str, float]:
        """Total seconds per `stage/phase`."""
        totals: dict[str, float] = {}
        for s in self.spans:
            key = f"{s['stage']}/{s['phase']}"
            totals[key] = round(totals.get(key, 0.0) + s["end"] - s["start"], 3)
        return totals

    def write(self, run_dir: Path) -> None:
        (run_dir / "timeline.json").write_text(json.dumps({"seconds": self.seconds(), "spans": self.spans},
                                                          indent=1))

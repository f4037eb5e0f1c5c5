"""`benchmarks/reproduce_papers.py --quick`: every paper's table is written from real runs, with
three seeds per learner row, 95 % intervals that hold their mean, the paper's number beside ours
and the wall time; a second call reuses the cached rows; bad flags fail with one line."""

from __future__ import annotations

import importlib.util
import json
import math
import re
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def load_script():
    spec = importlib.util.spec_from_file_location("reproduce_papers", ROOT / "benchmarks" / "reproduce_papers.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses resolve their annotations through sys.modules
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    script = load_script()
    base = tmp_path_factory.mktemp("reproduce")
    args = ["--quick", "--out", str(base / "results"), "--runs", str(base / "runs")]
    summary = script.main(args)
    return script, base, args, summary


def test_quick_writes_every_paper_table_from_its_rows(quick):
    script, base, _, summary = quick
    results = base / "results"
    assert sorted(p.name for p in results.glob("paper*.md")) == [f"paper{p}.md" for p in sorted(script.PAPERS)]
    quick_rows = [r for r in script.rows() if r.quick]
    assert sorted(summary["rows"]) == sorted(r.id for r in quick_rows)
    for row in quick_rows:
        entry = summary["rows"][row.id]
        assert entry["seconds"] > 0
        if row.kind == "grid":
            continue
        success = entry["success"]
        values = success["values"]
        assert len(values) == 3  # three seeds (learners) or evaluation seeds (planners)
        # the mean and the Student-t 95 % interval over 3 seeds (t_0.975 with 2 dof = 4.302653), clipped to [0, 1]
        half = 4.302653 * np.std(values, ddof=1) / math.sqrt(3)
        assert success["mean"] == pytest.approx(np.mean(values))
        assert success["low"] == pytest.approx(max(0.0, np.mean(values) - half), abs=1e-6)
        assert success["high"] == pytest.approx(min(1.0, np.mean(values) + half), abs=1e-6)
    # A* on the true map of a static world reaches every goal.
    assert summary["rows"]["000-env1-astar"]["success"]["values"] == [1.0, 1.0, 1.0]
    assert json.loads((results / "reproduce.json").read_text())["rows"].keys() == summary["rows"].keys()


def test_tables_put_the_paper_beside_ours(quick):
    script, base, _, _ = quick
    results = base / "results"
    paper004 = (results / "paper004.md").read_text()
    ddpg = next(line for line in paper004.splitlines() if line.startswith("| static") and "DDPG" in line)
    cells = [c.strip() for c in ddpg.strip("|").split("|")]
    assert cells[4] == "trained 36 h on a GTX 1050 (no success rate reported)"  # what paper 004 reports, beside ours
    assert len(cells[3].split(" / ")) == 3 and re.fullmatch(r"\d+ s|[\d.]+ min", cells[5])
    paper000 = (results / "paper000.md").read_text()
    astar = next(line for line in paper000.splitlines() if line.startswith("| Env1") and "A*" in line)
    assert [c.strip() for c in astar.strip("|").split("|")][4] == script.PAPER000[("env1", "astar")]  # 100.0
    # paper 000's own setting heads its table, with the paper's five metrics beside ours
    setting, navjax_setting = paper000.split("## navjax's settings")
    assert setting.index("## The paper's setting") < setting.index("A* (seen map, re-planned)")
    metrics = next(line for line in setting.splitlines() if line.startswith("| Env2") and "seen map" in line
                   and line.count("/") >= 5)
    sr = [c.strip() for c in metrics.strip("|").split("|")][2]
    assert re.fullmatch(r"\d+\.\d / -", sr)  # ours / the paper's (which has no such row)
    assert "a local planner fed a global route" in navjax_setting and "| Env1 (`cylinders`) |" in navjax_setting
    paper001 = (results / "paper001.md").read_text()
    target_rows = [line for line in paper001.splitlines() if re.match(r"\| \d+ \| \[", line)]
    assert len(target_rows) == 11  # paper 001's eleven targets
    assert "| 209 of 260" in paper001  # TD3's total in the paper's Table 3 (10 trials at [0.5, 0], 25 elsewhere)
    paper002 = (results / "paper002.md").read_text()
    t1 = [line for line in paper002.splitlines() if line.startswith("| T1 |")]
    grid_rows = [line for line in t1 if line.count("|") == 12]  # path lengths
    timing_rows = [line for line in t1 if line.count("|") == 10]  # one run timed alone beside the paper's
    assert len(grid_rows) == 3 and len(timing_rows) == 3
    import grid_table  # on the path the script put benchmarks/ on

    for line, paper in zip(timing_rows, [r for r in grid_table.PAPER if r[0] == "T1"]):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert all(re.fullmatch(r"\d+\.\d\d s", c) for c in cells[3:])
        assert float(cells[7][:-2]) > 0 and cells[8] == f"{paper[3]['dqn'][1]:.2f} s"  # DQN ours, paper 002's
    for line in grid_rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        bfs = int(cells[4])
        assert bfs >= 18  # start and goal at opposite corners of 10 x 10: at least 18 moves
        assert cells[5].startswith(f"{bfs} (") and cells[7].startswith(f"{bfs} (")  # SARSA, Q-learning optimal
    paper003 = (results / "paper003.md").read_text()
    assert "no success rate reported" in paper003


def test_a_second_call_reuses_the_cached_rows(quick):
    script, base, args, summary = quick
    start = time.perf_counter()
    again = script.main(args + ["--papers", "000", "004"])
    assert time.perf_counter() - start < 20  # no training: the cached records are read back
    for row_id, entry in again["rows"].items():
        assert entry["seconds"] == summary["rows"][row_id]["seconds"]


def test_bad_flags_fail_with_one_line(capsys):
    script = load_script()
    for argv, message in ((["--papers", "009"], "--papers 009: unknown"), (["--seeds", "2"], "--seeds=2"),
                          (["--rows", "nothing-*"], "no row")):
        with pytest.raises(SystemExit):
            script.main(argv + ["--list"])
        assert message in capsys.readouterr().err


def test_a_transfer_row_starts_from_its_parent_and_is_rerun_when_the_parent_is(tmp_path, capsys):
    script = load_script()
    script.main(["--papers", "003", "--rows", "003-transfer-*", "--list"])
    listed = capsys.readouterr().out.splitlines()
    assert len(listed) == 4 and all(f"--init-from RUNS/{line.split()[0].replace('transfer', 'empty')}" in line
                                   for line in listed)
    out = ["--runs", str(tmp_path / "runs"), "--out", str(tmp_path)]
    with pytest.raises(SystemExit, match="starts from row 003-empty-ddpg-r1, which has not run"):
        script.main(["--papers", "003", "--rows", "003-transfer-ddpg-r1", *out])
    # A cached transfer record holds for the parent run it started from, and not once that is rerun.
    row = next(r for r in script.rows() if r.id == "003-transfer-ddpg-r1")
    records, runs = tmp_path / "rows", tmp_path / "runs"
    parent = records / "003-empty-ddpg-r1.json"
    parent.write_text(json.dumps({"seconds": 60.0}))
    argv = [f"train/{row.algorithm}.py", *script.argv_of(script.train_flags(row, 3, False, Path("RUNS")))]
    key = {"argv": argv, "per_target": 0, "init_from": script.INIT_FROM, "parent_seconds": 60.0}
    (records / f"{row.id}.json").write_text(json.dumps({"key": {**key, "init_from": "seed 0's latest state"}}))
    assert script.run_train(row, 3, False, runs, records, fresh=False, execute=False) is None  # made before the fix
    (records / f"{row.id}.json").write_text(json.dumps({"key": key, "seconds": 1.0}))
    assert script.run_train(row, 3, False, runs, records, fresh=False, execute=False)["seconds"] == 1.0
    capsys.readouterr()
    script.main(["--papers", "003", "--rows", "003-*-ddpg-r1", "--list", *out])  # with the record's wall time
    listed = {line.split()[0]: line.split()[1:3] for line in capsys.readouterr().out.splitlines()}
    assert listed["003-transfer-ddpg-r1"] == ["1", "s"] and listed["003-paper-env1-ddpg-r1"] == ["not", "run"]
    # The record names no machine's paths, so it holds wherever the checkout is.
    assert script.run_train(row, 3, False, tmp_path / "elsewhere", records, fresh=False,
                            execute=False)["seconds"] == 1.0
    parent.write_text(json.dumps({"seconds": 61.0}))
    assert script.run_train(row, 3, False, runs, records, fresh=False, execute=False) is None
    # A parent recorded in a clone whose run directory (the checkpoint) is not here: refused, in one line.
    with pytest.raises(SystemExit, match=r"003-empty-ddpg-r1's checkpoint, but .* is not on this machine"):
        script.run_train(row, 3, False, runs, records, fresh=False)

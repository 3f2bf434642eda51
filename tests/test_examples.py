"""The scripts in examples/ run end to end with tiny budgets and print what they promise."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
TINY = ["--steps", "256", "--num-envs", "16", "--num-steps", "16"]
# Four gates, about 30 m a lap: the planners solve it in seconds (as in test_planning_commands).
TINY_TRACK = """\
name: tiny
closed: true
thrust_to_weight: 3.3
start: {position: [-3.0, -1.0, 2.0]}
gates:
  - {position: [0.0, 0.0, 2.0], yaw_deg: 17.2}
  - {position: [6.0, 2.0, 3.0], yaw_deg: 68.8}
  - {position: [8.0, 9.0, 2.0], yaw_deg: 143.2}
  - {position: [1.0, 10.0, 4.0], yaw_deg: -149.0}
"""


def run_example(name, *args, cwd):
    """Run examples/<name> with this interpreter and the tests' compile cache; returns the process."""
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": os.environ.get("DRONERACING_JAX_CACHE", str(ROOT / ".jax_cache")),
           "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0.5"}
    return subprocess.run([sys.executable, str(ROOT / "examples" / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)


def columns(path):
    with open(path, newline="") as f:
        return next(csv.reader(f))


@pytest.mark.slow
def test_train_own_track_writes_the_track_trains_and_evaluates(tmp_path):
    out = tmp_path / "run"
    proc = run_example("train_own_track.py", "--out", str(out), "--eval-laps", "1", *TINY, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "evaluation:" in proc.stdout and "trained on" in proc.stdout
    for name in ("own_track.yaml", "metrics.csv", "evals.csv", "summary.json", "trajectory.csv", "last.msgpack"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["method"] == "ppo" and summary["track_arg"].endswith("own_track.yaml")
    assert summary["track"] == "own_track"  # results key a track by the name its file gives


@pytest.mark.slow
def test_add_reward_term_logs_and_prints_the_term(tmp_path):
    out = tmp_path / "run"
    proc = run_example("add_reward_term.py", "--out", str(out), *TINY, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "reward/low_altitude" in columns(out / "metrics.csv")
    line = next(ln for ln in proc.stdout.splitlines() if ln.startswith("reward/low_altitude: mean"))
    assert float(line.split()[2]) <= 0.0  # a penalty: weight 0.5 times a term that is never positive


@pytest.mark.slow
def test_compare_with_planners_prints_the_table(tmp_path):
    (tmp_path / "tiny.yaml").write_text(TINY_TRACK)
    out = tmp_path / "cmp"
    proc = run_example("compare_with_planners.py", "--track", "tiny.yaml", "--out", str(out), "--laps", "1", *TINY,
                       cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {ln.split("|")[1].strip(): ln for ln in proc.stdout.splitlines() if ln.startswith("| ")}
    assert {"time-optimal", "min-snap", "ppo"} <= set(rows)
    assert "(1.000)" in rows["time-optimal"]  # the reference's own ratio
    for name in ("comparison.md", "comparison.json", "time-optimal/summary.json", "min-snap/summary.json",
                 "ppo/summary.json"):
        assert (out / name).exists(), name


def test_a_bad_track_file_is_one_line_and_exit_status_2(tmp_path):
    (tmp_path / "bad.yaml").write_text(TINY_TRACK.replace("[6.0, 2.0, 3.0]", "[6.0, 2.0]"))
    proc = run_example("train_own_track.py", "--track", "bad.yaml", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.yaml" in lines[0] and "gate 2" in lines[0] and "position" in lines[0], lines
    assert not (tmp_path / "run" / "metrics.csv").exists()
    proc = run_example("add_reward_term.py", "--steps", "0", "--out", str(tmp_path / "run2"), cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "steps must be an integer in [1, " in lines[0], lines

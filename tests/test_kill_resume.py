"""A training run killed with SIGKILL at random moments resumes, loses at most the work since its last
checkpoint, and ends exactly where an uninterrupted run ends."""

import csv
import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig
from droneracing.learning.train import make_train

OPTIONS = {"num_envs": 16, "num_steps": 8, "num_minibatches": 2, "num_epochs": 1, "hidden": (16, 16),
           "eval_every": 1, "eval_laps": 1, "eval_max_lap_s": 1.0, "num_devices": 1}
TOTAL = 16 * 8 * 16  # 16 updates, a checkpoint after each


def _argv(out: Path) -> list[str]:
    opts = [x for k, v in OPTIONS.items() for x in (f"--{k.replace('_', '-')}", ",".join(map(str, v))
                                                      if isinstance(v, tuple) else str(v))]
    return [sys.executable, "-m", "droneracing", "train", "--track", "split_s", "--out", str(out), "--quiet",
            "--no-evaluate", "--total-steps", str(TOTAL), "--resume", *opts]


def _start(out: Path) -> subprocess.Popen:
    # The environment carries the suite's compilation cache and XLA flags (conftest.py).
    return subprocess.Popen(_argv(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _state(out: Path):
    template = jax.eval_shape(make_train(PPOConfig(**OPTIONS, total_steps=TOTAL)).init, jax.random.PRNGKey(0))
    template = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), template)
    return ckpt.load_state(out, template), ckpt.load_meta(out)


def _checkpointed(out: Path) -> int:
    """Steps of the last checkpoint, from its readable copy (0 before the first)."""
    try:
        return json.loads((out / "checkpoint.json").read_text())["steps"]
    except (OSError, ValueError, KeyError):
        return 0


def _steps_column(path: Path) -> list[int]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert all(None not in r.values() and None not in r for r in rows), "a row cut short"
    return [int(r["steps"]) for r in rows]


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume(tmp_path):
    rng = random.Random(0)
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    done = _start(straight)
    assert done.wait(timeout=600) == 0, done.stderr.read()

    last = 0
    for attempt, sig in enumerate([signal.SIGKILL, signal.SIGINT, signal.SIGKILL]):
        proc = _start(killed)
        if attempt == 0:  # once during start-up, before any checkpoint
            time.sleep(rng.uniform(0.5, 3.0))
        else:  # else once it has checkpointed beyond the last kill, at a random moment of an update
            t0 = time.time()
            while _checkpointed(killed) <= last and time.time() - t0 < 300 and proc.poll() is None:
                time.sleep(0.02)
            time.sleep(rng.uniform(0.0, 0.3))
        proc.send_signal(sig)
        assert proc.wait() in (-signal.SIGKILL, 0, 130), proc.stderr.read()
        if (killed / ckpt.CHECKPOINT).exists():
            state, meta = _state(killed)  # whole, and state and bookkeeping from the same update
            assert int(state.steps) == meta["steps"] >= last
            last = int(state.steps)
    assert last > 16 * 8, "the kills did not land after several checkpoints"

    proc = _start(killed)
    assert proc.wait(timeout=600) == 0, proc.stderr.read()
    (a, meta_a), (b, meta_b) = _state(straight), _state(killed)
    assert int(b.steps) == int(a.steps) == meta_a["steps"] == meta_b["steps"] == TOTAL
    for x, y in zip(jax.tree.leaves(a.net_params), jax.tree.leaves(b.net_params)):
        np.testing.assert_array_equal(x, y)  # resumed exactly: the kills cost time, not results
    for name in ("metrics.csv", "evals.csv"):
        steps = _steps_column(killed / name)
        assert steps == _steps_column(straight / name) == list(range(16 * 8, TOTAL + 1, 16 * 8)), name
    assert not list(killed.glob(".*.tmp")), "temporary files left behind"


def test_an_interrupted_run_waits_for_its_tensorboard_writer_only_so_long():
    import threading

    from droneracing.learning.loop import _close_writer

    release, closed = threading.Event(), []

    class Stuck:  # a writer whose logging thread never saw its stop signal
        def close(self):
            release.wait()

    class Writer:
        def close(self):
            closed.append(True)

    t0 = time.time()
    _close_writer(Stuck(), timeout_s=0.2)
    assert time.time() - t0 < 5.0
    release.set()
    _close_writer(Writer(), timeout_s=None)
    assert closed == [True]


def test_a_resumed_runs_progress_bar_counts_from_where_it_stands(tmp_path, capsys):
    from droneracing.learning.loop import run_training
    cfg = PPOConfig(**OPTIONS, total_steps=4 * 16 * 8)
    run_training(cfg, tmp_path, steps=2 * cfg.batch_size, quiet=True)
    capsys.readouterr()
    run_training(cfg, tmp_path, resume=True)  # on to the config's total
    bar = capsys.readouterr().err
    assert f"{2 * cfg.batch_size}/{cfg.total_steps} steps" in bar  # it starts at the checkpoint's steps
    assert f"{cfg.total_steps}/{cfg.total_steps} steps" in bar and f"0/{cfg.total_steps}" not in bar


SNAPSHOT_CFG = PPOConfig(**OPTIONS, total_steps=4 * 16 * 8)
HALF = 2 * SNAPSHOT_CFG.batch_size


@pytest.fixture(scope="module")
def snapshotted(tmp_path_factory):
    """A run of 4 updates that kept a snapshot at the first checkpoint past 2 updates less one step."""
    from droneracing.learning.loop import run_training
    run = tmp_path_factory.mktemp("snapshotted") / "run"
    run_training(SNAPSHOT_CFG, run, quiet=True, snapshots=(HALF - 1,))
    return run


def _branch(snapshotted: Path, to: Path, cfg: PPOConfig) -> Path:
    import shutil

    from droneracing.learning.loop import SNAPSHOTS, run_training
    shutil.copytree(snapshotted / SNAPSHOTS / str(HALF), to)
    run_training(cfg, to, resume=True, quiet=True)
    return to


def test_a_snapshot_is_a_run_directory_whose_resume_ends_where_the_run_ends(snapshotted, tmp_path):
    from droneracing.learning.loop import SNAPSHOTS
    snapshot = snapshotted / SNAPSHOTS / str(HALF)
    assert sorted(p.name for p in (snapshotted / SNAPSHOTS).iterdir()) == [snapshot.name]  # no partial copy left
    assert _checkpointed(snapshot) == HALF and not (snapshot / "tb").exists()
    assert _steps_column(snapshot / "metrics.csv") == [SNAPSHOT_CFG.batch_size, HALF]
    branch = _branch(snapshotted, tmp_path / "branch", SNAPSHOT_CFG)
    (a, meta_a), (b, meta_b) = _state(snapshotted), _state(branch)
    assert _steps_column(branch / "metrics.csv") == _steps_column(snapshotted / "metrics.csv")
    assert meta_b["steps"] == meta_a["steps"] == SNAPSHOT_CFG.total_steps
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_a_run_resumed_past_a_snapshots_step_without_it_keeps_the_checkpoint_it_resumes_from(tmp_path):
    from droneracing.learning.loop import SNAPSHOTS, run_training
    run_training(SNAPSHOT_CFG, tmp_path, steps=HALF, quiet=True)  # as if killed before it copied
    run_training(SNAPSHOT_CFG, tmp_path, resume=True, quiet=True, snapshots=(HALF - 1, HALF + 1))
    kept = {int(p.name): _checkpointed(p) for p in (tmp_path / SNAPSHOTS).iterdir()}
    assert kept == {HALF: HALF, HALF + SNAPSHOT_CFG.batch_size: HALF + SNAPSHOT_CFG.batch_size}


def test_a_branch_with_a_schedule_moving_at_its_snapshot_is_a_run_with_it_from_the_start(snapshotted, tmp_path):
    import dataclasses

    from droneracing.learning.loop import run_training
    from droneracing.learning.schedule import Schedule
    moved = dataclasses.replace(SNAPSHOT_CFG, gamma=Schedule(SNAPSHOT_CFG.gamma.start, 0.9, HALF, HALF))
    run_training(moved, tmp_path / "scratch", quiet=True)
    branch = _branch(snapshotted, tmp_path / "branch", moved)
    (a, _), (b, _), (c, _) = _state(tmp_path / "scratch"), _state(branch), _state(snapshotted)

    def largest(x, y):
        return max(float(np.max(np.abs(np.asarray(x, float) - np.asarray(y, float)), initial=0.0))
                   for x, y in zip(jax.tree.leaves(x), jax.tree.leaves(y)))
    # Equal up to rounding (the two programs compute the same discount differently before the snapshot),
    # and far from the run that kept its discount.
    assert largest(a.net_params, b.net_params) < 1e-5 and largest(a.net_params, c.net_params) > 1e-4

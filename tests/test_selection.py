"""The policy a fixed-track run keeps is chosen on held-out starts, never on the test race from the
track's start; the test race is flown and logged beside it."""

import csv
import math

import numpy as np
from tiny import TINY

from droneracing.core.track import get_track
from droneracing.learning.loop import run_training
from droneracing.learning.report import START_NOISE_M, START_NOISE_YAW, validation_starts


def test_validation_starts_are_fixed_held_out_and_near_the_start():
    track, _ = get_track("split_s")
    a, b = validation_starts(track, 8), validation_starts(track, 8)
    np.testing.assert_array_equal(a.start_pos, b.start_pos)  # the same set for every evaluation
    offset = np.asarray(a.start_pos) - np.asarray(track.start_pos)
    assert np.all(np.abs(offset) <= START_NOISE_M + 1e-6)
    assert np.all(np.linalg.norm(offset, axis=1) > 1e-3)  # none of them is the test's start
    turn = np.asarray(a.start_yaw) - float(track.start_yaw)
    assert np.all(np.abs(turn) <= START_NOISE_YAW + 1e-6)
    np.testing.assert_array_equal(a.pos[3], track.pos)  # the gates are the track's


def test_the_kept_policy_is_the_best_validation_not_the_best_test(tmp_path):
    meta = run_training(TINY, tmp_path / "run", steps=3 * TINY.batch_size, quiet=True)
    with open(tmp_path / "run" / "evals.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 and all(r["validation_crash_ratio"] != "" for r in rows)

    def rank(r):  # report.better_validation: the lowest crash ratio, then the fastest lap; the first of ties
        lap = r["validation_lap_time_s"]
        return float(r["validation_crash_ratio"]), float(lap) if lap else math.inf
    best = min(range(len(rows)), key=lambda i: (rank(rows[i]), i))
    assert meta["best_steps"] == int(rows[best]["steps"])
    assert meta["best_validation"]["crash_ratio"] == float(rows[best]["validation_crash_ratio"])

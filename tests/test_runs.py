"""The Run object: a trained run loaded in one line and raced on its own track or a new one."""

import dataclasses

import numpy as np
from tiny import TINY

from droneracing.core.track import TRACK_DIR, get_track
from droneracing.learning.loop import run_training
from droneracing.runs.evaluation import evaluate_run
from droneracing.runs.run import Run


def test_load_a_run_and_evaluate_it_on_its_own_track_and_a_new_track_file(tmp_path):
    run_training(TINY, tmp_path / "run", steps=TINY.batch_size, quiet=True)
    # The newcomer's walk: three lines.
    run = Run.load(tmp_path / "run")
    own = run.evaluate(laps=2)
    other = run.evaluate(track=TRACK_DIR / "alphapilot.yaml", laps=2)
    written = evaluate_run(tmp_path / "run", laps=2)  # the CLI's evaluation of the same policy
    assert {k: own[k] for k in ("duration_s", "gates_passed", "crashed")} == \
        {k: written[k] for k in ("duration_s", "gates_passed", "crashed")}
    assert run.policy_file == written["policy_file"]
    alpha, _ = get_track("alphapilot")
    assert other == run.evaluate(track=alpha, laps=2)  # a file or a Track: the same race
    np.testing.assert_array_equal(run.track.pos, get_track("split_s")[0].pos)
    assert dataclasses.replace(run.config).track == "split_s"

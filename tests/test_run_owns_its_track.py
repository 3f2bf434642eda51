"""A run directory owns its track: evaluating a trained run reads RUN/track.yaml, so editing, moving
or deleting the track file it was trained on changes nothing."""

import dataclasses
import json

import pytest
from tiny import TINY

from droneracing.core.track import TRACK_DIR
from droneracing.learning.loop import run_training
from droneracing.runs.evaluation import evaluate_run


@pytest.mark.slow
def test_an_edited_or_deleted_track_file_does_not_change_evaluate_run(tmp_path):
    track_file = tmp_path / "mine.yaml"
    track_file.write_text((TRACK_DIR / "split_s.yaml").read_text())
    cfg = dataclasses.replace(TINY, track=str(track_file))
    run = tmp_path / "run"
    run_training(cfg, run, steps=2 * TINY.batch_size, quiet=True)
    before = evaluate_run(run, laps=2)
    # Gates turned (a valid edit), then the file made invalid, then deleted: the run flies the track
    # it was trained on each time.
    text = track_file.read_text()
    track_file.write_text(text.replace("yaw_deg: 0.0}", "yaw_deg: 90.0}").replace("[-0.9, -1.27, 3.48]", "[3, 3, 3]"))
    after_edit = evaluate_run(run, laps=2)
    track_file.write_text(text.replace("[-0.9, -1.27, 3.48]", "[-0.9, -1.27]"))
    after_break = evaluate_run(run, laps=2)
    track_file.unlink()
    after_delete = evaluate_run(run, laps=2)
    keys = ("duration_s", "gates_passed", "crashed", "split_times_s", "min_clearance_m")
    assert [before[k] for k in keys] == [after_edit[k] for k in keys] == [after_break[k] for k in keys] \
        == [after_delete[k] for k in keys]
    assert json.loads((run / "summary.json").read_text())["duration_s"] == before["duration_s"]


def test_a_run_directory_another_process_writes_is_refused(tmp_path):
    import pytest
    from filelock import FileLock

    from droneracing.core.validation import InputError
    from droneracing.learning.loop import LOCK
    run = tmp_path / "run"
    run.mkdir()
    with FileLock(run / LOCK):  # as a training process holds it
        with pytest.raises(InputError, match="another process is training this run directory"):
            run_training(TINY, run, steps=TINY.batch_size, quiet=True)
    assert not (run / "config.json").exists()  # nothing was written
    run_training(TINY, run, steps=TINY.batch_size, quiet=True)  # free again
    assert (run / "config.json").exists()


def test_a_csv_log_keeps_every_column_a_later_row_adds(tmp_path):
    import csv

    from droneracing.learning.loop import CsvLog
    log = CsvLog(tmp_path / "metrics.csv")
    log.write({"steps": 1, "a": 1.0})
    resumed = CsvLog(tmp_path / "metrics.csv")  # a resumed run whose code logs one more column
    resumed.write({"steps": 2, "a": 2.0, "b": 3.0})
    with open(tmp_path / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows == [{"steps": "1", "a": "1.0", "b": ""}, {"steps": "2", "a": "2.0", "b": "3.0"}]

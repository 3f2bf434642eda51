"""A process builds equal programs once: a run's trainer programs and the track evaluator's rollout,
and a run trained with programs built before equals one trained with its own."""

import dataclasses

import jax
import numpy as np
from tiny import TINY

from droneracing.core.track import TRACK_DIR
from droneracing.learning import checkpoint as ckpt
from droneracing.learning import loop
from droneracing.learning.loop import run_training
from droneracing.learning.train import make_train


def test_runs_of_one_config_share_its_programs_and_train_as_with_their_own(tmp_path, monkeypatch):
    cfg = dataclasses.replace(TINY, ent_coef=0.0123)  # a config of this test alone
    built = []
    monkeypatch.setattr(loop, "make_train", lambda *a, **k: built.append(a[0]) or make_train(*a, **k))
    run_training(cfg, tmp_path / "a", steps=cfg.batch_size, quiet=True)
    run_training(cfg, tmp_path / "b", seed=1, steps=cfg.batch_size, quiet=True)
    assert len(built) == 1  # the second run took the first one's programs
    moved = tmp_path / "moved.yaml"  # split_s with its first gate 1 m higher: the same shapes, other values
    moved.write_text((TRACK_DIR / "split_s.yaml").read_text().replace("[-0.9, -1.27, 3.48]", "[-0.9, -1.27, 4.48]"))
    run_training(dataclasses.replace(cfg, track=str(moved)), tmp_path / "c", steps=cfg.batch_size, quiet=True)
    assert len(built) == 2  # another track: programs of its own
    copy = tmp_path / "copy.yaml"  # the same track under another name: the same programs
    copy.write_text((TRACK_DIR / "split_s.yaml").read_text())
    run_training(dataclasses.replace(cfg, track=str(copy), init_policy=str(tmp_path / "a" / ckpt.LAST)),
                 tmp_path / "d", steps=cfg.batch_size, quiet=True)
    assert len(built) == 2

    loop._PROGRAMS.clear()
    run_training(cfg, tmp_path / "own", seed=1, steps=cfg.batch_size, quiet=True)
    assert len(built) == 3
    template = make_train(cfg).init(jax.random.PRNGKey(0))
    shared, own = (ckpt.load_state(tmp_path / name, template) for name in ("b", "own"))
    for x, y in zip(jax.tree.leaves(shared), jax.tree.leaves(own)):
        np.testing.assert_array_equal(x, y)
    assert (tmp_path / "b" / "evals.csv").read_text().split("\n")[1].split(",")[1:] == \
        (tmp_path / "own" / "evals.csv").read_text().split("\n")[1].split(",")[1:]  # all but the wall time


def test_evaluations_of_one_setting_share_the_rollout_program(tmp_path):
    from droneracing.learning.report import _track_program
    from droneracing.runs import Run
    run_training(TINY, tmp_path / "run", steps=TINY.batch_size, quiet=True)
    run = Run.load(tmp_path / "run")
    first = run.evaluate(laps=1)
    before = _track_program.cache_info()
    run.evaluate(track="alphapilot", laps=1)  # another track, the same program
    assert run.evaluate(laps=1) == first  # the same race
    after = _track_program.cache_info()
    assert after.hits == before.hits + 2 and after.misses == before.misses

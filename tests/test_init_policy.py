"""A run that starts from another run's policy (config field init_policy)."""

import dataclasses

import jax
import numpy as np
import pytest
from tiny import TINY

from droneracing.core.validation import InputError
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.loop import run_training
from droneracing.learning.train import make_train


def _largest_difference(a, b) -> float:
    return max(float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in zip(jax.tree.leaves(a),
                                                                                   jax.tree.leaves(b)))


@pytest.mark.slow
def test_a_run_starts_from_the_policy_it_names_keeps_a_copy_and_resumes_without_it(tmp_path):
    run_training(TINY, tmp_path / "first", steps=2 * TINY.batch_size, quiet=True)
    source = tmp_path / "first" / ckpt.LAST
    template = make_train(TINY).init(jax.random.PRNGKey(1))
    params, stats = ckpt.load_policy(source, template.net_params, template.stats)

    cfg = dataclasses.replace(TINY, init_policy=str(source))
    fresh = make_train(cfg).init(jax.random.PRNGKey(7))  # the first run started from key 0
    started = ckpt.start_from_policy(fresh, cfg.init_policy, tmp_path)
    assert _largest_difference(started.net_params, params) == 0.0
    assert _largest_difference(started.avg_params, params) == 0.0
    assert _largest_difference(started.stats, stats) == 0.0
    assert _largest_difference(fresh.net_params, params) > 0.05  # random weights are far from trained ones
    assert int(started.steps) == 0 and (tmp_path / ckpt.INIT_POLICY).read_bytes() == source.read_bytes()

    run_training(cfg, tmp_path / "second", steps=TINY.batch_size, quiet=True)
    second = tmp_path / "second"
    assert (second / ckpt.INIT_POLICY).read_bytes() == source.read_bytes()
    loaded, data = ckpt.load_config(second)
    assert loaded.init_policy == str(source) and data["config"]["ppo"]["init_policy"] == str(source)
    assert data["init_policy_file"] == ckpt.INIT_POLICY
    after = ckpt.load_state(second, template)
    assert int(after.steps) == TINY.batch_size  # the step count starts afresh
    assert _largest_difference(after.net_params, params) < 0.02 < _largest_difference(after.net_params,
                                                                                       fresh.net_params)
    source.unlink()  # a resume takes its weights from its own checkpoint, not from init_policy
    run_training(cfg, second, steps=TINY.batch_size, resume=True, quiet=True)
    assert int(ckpt.load_state(second, template).steps) == 2 * TINY.batch_size


def test_a_missing_foreign_or_misfitting_policy_is_one_clear_error(tmp_path):
    with pytest.raises(InputError, match="no such policy file or run directory"):
        ckpt.init_policy_file(str(tmp_path / "nope.msgpack"), "option --init-policy")
    with pytest.raises(InputError, match="without best.msgpack"):
        ckpt.init_policy_file(str(tmp_path), "option --init-policy")
    ts = make_train(TINY).init(jax.random.PRNGKey(0))
    (tmp_path / "text.msgpack").write_text("not a policy")
    with pytest.raises(InputError, match="text.msgpack: unreadable"):
        ckpt.check_init_policy(str(tmp_path / "text.msgpack"), ts)
    ckpt.save_policy(tmp_path / ckpt.BEST, ts.net_params, ts.stats)
    assert ckpt.init_policy_file(str(tmp_path)) == tmp_path / ckpt.BEST  # a run directory: its kept policy
    wider = make_train(dataclasses.replace(TINY, hidden=(32, 32))).init(jax.random.PRNGKey(0))
    with pytest.raises(InputError, match=r"init_policy: .*best.msgpack: does not fit this run's config"):
        ckpt.start_from_policy(wider, str(tmp_path), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_policy_of_the_other_mean_is_refused_and_a_bare_file_is_checked_by_its_arrays(tmp_path):
    ts = make_train(TINY).init(jax.random.PRNGKey(0))
    ckpt.save_config(tmp_path, TINY, {"seed": 0})  # a run directory of a tanh-mean run
    ckpt.save_policy(tmp_path / ckpt.LAST, ts.net_params, ts.stats)
    ckpt.check_init_policy(str(tmp_path / ckpt.LAST), ts, tanh_mean=True)
    with pytest.raises(InputError, match=r"--init-policy .*trained with tanh_mean true, this run has false"):
        ckpt.check_init_policy(str(tmp_path / ckpt.LAST), ts, "option --init-policy", tanh_mean=False)
    bare = tmp_path / "elsewhere"
    bare.mkdir()
    (bare / "policy.msgpack").write_bytes((tmp_path / ckpt.LAST).read_bytes())
    ckpt.check_init_policy(str(bare / "policy.msgpack"), ts, tanh_mean=False)  # no config.json beside it


def test_the_python_api_refuses_a_policy_of_the_other_mean_before_it_writes_a_copy(tmp_path):
    run_training(TINY, tmp_path / "tanh", steps=TINY.batch_size, quiet=True)
    cfg = dataclasses.replace(TINY, init_policy=str(tmp_path / "tanh" / ckpt.LAST), tanh_mean=False)
    with pytest.raises(InputError, match=r"init_policy .*trained with tanh_mean true, this run has false"):
        run_training(cfg, tmp_path / "linear", steps=TINY.batch_size, quiet=True)
    assert not (tmp_path / "linear" / ckpt.INIT_POLICY).exists()


def test_a_policy_starts_a_run_that_observes_more_and_acts_as_before(tmp_path):
    """A policy of the paper's observation starts a run that also observes its last actions: the new
    inputs get zero weights, so the policy's mean action and value are the same whatever they hold."""
    from droneracing.core.dynamics import paper_quad
    from droneracing.learning.networks import normalize
    from droneracing.learning.train import policy_model

    small = make_train(TINY).init(jax.random.PRNGKey(0))
    ckpt.save_policy(tmp_path / "p.msgpack", small.net_params, small.stats)
    wide_cfg = dataclasses.replace(TINY, observed_actions=2, init_policy=str(tmp_path / "p.msgpack"))
    wide = ckpt.start_from_policy(make_train(wide_cfg).init(jax.random.PRNGKey(1)), wide_cfg.init_policy, tmp_path)
    n = small.stats.mean.shape[0]
    assert wide.stats.mean.shape[0] == n + 8
    obs = np.random.default_rng(0).normal(size=(5, n)).astype(np.float32)
    actions = np.random.default_rng(1).uniform(-1, 1, size=(5, 8)).astype(np.float32)
    quad = paper_quad()
    before = policy_model(TINY, quad).apply(small.net_params, normalize(small.stats, obs))
    wide_obs = np.concatenate([obs, actions], 1)
    after = policy_model(wide_cfg, quad).apply(wide.net_params, normalize(wide.stats, wide_obs))
    for a, b in zip(before, after):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-6)
    with pytest.raises(InputError, match="does not fit"):  # fewer inputs is no prefix: refused as before
        ckpt.start_from_policy(small, _saved(wide, tmp_path), tmp_path)


def _saved(state, where) -> str:
    ckpt.save_policy(where / "wide.msgpack", state.net_params, state.stats)
    return str(where / "wide.msgpack")

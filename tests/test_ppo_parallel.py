"""Data-parallel PPO over several devices (two CPU devices here, see conftest.py)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from jax.sharding import PartitionSpec as P
from tiny import TINY

from droneracing.learning import checkpoint as ckpt
from droneracing.learning.loop import run_training
from droneracing.learning.networks import ActorCritic, gaussian_log_prob, noise_basis
from droneracing.learning.parallel import AXIS, _mesh, _state_specs, make_chunk, place, resolve_devices
from droneracing.learning.ppo import Batch, update_minibatch
from droneracing.learning.train import average_params, make_train


def test_resolve_devices_picks_a_divisor_and_explains_what_does_not_fit():
    assert jax.local_device_count() == 2
    assert resolve_devices(dataclasses.replace(TINY, num_devices=0)).num_devices == 2
    assert resolve_devices(dataclasses.replace(TINY, num_devices=0, num_envs=15)).num_devices == 1
    with pytest.raises(ValueError, match="jax_num_cpu_devices"):
        resolve_devices(dataclasses.replace(TINY, num_devices=3))
    with pytest.raises(ValueError, match="num_envs=15"):
        resolve_devices(dataclasses.replace(TINY, num_envs=15))


def test_a_minibatch_split_over_devices_takes_the_single_device_step():
    model = ActorCritic(hidden=(8, 8), init_log_std=-1.0, min_log_std=-3.0, action_bias=0.0)
    k = jax.random.split(jax.random.PRNGKey(0), 6)
    n, obs = 64, 5
    x = jax.random.normal(k[0], (n, obs))
    params = model.init(k[0], x[0])
    mean, log_std, _ = model.apply(params, x)
    action = mean + jnp.exp(log_std) * jax.random.normal(k[1], (n, 4))
    old = gaussian_log_prob(mean, log_std, action, noise_basis(TINY.rotor_modes_noise))
    batch = Batch(obs=x, action=action, log_prob=old + 0.3 * jax.random.normal(k[2], (n,)),
                  value=jax.random.normal(k[3], (n,)), advantage=3.0 + 2.0 * jax.random.normal(k[4], (n,)),
                  target=jax.random.normal(k[5], (n,)))
    tx = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(1e-2))
    carry = (params, tx.init(params))
    (want, _), want_stats = update_minibatch(carry, batch, model.apply, tx, TINY)
    def step(c, b):
        return update_minibatch(c, b, model.apply, tx, TINY, AXIS)
    sharded = jax.shard_map(step, mesh=_mesh(TINY), in_specs=(P(), P(AXIS)), out_specs=P(), check_vma=False)
    (got, _), got_stats = jax.jit(sharded)(carry, batch)
    for a, b in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    for name in want_stats:
        np.testing.assert_allclose(want_stats[name], got_stats[name], rtol=1e-5, atol=1e-6, err_msg=name)
    assert not np.allclose(jax.tree.leaves(want)[0], jax.tree.leaves(params)[0])  # the step did move


REPLAY = dataclasses.replace(TINY, num_steps=64, total_steps=16 * 64 * 4, track_sampler="random", random_gates=6,
                             track_bank=8, track_replay=0.5)


@pytest.mark.parametrize("cfg", [TINY, pytest.param(REPLAY, marks=pytest.mark.slow)],
                         ids=["split_s", "random_tracks_replay"])
def test_replicated_state_stays_identical_on_every_device(cfg):
    trainer = make_train(cfg)
    ts = place(trainer, jax.jit(trainer.init)(jax.random.PRNGKey(0)))
    assert len(ts.env_state.quad.pos.sharding.device_set) == 2

    def copies(ts):  # each device's own copy of what should be replicated, stacked along a new axis
        new, _ = trainer.update(trainer.update(ts, AXIS)[0], AXIS)
        return jax.tree.map(lambda x: x[None],
                            (new.net_params, new.opt_state, new.stats, new.env_params, new.crash_ema))

    out = jax.jit(jax.shard_map(copies, mesh=_mesh(cfg), in_specs=(_state_specs(),), out_specs=P(AXIS),
                                check_vma=False))(ts)
    for leaf in jax.tree.leaves(out):
        np.testing.assert_array_equal(leaf[0], leaf[1])
    ts2, metrics = jax.jit(make_chunk(trainer, 2))(ts)
    assert int(ts2.steps) == 2 * cfg.batch_size
    assert float(ts2.stats.count) == pytest.approx(2 * cfg.batch_size, rel=1e-3)  # every device's observations
    assert np.all(np.isfinite(metrics["loss/value"]))
    if cfg.track_replay:  # both devices' crashes count (the bank is the same on both: checked above)
        assert float(metrics["tracks/crashed_envs"].max()) > 0


@pytest.mark.slow
def test_two_device_run_resumes_exactly(tmp_path):
    run_training(TINY, tmp_path / "straight", steps=2 * TINY.batch_size, quiet=True)
    run_training(TINY, tmp_path / "resumed", steps=TINY.batch_size, quiet=True)
    run_training(TINY, tmp_path / "resumed", steps=TINY.batch_size, resume=True, quiet=True)
    cfg, data = ckpt.load_config(tmp_path / "resumed")
    assert cfg.num_devices == 2 and data["devices"] == ["cpu:0", "cpu:1"]
    template = make_train(TINY).init(jax.random.PRNGKey(1))
    a, b = (ckpt.load_state(tmp_path / name, template) for name in ("straight", "resumed"))
    assert int(a.steps) == int(b.steps) == 2 * TINY.batch_size
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)


def test_policy_average_is_the_mean_of_the_updates_then_a_moving_average():
    avg, count = {"w": jnp.zeros(2)}, jnp.int32(0)
    for value in (4.0, 2.0, 6.0):  # decay 0.5: w = 1, 1/2, then 1/2 (the mean's 1/3 is below 1 - decay)
        avg, count = average_params(avg, count, {"w": jnp.full(2, value)}, 0.5)
    np.testing.assert_allclose(avg["w"], [4.5, 4.5])  # (4 + 2) / 2 = 3, then 3 + (6 - 3) / 2
    avg, count = {"w": jnp.zeros(1)}, jnp.int32(0)
    for value in (4.0, 2.0, 6.0):  # decay 0.9: the plain mean for the first ten
        avg, count = average_params(avg, count, {"w": jnp.full(1, value)}, 0.9)
    np.testing.assert_allclose(avg["w"], [4.0], rtol=1e-6)
    assert int(count) == 3


def test_a_run_with_policy_average_evaluates_and_saves_the_average_on_both_devices(tmp_path):
    cfg = dataclasses.replace(TINY, policy_average=0.9, eval_every=3)
    trainer = make_train(cfg)
    ts, step, params = place(trainer, jax.jit(trainer.init)(jax.random.PRNGKey(0))), jax.jit(make_chunk(trainer, 1)), []
    for _ in range(3):
        ts = step(ts)[0]
        params.append(ts.net_params)
    assert int(ts.avg_count) == 3
    mean = jax.tree.map(lambda *p: sum(p) / 3, *params)
    for x, y in zip(jax.tree.leaves(ts.avg_params), jax.tree.leaves(mean)):
        np.testing.assert_allclose(x, y, rtol=1e-5, atol=1e-7)

    run_training(TINY, tmp_path / "run", steps=3 * TINY.batch_size, quiet=True)  # without the average first
    template = trainer.init(jax.random.PRNGKey(1))
    plain = ckpt.load_state(tmp_path / "run", template)
    assert int(plain.avg_count) == 0
    run_training(cfg, tmp_path / "run", steps=3 * TINY.batch_size, resume=True, quiet=True)
    resumed = ckpt.load_state(tmp_path / "run", template)
    assert int(resumed.avg_count) == 3  # started afresh at the resume
    last = ckpt.load_policy(tmp_path / "run" / ckpt.LAST, template.net_params, template.stats)[0]
    for x, y in zip(jax.tree.leaves(last), jax.tree.leaves(resumed.avg_params)):
        np.testing.assert_array_equal(x, y)  # last.msgpack: the average, not the latest weights
    assert any(not np.allclose(y, z) for y, z in zip(jax.tree.leaves(resumed.avg_params),
                                                     jax.tree.leaves(resumed.net_params)))

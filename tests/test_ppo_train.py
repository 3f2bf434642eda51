"""The trainer: determinism, vmap over seeds, checkpoint round trip, and a small learning run."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.track import make_track
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig, Schedule
from droneracing.learning.networks import make_policy
from droneracing.learning.parallel import make_chunk
from droneracing.learning.pool import per_gate_pool
from droneracing.learning.train import learning_rate, make_train

TINY = PPOConfig(num_envs=16, num_steps=8, num_epochs=1, num_minibatches=2, hidden=(16, 16), total_steps=16 * 8 * 2)


@pytest.fixture(scope="module")
def trained():
    trainer = make_train(TINY)
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    return trainer, ts, metrics


def test_same_seed_same_metrics(trained):
    trainer, _, metrics = trained
    _, again = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    for k in metrics:
        np.testing.assert_array_equal(metrics[k], again[k], err_msg=k)
    _, other = jax.jit(trainer.train)(jax.random.PRNGKey(1))
    assert not np.array_equal(metrics["loss/value"], other["loss/value"])


def test_train_is_vmappable_over_seeds(trained):
    trainer, ts, metrics = trained
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    ts2, m2 = jax.jit(jax.vmap(trainer.train))(keys)
    assert m2["loss/value"].shape == (2, TINY.num_updates)
    np.testing.assert_allclose(m2["loss/value"][0], metrics["loss/value"], rtol=1e-4)
    assert int(ts2.steps[0]) == TINY.num_updates * TINY.batch_size


def test_metrics_finite_and_steps_counted(trained):
    _, ts, metrics = trained
    assert int(ts.steps) == TINY.num_updates * TINY.batch_size
    for k in ("loss/policy", "loss/value", "reward/progress", "reward/crash", "reward/body_rate",
              "episode/crash_ratio"):
        assert np.all(np.isfinite(metrics[k])), k
    assert float(ts.stats.count) == pytest.approx(TINY.num_updates * TINY.batch_size, rel=1e-3)


@pytest.mark.slow
def test_a_moving_noise_floor_trains_as_the_constant_floor_in_force():
    """A floor of -1 that falls to -3 only after the run trains exactly like a constant -1, though the
    model's own floor is then -3 (the floor acts in the rollout and in the loss), and not like a
    constant -3; its value is logged."""
    base = dataclasses.replace(TINY, init_log_std=-1.0, total_steps=TINY.batch_size * 3, ent_coef=0.0)
    def run(floor):
        ts, metrics = jax.jit(make_train(dataclasses.replace(base, min_log_std=floor)).train)(jax.random.PRNGKey(0))
        return jax.tree.leaves(ts.net_params), metrics
    late, metrics = run(Schedule(-1.0, -3.0, 10 * TINY.batch_size, 10 * TINY.batch_size))
    for a, b in zip(late, run(Schedule(-1.0))[0]):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    assert not all(np.allclose(a, b) for a, b in zip(late, run(Schedule(-3.0))[0]))  # the floor binds here
    np.testing.assert_allclose(metrics["weights/min_log_std"], [-1.0, -1.0, -1.0])


def test_weight_schedules_move_their_weights_between_their_steps():
    """The body-rate penalty only in the initial stage; the discount and the crash costs moving linearly
    between their steps (one trainer with all of them)."""
    b = TINY.batch_size
    cfg = dataclasses.replace(TINY, body_rate=Schedule(0.5, 0.0, b, b), gamma=Schedule(0.98, 0.99, b, 3 * b),
                              crash_penalty=Schedule(10.0, 5.0, b, 3 * b), crash_speed=Schedule(0.4, 0.0, b, 3 * b),
                              total_steps=5 * b)
    _, metrics = jax.jit(make_train(cfg).train)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(metrics["weights/body_rate"], [0.5, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(metrics["weights/gamma"], [0.98, 0.98, 0.985, 0.99, 0.99], rtol=1e-6)
    np.testing.assert_allclose(metrics["weights/crash_penalty"], [10.0, 10.0, 7.5, 5.0, 5.0], rtol=1e-6)
    np.testing.assert_allclose(metrics["weights/crash_speed"], [0.4, 0.4, 0.2, 0.0, 0.0], rtol=1e-6, atol=1e-7)


def test_a_number_is_a_constant_schedule():
    constant = dataclasses.replace(TINY, gamma=0.97)
    assert constant.gamma == Schedule(0.97)
    assert float(constant.gamma.at(jnp.int32(10 ** 9))) == pytest.approx(0.97)
    assert dataclasses.replace(TINY, crash_speed=0.3).crash_speed == Schedule(0.3)
    assert float(dataclasses.replace(TINY, crash_penalty=3.0).crash_penalty.at(jnp.int32(10 ** 9))) == 3.0


def test_the_learning_rate_follows_its_schedule_or_anneals_a_constant():
    b = TINY.batch_size
    cfg = dataclasses.replace(TINY, lr=Schedule(1e-3, 1e-9, 2 * b, 2 * b))  # a switch after two updates
    trainer = make_train(cfg)
    chunk = jax.jit(make_chunk(trainer, 1))
    ts = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    params, lrs = [ts.net_params], []
    for _ in range(4):
        ts, metrics = chunk(ts)
        params.append(ts.net_params)
        lrs.append(float(metrics["weights/lr"][0]))
    np.testing.assert_allclose(lrs, [1e-3, 1e-3, 1e-9, 1e-9], rtol=1e-5)
    def moved(a, b):
        return max(float(jnp.abs(x - y).max()) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    assert moved(params[0], params[1]) > 1e-4 and moved(params[1], params[2]) > 1e-4  # Adam steps of ~lr
    assert moved(params[2], params[4]) < 1e-7  # the optimizer takes the schedule's rate
    annealed = learning_rate(dataclasses.replace(TINY, lr=2e-3, total_steps=10 * b))
    steps = TINY.num_epochs * TINY.num_minibatches
    assert float(annealed(0)) == pytest.approx(2e-3) and float(annealed(10 * steps)) == pytest.approx(2e-4)
    assert float(annealed(5 * steps)) == pytest.approx(1.1e-3)
    assert learning_rate(dataclasses.replace(TINY, lr=2e-3, anneal_lr=False)) == 2e-3


def test_gate_size_curriculum_shrinks_training_gates_to_their_true_size():
    cfg = dataclasses.replace(TINY, gate_scale=Schedule(2.0, 1.0, 0, 2 * TINY.batch_size),
                              total_steps=TINY.batch_size * 4)
    trainer = make_train(cfg)
    _, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(metrics["weights/gate_size_m"], [3.2, 2.4, 1.6, 1.6], rtol=1e-6)
    assert float(trainer.env_params.track.size.mean()) == pytest.approx(1.6)  # evaluations: the true gates


def test_exploration_noise_is_the_same_in_newtons_for_every_thrust_to_weight():
    from droneracing.core.dynamics import paper_quad
    stds = []
    for twr in (3.3, 6.4):
        trainer = make_train(TINY, track=make_track([[0.0, 0.0, 2.0], [5.0, 0.0, 2.0]], [0.0, 0.0]),
                             quad=paper_quad(twr))
        ts = trainer.init(jax.random.PRNGKey(0))
        _, log_std, _ = trainer.model.apply(ts.net_params, ts.obs[:1])
        quad = trainer.env_params.quad
        newtons = float(jnp.exp(log_std[0, 0])) * float(quad.thrust_max - quad.thrust_min) / 2.0
        stds.append(newtons)
    assert stds[0] == pytest.approx(np.exp(TINY.init_log_std) * float(paper_quad(3.3).thrust_max) / 2.0, rel=1e-5)
    assert stds[1] == pytest.approx(stds[0], rel=1e-5)


def test_pool_switches_on_by_gate_success_or_rare_crashes():
    two = dataclasses.replace(TINY, total_steps=TINY.batch_size * 2)
    _, metrics = jax.jit(make_train(two).train)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(metrics["pool/prob"], [0.0, 0.0])  # crash EMA starts at 1: off
    assert np.all((metrics["episode/gate_success"] >= 0) & (metrics["episode/gate_success"] <= 1))
    # The curriculum's signal: crashes per gate encounter.
    np.testing.assert_allclose(metrics["episode/gate_crash_ratio"], 1.0 - metrics["episode/gate_success"], atol=1e-6)
    on = dataclasses.replace(two, pool_success_threshold=-1.0)
    _, metrics = jax.jit(make_train(on).train)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(metrics["pool/prob"], [0.0, on.pool_prob])  # refilled and on after update 1


def test_the_pool_stays_on_within_its_hysteresis():
    from droneracing.learning.pool import refresh_pool
    cfg = dataclasses.replace(TINY, pool_hysteresis=0.2)
    params = make_train(cfg).env_params
    pooled = (_marked(np.zeros((TINY.num_steps, TINY.num_envs))), jnp.zeros((TINY.num_steps, TINY.num_envs), jnp.int32))

    def prob(crash_ratio, was, c=cfg):
        before = params.replace(pool=params.pool.replace(prob=jnp.float32(was)))
        return float(refresh_pool(jax.random.PRNGKey(0), before, pooled, jnp.float32(crash_ratio), jnp.float32(0.0),
                                  c).pool.prob)
    on = cfg.pool_prob
    assert prob(0.45, 0.0) == on and prob(0.6, 0.0) == 0.0  # switched on below the threshold only
    assert prob(0.6, on) == on and prob(0.75, on) == 0.0  # once on, off only beyond threshold + hysteresis
    assert prob(0.6, on, TINY) == 0.0  # without hysteresis: off at the threshold


def _marked(values):
    """QuadStates whose x position is ``values`` (T, E): a state's identity, to follow it into the pool."""
    from droneracing.core.dynamics import hover_state, paper_quad
    pos = jnp.stack([jnp.asarray(values, jnp.float32), jnp.zeros(np.shape(values)), jnp.zeros(np.shape(values))], -1)
    one = hover_state(paper_quad(), jnp.zeros(3), jnp.asarray([1.0, 0.0, 0.0, 0.0]))
    return jax.tree.map(lambda x: jnp.broadcast_to(x, np.shape(values) + x.shape), one).replace(pos=pos)


def test_the_per_gate_pool_gives_each_gate_its_share_and_keeps_gates_not_reached():
    from droneracing.core.dynamics import paper_quad
    from droneracing.core.env import empty_pool
    # A rollout (T=4, E=6) that reached gates 0 and 1 of 3, gate 1 only once; x marks each state (= its index).
    gates = jnp.asarray([[0, 0, 0, 0, 0, 1], [0] * 6, [0] * 6, [0] * 6], jnp.int32)
    quads = _marked(np.arange(24, dtype=np.float32))  # flattened as the rollout's (T * E) states
    gates = gates.reshape(-1)
    pool = empty_pool(paper_quad(), 9)
    quad, nxt = per_gate_pool(jax.random.PRNGKey(0), pool, quads, gates, 3)
    want = np.arange(9) % 3
    x, nxt = np.asarray(quad.pos[:, 0]).astype(int), np.asarray(nxt)
    gate_of = np.asarray(gates).reshape(-1)
    assert np.all(nxt == gate_of[x])  # each slot's next gate is its state's
    assert np.all(nxt[want == 1] == 1) and np.all(x[want == 1] == 5)  # gate 1's share: its one state
    assert np.all(nxt[want == 0] == 0)
    # Gate 2, never reached and with nothing kept, takes any state; kept states survive a rollout without it.
    earlier = pool.replace(quad=_marked(np.full(9, 100.0)), next_gate=jnp.asarray(want, jnp.int32), count=jnp.int32(9))
    quad, nxt = per_gate_pool(jax.random.PRNGKey(1), earlier, quads, gates, 3)
    x = np.asarray(quad.pos[:, 0]).astype(int)
    assert np.all(x[want == 2] == 100) and np.all(np.asarray(nxt)[want == 2] == 2)
    assert np.all(x[want != 2] < 24)  # the gates reached take this rollout's states


def test_training_with_the_per_gate_pool_fills_it_per_gate():
    on = dataclasses.replace(TINY, pool_success_threshold=-1.0, pool_per_gate=True)
    trainer = make_train(on)
    ts, metrics = jax.jit(trainer.train)(jax.random.PRNGKey(0))
    np.testing.assert_allclose(metrics["pool/prob"], [0.0, on.pool_prob])
    slots = np.arange(on.num_envs) % int(trainer.env_params.track.capacity)
    # Slot i is gate i mod 7's wherever the rollout flew towards that gate (16 envs over Split-S's 7 segments).
    assert np.mean(np.asarray(ts.env_params.pool.next_gate) == slots) >= 0.5


def test_checkpoint_round_trip_gives_identical_actions(trained, tmp_path):
    trainer, ts, _ = trained
    ckpt.save_state(tmp_path, ts)
    ckpt.save_policy(tmp_path / ckpt.BEST, ts.net_params, ts.stats)
    fresh = trainer.init(jax.random.PRNGKey(5))
    restored = ckpt.load_state(tmp_path, fresh)
    params, stats = ckpt.load_policy(tmp_path / ckpt.BEST, fresh.net_params, fresh.stats)
    obs = ts.obs
    a0 = make_policy(trainer.model, ts.net_params, ts.stats)(None, obs, None)
    for p, s in ((restored.net_params, restored.stats), (params, stats)):
        np.testing.assert_array_equal(make_policy(trainer.model, p, s)(None, obs, None), a0)
    # The restored TrainState continues exactly like the original.
    chunk = jax.jit(make_chunk(trainer, 1))
    np.testing.assert_array_equal(chunk(ts)[1]["loss/value"], chunk(restored)[1]["loss/value"])


def test_checkpoint_without_a_newer_field_resumes_with_the_configs_value(trained, tmp_path):
    from flax import serialization
    trainer, ts, _ = trained
    old = serialization.to_state_dict(ts)
    del old["env_params"]["reward"]["crash_speed"]  # as written before the field existed
    (tmp_path / ckpt.CHECKPOINT).write_bytes(serialization.msgpack_serialize(old))
    fresh = trainer.init(jax.random.PRNGKey(5)).replace(
        env_params=ts.env_params.replace(reward=ts.env_params.reward.replace(crash_speed=jnp.float32(0.25))))
    restored = ckpt.load_state(tmp_path, fresh)
    assert float(restored.env_params.reward.crash_speed) == 0.25
    np.testing.assert_array_equal(restored.env_params.reward.approach, ts.env_params.reward.approach)
    np.testing.assert_array_equal(restored.env_state.quad.pos, ts.env_state.quad.pos)


def test_checkpoint_with_the_old_trajectory_flag_resumes_with_start_kinds(trained, tmp_path):
    from flax import serialization

    from droneracing.core.env import HOVER, TRAJECTORY
    trainer, ts, _ = trained
    old = serialization.to_state_dict(ts)
    flags = np.arange(TINY.num_envs) % 3 == 0
    del old["env_state"]["start"]
    old["env_state"]["from_trajectory"] = flags  # as written before EnvState.start
    (tmp_path / ckpt.CHECKPOINT).write_bytes(serialization.msgpack_serialize(old))
    restored = ckpt.load_state(tmp_path, trainer.init(jax.random.PRNGKey(5)))
    np.testing.assert_array_equal(restored.env_state.start, np.where(flags, TRAJECTORY, HOVER))


def test_the_pool_switch_counts_hover_starts_only():
    from droneracing.core.env import HOVER, POOL, TRAJECTORY
    from droneracing.core.rewards import RewardTerms
    from droneracing.learning.train import rollout_metrics
    params = make_train(TINY).env_params
    # 6 episode ends: hover (crash, crash, done), pool (crash, crash), trajectory (crash); 2 passes by hover.
    start = jnp.asarray([HOVER, HOVER, HOVER, POOL, POOL, TRAJECTORY])
    crashed = jnp.asarray([True, True, False, True, True, True])
    done = jnp.ones(6, bool)
    passed = jnp.asarray([False, True, True, True, True, False])
    terms = RewardTerms(**{f: jnp.zeros(6) for f in ("progress", "approach", "safety", "body_rate", "crash",
                                                     "collision", "impact", "gate")})
    m = rollout_metrics(params, (terms, crashed, done, done, jnp.zeros(6), passed, start), TINY)
    assert float(m["episode/crash_ratio_hover"]) == pytest.approx(2 / 3)
    assert float(m["episode/crash_ratio"]) == pytest.approx(4 / 5)  # all but the trajectory's
    assert float(m["episode/gate_success_hover"]) == pytest.approx(2 / 4)  # 2 passes, 2 crashes
    assert float(m["episode/count_hover"]) == 3.0


def test_an_update_takes_the_weights_of_its_own_config(trained):
    # A state trained with one config and updated by a trainer of another (as on --resume with changed
    # options) rolls out with the new weights, not with those carried in the state.
    _, ts, _ = trained
    changed = dataclasses.replace(TINY, approach=3.0, crash_penalty=7.0, safety=0.5)
    new, metrics = jax.jit(make_train(changed).update)(ts)
    assert float(ts.env_params.reward.approach) == TINY.approach != 3.0
    assert float(metrics["weights/crash_penalty"]) == 7.0
    assert float(new.env_params.reward.approach) == 3.0 and float(new.env_params.reward.safety) == 0.5


def test_a_chunk_row_averages_rates_and_keeps_the_last_full_level_step():
    from droneracing.learning.loop import _chunk_means
    row = _chunk_means({"episode/crash_ratio": np.array([0.2, 0.4, float("nan")]),
                        "tracks/full_level_steps": np.array([-1.0, -1.0, 126_500_000.0])})
    assert row["episode/crash_ratio"] == pytest.approx(0.3)
    assert row["tracks/full_level_steps"] == 126_500_000.0  # a mean would say 42 M: a step never reached

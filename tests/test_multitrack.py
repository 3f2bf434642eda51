"""A track per environment: padded tracks, the bank sampler, random-course validity, the
curriculum, pooled states that keep their track, crash replay and the schedule clocks (races on many
tracks at once: test_multitrack_races.py)."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, make_env, make_params
from droneracing.core.generate import PrimitiveBounds, course_is_valid, random_track
from droneracing.core.track import TrackError, get_track, make_track, pad_track, stack_tracks, track_length, unpad_track
from droneracing.evaluation.rollout import evaluate, make_rollout
from droneracing.learning.config import PPOConfig
from droneracing.learning.schedule import Schedule
from droneracing.learning.tracks import (
    at_full_level,
    next_level,
    no_crashes,
    pick_final_episodes,
    pick_replayed,
    remember_crashes,
    replay_slots,
    with_replayed,
)
from droneracing.learning.train import make_train, schedule_steps

QUAD = paper_quad(6.4)


def _hover_policy(state, obs, key):
    return jnp.zeros(4) - 0.55  # about hover thrust at thrust-to-weight 6.4: drifts, then times out or crashes


def _numpy_valid(track, b: PrimitiveBounds) -> bool:
    """course_is_valid, written again with loops."""
    pts = np.concatenate([np.asarray(track.start_pos)[None], np.asarray(track.pos)])
    gates = np.asarray(track.pos)
    if pts[:, 2].min() < b.z_range[0] - 1e-3 or pts[:, 2].max() > b.z_range[1] + 1e-3:
        return False
    for i in range(len(gates)):
        for j in range(len(gates)):
            if i != j and np.linalg.norm(gates[i] - gates[j]) < b.min_gap:
                return False
    for k, g in enumerate(gates):
        for s in range(len(pts) - 1):
            if s in (k, k + 1):  # the segments into and out of gate k
                continue
            a, c = pts[s], pts[s + 1]
            t = np.clip(np.dot(g - a, c - a) / np.dot(c - a, c - a), 0, 1)
            if np.linalg.norm(g - (a + t * (c - a))) < b.clearance:
                return False
    return True


def test_random_courses_are_valid_and_as_long_as_the_papers():
    b = PrimitiveBounds()
    tracks = jax.jit(jax.vmap(lambda k: random_track(k, 12, 1.0)))(jax.random.split(jax.random.PRNGKey(3), 2000))
    assert bool(jax.vmap(lambda t: course_is_valid(t, b))(tracks).all())
    for i in range(0, 2000, 40):  # the second implementation on a sample
        assert _numpy_valid(jax.tree.map(lambda x: x[i], tracks), b)
    lengths = np.array([track_length(jax.tree.map(lambda x: x[i], tracks)) for i in range(2000)])
    assert lengths.min() >= 110.0 - 1e-3 and lengths.max() <= 150.0 + 1e-3
    z = np.concatenate([np.asarray(tracks.pos)[..., 2], np.asarray(tracks.start_pos)[:, None, 2]], axis=1)
    assert np.all(z >= 2.0 - 1e-3) and np.ptp(z, axis=1).max() <= 17.0 + 1e-3 and np.ptp(z, axis=1).max() > 10.0
    # Full complexity is not the straight fallback: headings really turn.
    heading = np.arctan2(np.diff(np.asarray(tracks.pos)[..., 1]), np.diff(np.asarray(tracks.pos)[..., 0]))
    straight = np.all(np.abs(heading) < 1e-4, axis=1)
    assert straight.mean() < 0.01 and np.abs(heading).max() > 2.0


def test_an_invalid_candidate_is_never_returned():
    tight = PrimitiveBounds(clearance=9.0, candidates=2)  # few valid candidates: often the straight fallback
    tracks = jax.vmap(lambda k: random_track(k, 12, 1.0, tight))(jax.random.split(jax.random.PRNGKey(0), 200))
    assert bool(jax.vmap(lambda t: course_is_valid(t, tight))(tracks).all())


def test_padding_keeps_the_course():
    track, _ = get_track("split_s")
    padded = pad_track(track, 12)
    assert padded.capacity == 12 and int(padded.num_gates) == track.num_gates
    np.testing.assert_array_equal(unpad_track(padded).pos, track.pos)
    both = stack_tracks([track, get_track("alphapilot")[0]])
    assert both.pos.shape == (2, 11, 3) and list(np.asarray(both.count)) == [7, 11]
    with pytest.raises(ValueError, match="all closed or all open"):
        stack_tracks([track, random_track(jax.random.PRNGKey(0), 5)])


# XLA's defaults, which the command line compiles with (tests/conftest.py changes two of them).
PRODUCTION_XLA = {"xla_backend_optimization_level": 3, "xla_cpu_use_fusion_emitters": True}


@pytest.mark.parametrize("name", ["split_s", "climb"])
def test_a_bank_of_one_padded_track_flies_exactly_as_the_fixed_track(name, climb_course):
    track = climb_course if name == "climb" else get_track(name)[0]
    policy = lambda s, o, k: jnp.tanh(o[:4] + o[-4:]) + (name == "climb")  # noqa: E731  deterministic in obs
    # Compiled as the command line compiles them (the suite's own XLA flags round differently).
    def rollout(cfg):
        return jax.jit(make_rollout(cfg, policy, round(6.0 / cfg.sim.ctrl_dt)), compiler_options=PRODUCTION_XLA)  # 6 s
    fixed = evaluate(EnvConfig(), make_params(QUAD, track), policy, laps=1, rollout_fn=rollout(EnvConfig()))
    padded = pad_track(track, track.num_gates + 5)
    params = make_params(QUAD, padded, bank=jax.tree.map(lambda x: x[None], padded))
    banked = evaluate(EnvConfig(track_bank=True), params, policy, laps=1,
                      rollout_fn=rollout(EnvConfig(track_bank=True)))
    assert len(banked.t) == len(fixed.t) > 20 and banked.crashed == fixed.crashed
    assert banked.gates_passed == fixed.gates_passed == (2 if name == "climb" else 0)
    np.testing.assert_array_equal(banked.states, fixed.states)


def test_each_reset_draws_a_track_from_the_bank_the_same_for_the_same_key():
    bank = jax.vmap(lambda k: random_track(k, 8, 1.0))(jax.random.split(jax.random.PRNGKey(0), 16))
    params = make_params(QUAD, jax.tree.map(lambda x: x[0], bank), bank=bank)
    env = make_env(EnvConfig(track_bank=True))
    keys = jax.random.split(jax.random.PRNGKey(1), 64)
    states, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    drawn = {tuple(np.round(np.asarray(p[0]), 3)) for p in states.track.pos}
    assert len(drawn) >= 12  # 64 draws from 16 tracks
    again, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    np.testing.assert_array_equal(again.track.pos, states.track.pos)
    # the state's track is the one its hover start was placed on: near one of its segment centres
    for i in range(8):
        t = jax.tree.map(lambda x, i=i: x[i], states.track)
        pts = np.concatenate([np.asarray(t.start_pos)[None], np.asarray(t.pos)])
        d = np.linalg.norm(pts - np.asarray(states.quad.pos[i]), axis=1).min()
        assert d < 12.0


def test_a_pooled_start_keeps_its_track():
    bank = jax.vmap(lambda k: random_track(k, 8, 1.0))(jax.random.split(jax.random.PRNGKey(0), 4))
    own = random_track(jax.random.PRNGKey(99), 8, 1.0)
    params = make_params(QUAD, own, pool_size=3, bank=bank)
    pool = params.pool.replace(track=jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), own),
                               count=jnp.int32(3), prob=jnp.float32(1.0))
    params = params.replace(pool=pool)
    env = make_env(EnvConfig(track_bank=True))
    states, _ = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(2), 32), params)
    np.testing.assert_array_equal(states.track.pos, np.broadcast_to(np.asarray(own.pos), states.track.pos.shape))


def test_a_race_start_flies_the_course_drawn_from_the_bank_not_the_pooled_one():
    bank = jax.vmap(lambda k: random_track(k, 8, 1.0))(jax.random.split(jax.random.PRNGKey(0), 4))
    own = random_track(jax.random.PRNGKey(99), 8, 1.0)
    params = make_params(QUAD, own, pool_size=3, bank=bank)
    params = params.replace(pool=params.pool.replace(
        track=jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), own), count=jnp.int32(3),
        prob=jnp.float32(1.0)))
    env = make_env(EnvConfig(track_bank=True, race_start_prob=1.0))
    states, _ = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(2), 32), params)
    first = np.asarray(states.track.pos[:, 0])
    assert all(np.isclose(first[i], np.asarray(bank.pos[:, 0])).all(axis=1).any() for i in range(32))
    np.testing.assert_allclose(states.quad.pos, states.track.start_pos, atol=1e-6)
    assert np.all(np.asarray(states.next_gate) == 0)


def test_pool_picks_come_from_each_envs_last_episode():
    done = np.zeros((10, 3), bool)
    done[4, 0] = True  # env 0 reset after step 4: its last episode starts at step 5
    done[9, 1] = True  # env 1 reset after the last step: only the state after the rollout is its
    step, env = pick_final_episodes(jax.random.PRNGKey(0), jnp.asarray(done), 3000)
    step, env = np.asarray(step), np.asarray(env)
    assert set(env) == {0, 1, 2}
    assert step[env == 0].min() == 5 and step[env == 0].max() == 10
    assert set(step[env == 1]) == {10}
    assert step[env == 2].min() == 0 and step[env == 2].max() == 10


def test_the_curriculum_moves_the_level_both_ways():
    cfg = PPOConfig(track_sampler="random", curriculum=True, curriculum_step=0.1, curriculum_raise_below=0.2,
                    curriculum_lower_above=0.4, track_level=0.9)
    level = jnp.float32(0.0)
    for crash, want in [(0.1, 0.1), (0.1, 0.2), (0.3, 0.2), (0.5, 0.1), (0.5, 0.0), (0.5, 0.0)] + \
            [(0.0, None)] * 12:
        level = next_level(cfg, level, jnp.float32(crash))
        if want is not None:
            assert float(level) == pytest.approx(want, abs=1e-6)
    assert float(level) == pytest.approx(0.9)  # capped at track_level
    assert float(next_level(PPOConfig(track_level=0.7), jnp.float32(0.2), jnp.float32(0.0))) == pytest.approx(0.7)


def _courses(n, seed=0):
    return jax.vmap(lambda k: random_track(k, 6, 1.0))(jax.random.split(jax.random.PRNGKey(seed), n))


def test_the_crash_memory_keeps_each_envs_last_crashed_course_and_replays_only_those():
    a, b, c = _courses(3), _courses(3, seed=1), _courses(3, seed=2)
    memory = no_crashes(a)
    memory = remember_crashes(memory, jnp.array([True, False, False]), b)
    memory = remember_crashes(memory, jnp.array([True, False, True]), c)
    kept, crashed = memory
    np.testing.assert_array_equal(crashed, [True, False, True])
    np.testing.assert_array_equal(kept.pos[0], c.pos[0])  # the last crash wins
    np.testing.assert_array_equal(kept.pos[1], a.pos[1])  # no crash: left as it was
    np.testing.assert_array_equal(kept.pos[2], c.pos[2])
    fresh = _courses(5, seed=3)
    picked, count = pick_replayed(jax.random.PRNGKey(4), memory, fresh)
    assert int(count) == 2
    firsts = {tuple(np.asarray(picked.pos[i]).ravel()) for i in range(2)}
    assert firsts == {tuple(np.asarray(c.pos[0]).ravel()), tuple(np.asarray(c.pos[2]).ravel())}  # each crash once
    np.testing.assert_array_equal(picked.pos[2:], fresh.pos[2:])  # slots beyond the crashes: fresh courses
    orders = {tuple(np.asarray(pick_replayed(jax.random.PRNGKey(k), memory, fresh)[0].pos[0]).ravel())
              for k in range(12)}
    assert len(orders) == 2  # in random order
    none, count = pick_replayed(jax.random.PRNGKey(4), no_crashes(a), fresh)
    assert int(count) == 0
    np.testing.assert_array_equal(none.pos, fresh.pos)  # nothing to replay: fresh courses


def test_a_crash_step_reports_the_crashed_course_and_resets_to_a_new_one():
    bank = _courses(16)
    params = make_params(QUAD, jax.tree.map(lambda x: x[0], bank), bank=bank)
    env = make_env(EnvConfig(track_bank=True))
    states, _ = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(jax.random.PRNGKey(1), 32), params)
    states = states.replace(quad=states.quad.replace(pos=states.quad.pos.at[:, 2].set(-1.0)))  # below the ground
    nxt, _, _, _, _, info = jax.vmap(env.step, in_axes=(0, None, 0, None))(
        jax.random.split(jax.random.PRNGKey(2), 32), params, states, jnp.zeros(4))
    assert np.all(info.crashed)
    np.testing.assert_array_equal(info.final_state.track.pos, states.track.pos)
    assert np.mean(np.any(np.asarray(nxt.track.pos) != np.asarray(states.track.pos), axis=(1, 2))) > 0.7


def test_replay_slots_take_the_earlier_courses_at_the_new_gate_size():
    bank, earlier = _courses(8), _courses(8, seed=1)
    bank = bank.replace(size=bank.size * 0.8)
    out = with_replayed(bank, earlier, 3)
    np.testing.assert_array_equal(out.pos[:3], earlier.pos[:3])
    np.testing.assert_array_equal(out.pos[3:], bank.pos[3:])
    np.testing.assert_array_equal(out.size, bank.size)
    slots = [replay_slots(PPOConfig(track_sampler="random", track_replay=share, track_bank=10))
             for share in (0.0, 0.01, 0.3, 0.99)]
    assert slots == [0, 1, 3, 9]  # at least one when on, never the whole bank
    assert replay_slots(PPOConfig(track_replay=0.5)) == 0  # a fixed track has no bank


def test_training_replays_the_courses_its_envs_crashed_on():
    cfg = PPOConfig(track_sampler="random", random_gates=6, track_bank=32, track_replay=0.75, num_envs=16,
                    num_steps=64, num_epochs=1, num_minibatches=2, hidden=(16, 16), total_steps=16 * 64 * 2, twr=6.4)
    trainer = make_train(cfg)
    ts0 = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    ts1, metrics = jax.jit(trainer.update)(ts0)
    crashed = int(metrics["tracks/crashed_envs"])
    assert 0 < crashed <= 16  # an untrained policy crashes; one slot per env at most (24 slots)
    flown = np.concatenate([np.asarray(ts0.env_params.bank.pos), np.asarray(ts1.env_params.bank.pos[24:])])

    def was_flown(course):
        return bool(np.any(np.all(np.isclose(flown, course), axis=(1, 2))))
    slots = np.asarray(ts1.env_params.bank.pos[:24])
    assert all(was_flown(c) for c in slots[:crashed])  # the crashed envs' courses
    assert not any(was_flown(c) for c in slots[crashed:])  # the other slots: fresh courses
    ts2, _ = jax.jit(trainer.update)(ts1)
    np.testing.assert_array_equal(ts2.env_params.bank.size, ts1.env_params.bank.size)
    assert not np.array_equal(ts2.env_params.bank.pos[24:], ts1.env_params.bank.pos[24:])  # the rest is fresh


def test_training_displaces_gates_within_the_scaled_bounds_and_validation_within_the_bounds():
    from droneracing.learning.report import evaluation_tracks
    from droneracing.learning.tracks import draw_bank, make_sampler
    track, _ = get_track("alphapilot")
    cfg = PPOConfig(track="alphapilot", track_sampler="perturbed", train_bounds_scale=1.5)
    bounds = np.array(cfg.perturb_bounds[:3])
    trained = draw_bank(make_sampler(cfg, track), jax.random.PRNGKey(0), jnp.float32(1.0), 200)
    d = np.abs(np.asarray(trained.pos) - np.asarray(track.pos)).reshape(-1, 3)
    assert np.all(d <= 1.5 * bounds + 1e-5) and np.all(d.max(axis=0) > 1.4 * bounds)  # beyond the test's bounds
    validation = evaluation_tracks(cfg, track, jax.random.PRNGKey(1), 200)
    d = np.abs(np.asarray(validation.pos) - np.asarray(track.pos)).reshape(-1, 3)
    assert np.all(d <= bounds + 1e-5) and np.all(d.max(axis=0) > 0.95 * bounds)
    half = draw_bank(make_sampler(cfg, track), jax.random.PRNGKey(0), jnp.float32(0.5), 200)  # the level scales it
    np.testing.assert_allclose(np.asarray(half.pos) - np.asarray(track.pos),
                               0.5 * (np.asarray(trained.pos) - np.asarray(track.pos)), atol=1e-5)


def test_the_full_level_clock_holds_the_schedules_until_the_curriculum_reaches_full_complexity():
    b = 16 * 64
    base = dict(track_sampler="random", random_gates=6, curriculum=True, curriculum_raise_below=0.0,
                curriculum_lower_above=1.0, num_envs=16, num_steps=64, num_epochs=1, num_minibatches=2,
                hidden=(16, 16), total_steps=8 * b, twr=6.4, lr=Schedule(1e-3, 1e-4, b, b),
                crash_penalty=Schedule(5.0, 20.0, b, b), gate_scale=Schedule(1.0, 0.5, b, b))  # the level stays
    trainer = make_train(PPOConfig(**base, schedule_clock="full_level"))
    update = jax.jit(trainer.update)
    ts = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    assert int(ts.full_steps) == -1 and float(ts.level) == 0.0
    ts, _ = update(ts)
    ts, m1 = update(ts)  # at b steps, where the "steps" clock would have switched
    assert int(ts.full_steps) == -1
    assert np.isclose(float(m1["weights/lr"]), 1e-3) and float(m1["weights/crash_penalty"]) == 5.0
    ts, _ = update(ts.replace(level=jnp.float32(1.0)))  # full complexity from here on
    assert int(ts.full_steps) == 3 * b  # set once, at the end of the update that reached it
    ts, m3 = update(ts)
    ts, m4 = update(ts)
    assert int(ts.full_steps) == 3 * b
    assert np.isclose(float(m3["weights/lr"]), 1e-3) and float(m3["weights/crash_penalty"]) == 5.0
    assert np.isclose(float(m4["weights/lr"]), 1e-4) and float(m4["weights/crash_penalty"]) == 20.0
    size = float(m1["weights/gate_size_m"])  # the gates shrink on the same clock
    assert (float(m3["weights/gate_size_m"]) == pytest.approx(size)
            and float(m4["weights/gate_size_m"]) == pytest.approx(size / 2))


def test_a_resumed_run_with_another_ceiling_restarts_the_full_level_clock():
    from droneracing.learning.train import full_steps_for
    cfg = PPOConfig(track_sampler="perturbed", track_level=1.0, curriculum=True)
    trainer = make_train(dataclasses.replace(cfg, num_envs=4, num_steps=8, hidden=(8, 8)))
    ts = jax.jit(trainer.init)(jax.random.PRNGKey(0))
    at_half = ts.replace(level=jnp.float32(0.5), full_steps=jnp.int32(1000))  # reached a ceiling of 0.5
    assert int(full_steps_for(cfg, at_half)) == -1  # raised to 1: counted again once the level gets there
    assert int(full_steps_for(dataclasses.replace(cfg, track_level=0.25), at_half)) == 1000  # lowered: passed
    assert int(full_steps_for(dataclasses.replace(cfg, track_level=0.25), at_half.replace(full_steps=-1))) == -1


@pytest.mark.slow
def test_resuming_with_a_higher_ceiling_resets_the_clock(tmp_path):
    from droneracing.learning import checkpoint as ckpt
    from droneracing.learning.loop import run_training
    cfg = PPOConfig(track="split_s", track_sampler="perturbed", track_level=0.5, num_envs=8, num_steps=16,
                    num_minibatches=2, num_epochs=1, hidden=(8, 8), eval_every=1, validation_tracks=2,
                    schedule_clock="full_level", total_steps=128)
    run_training(cfg, tmp_path, steps=128, quiet=True)
    assert int(ckpt.load_state(tmp_path, jax.jit(make_train(cfg).init)(jax.random.PRNGKey(0))).full_steps) == 0
    higher = dataclasses.replace(cfg, track_level=1.0, curriculum=True, curriculum_raise_below=0.0)  # level stays
    run_training(higher, tmp_path, steps=128, resume=True, quiet=True)
    ts = ckpt.load_state(tmp_path, jax.jit(make_train(higher).init)(jax.random.PRNGKey(0)))
    assert int(ts.steps) == 256 and int(ts.full_steps) == -1  # not the 0 of the 0.5 ceiling


def test_the_schedule_clocks():
    steps, before, after = jnp.int32(5000), jnp.int32(-1), jnp.int32(3000)
    on_steps, on_full = PPOConfig(), PPOConfig(schedule_clock="full_level")
    assert [int(schedule_steps(on_steps, steps, f)) for f in (before, after)] == [5000, 5000]
    assert [int(schedule_steps(on_full, steps, f)) for f in (before, after)] == [0, 2000]
    level = jnp.float32(0.0)
    for _ in range(100):  # the curriculum's float32 steps stop just below 1
        level = next_level(PPOConfig(track_sampler="random", curriculum=True), level, jnp.float32(0.0))
    assert float(level) < 1.0 and bool(at_full_level(PPOConfig(), level))
    assert not bool(at_full_level(PPOConfig(), jnp.float32(0.99)))
    fixed = make_train(PPOConfig(num_envs=4, num_steps=8, num_minibatches=2, hidden=(8,), schedule_clock="full_level"))
    assert int(jax.jit(fixed.init)(jax.random.PRNGKey(0)).full_steps) == 0  # no curriculum: full from the start


def test_a_course_may_pass_one_gate_twice():
    out_and_back = make_track([[0, 0, 2], [10, 0, 2], [20, 0, 2], [10, 0, 2]], [0.0, 0.0, math.pi, math.pi],
                              closed=False)
    assert out_and_back.num_gates == 4
    with pytest.raises(TrackError, match="gates 2 and 4 are 0.500 m apart"):  # two gates overlapping: refused
        make_track([[0, 0, 2], [10, 0, 2], [20, 0, 2], [10.5, 0, 2]], [0.0, 0.0, math.pi, math.pi], closed=False)

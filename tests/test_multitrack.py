"""A track per environment: padded tracks, the bank sampler, random-course validity, the
curriculum, pooled states that keep their track, and races on many tracks at once."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.dynamics import paper_quad
from droneracing.env import EnvConfig, make_env, make_params
from droneracing.evaluate import evaluate, make_rollout
from droneracing.generate import PrimitiveBounds, course_is_valid, perturb_track, random_track
from droneracing.multitrack import (
    _race_program,
    aggregate,
    batched_race,
    crash_places,
    crossing_margins,
    race_config,
    race_many,
    race_steps,
    rows,
)
from droneracing.ppo.config import PPOConfig
from droneracing.ppo.schedule import Schedule
from droneracing.ppo.tracks import (
    at_full_level,
    next_level,
    no_crashes,
    pick_final_episodes,
    pick_replayed,
    remember_crashes,
    replay_slots,
    with_replayed,
)
from droneracing.ppo.train import make_train, schedule_steps
from droneracing.track import TrackError, get_track, make_track, pad_track, stack_tracks, track_length, unpad_track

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
def test_a_bank_of_one_padded_track_flies_exactly_as_the_fixed_track(name):
    track = _climb_course() if name == "climb" else get_track(name)[0]
    policy = lambda s, o, k: jnp.tanh(o[:4] + o[-4:]) + (name == "climb")  # noqa: E731  deterministic in obs
    # Compiled as the command line compiles them (the suite's own XLA flags round differently).
    def rollout(cfg):
        return jax.jit(make_rollout(cfg, policy, round(6.0 / cfg.sim.ctrl_dt)), compiler_options=PRODUCTION_XLA)  # 6 s
    fixed = evaluate(EnvConfig(), make_params(QUAD, track), policy, laps=1, rollout_fn=rollout(EnvConfig()))
    padded = pad_track(track, track.num_gates + 5)
    params = make_params(QUAD, padded, bank=jax.tree.map(lambda x: x[None], padded))
    banked = evaluate(EnvConfig(track_bank=True), params, policy, laps=1, rollout_fn=rollout(EnvConfig(track_bank=True)))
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
    from droneracing.ppo.report import evaluation_tracks
    from droneracing.ppo.tracks import draw_bank, make_sampler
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
    assert float(m3["weights/gate_size_m"]) == pytest.approx(size) and float(m4["weights/gate_size_m"]) == pytest.approx(size / 2)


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


def _climb_course():
    """Two gates stacked above the start, facing up: full thrust flies straight through both."""
    up = np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])  # gate x axis (traversal) = world z
    return make_track([[0, 0, 4.0], [0, 0, 9.0]], rot=np.stack([up, up]), start_pos=[0, 0, 1.0], start_yaw=0.0,
                      closed=False)


def test_a_race_gives_the_figures_of_the_per_track_evaluation():
    course = _climb_course()
    climb = lambda s, o, k: jnp.ones(4)  # noqa: E731
    ref = evaluate(EnvConfig(), make_params(QUAD, course), climb, laps=1, max_time=10.0)
    assert not ref.crashed and ref.gates_passed == 2 and len(ref.lap_times) == 1
    tracks = stack_tracks([course, course.replace(pos=course.pos.at[1, 0].add(5.0))])  # the second misses gate 2
    steps = race_steps(tracks, 1, 10.0, EnvConfig().sim.ctrl_dt)
    fn = batched_race(EnvConfig(), make_params(QUAD, course), steps, 1, lambda: climb)
    res = race_many(fn, (), tracks)
    assert list(res.success) == [True, False] and list(res.crashed) == [False, True]
    assert list(res.gates_passed) == [2, 1]
    assert res.lap_time[0] == pytest.approx(ref.lap_times[0], abs=1e-5)
    margin = 0.5 * ref.gate_sizes - np.max(np.abs(ref.gate_offsets), axis=1)
    assert res.min_margin[0] == pytest.approx(margin.min(), abs=1e-4)
    assert res.margin_sum[0] == pytest.approx(margin.sum(), abs=1e-4)  # every crossing's margin, for Table V
    first = crossing_margins(jax.tree.map(lambda x: x[:1], res))
    assert first["crossings"] == 2 and first["mean"] == pytest.approx(margin.mean(), abs=1e-4)
    assert first["std"] == pytest.approx(margin.std(), abs=1e-3)
    summary = aggregate(res)
    assert summary["success_rate"] == 0.5 and summary["crashes_per_1000"] == 500.0
    assert summary["mean_lap_time_s"] == pytest.approx(ref.lap_times[0], abs=1e-5)


def test_races_on_circuits_match_the_per_track_evaluation():
    base, _ = get_track("alphapilot")
    tracks = jax.vmap(lambda k: perturb_track(k, base, 1.0))(jax.random.split(jax.random.PRNGKey(0), 6))
    steps = race_steps(tracks, 2, 5.0, EnvConfig().sim.ctrl_dt)
    res = race_many(batched_race(EnvConfig(), make_params(QUAD, base), steps, 2, lambda: _hover_policy), (),
                    tracks, batch=4)
    for i in range(6):
        t = jax.tree.map(lambda x, i=i: x[i], tracks)
        ref = evaluate(EnvConfig(), make_params(QUAD, t), _hover_policy, laps=2, max_time=steps * 0.02)
        assert bool(res.crashed[i]) == ref.crashed and int(res.gates_passed[i]) == ref.gates_passed
        assert not res.success[i]
        if ref.crashed:
            assert res.duration[i] == pytest.approx(ref.t[-1], abs=1e-4)


def _climb_from():
    return lambda s, o, k: jnp.ones(4)


def test_races_of_equal_settings_share_one_compiled_program():
    course = _climb_course()
    tracks = stack_tracks([course, course.replace(pos=course.pos.at[1, 0].add(5.0))])
    steps = race_steps(tracks, 1, 6.0, EnvConfig().sim.ctrl_dt)
    first = batched_race(EnvConfig(), make_params(QUAD, course), steps, 1, _climb_from)
    # Training's start settings and another nominal track: the same race, the same program.
    other = batched_race(EnvConfig(race_start_prob=0.5, init_pos_noise=2.0, track_bank=True),
                         make_params(QUAD, course.replace(pos=course.pos + 1.0)), steps, 1, _climb_from)
    a, b = first((), tracks), other((), tracks)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert list(a.success) == [True, False]
    program = _race_program(race_config(EnvConfig(), steps), steps, 1, _climb_from, False)
    assert program._cache_size() == 1
    assert _race_program(race_config(EnvConfig(), steps), steps, 2, _climb_from, False) is not program  # 2 laps
    heavier = batched_race(EnvConfig(), make_params(paper_quad(3.3), course), steps, 1, _climb_from)((), tracks)
    assert list(heavier.gates_passed) != list(a.gates_passed) or float(heavier.lap_time[0]) != float(a.lap_time[0])


def test_a_race_that_stops_when_all_have_ended_gives_the_full_length_figures():
    course = _climb_course()
    climb = lambda s, o, k: jnp.ones(4)  # noqa: E731
    tracks = stack_tracks([course, course.replace(pos=course.pos.at[1, 0].add(5.0)),
                           course.replace(pos=course.pos.at[1, 2].add(2000.0))])  # ends early / crashes / times out
    steps = race_steps(tracks, 1, 6.0, EnvConfig().sim.ctrl_dt)
    params = make_params(QUAD, course)
    short = race_many(batched_race(EnvConfig(), params, steps, 1, lambda: climb), (), tracks)
    full, _ = batched_race(EnvConfig(), params, steps, 1, lambda: climb, record=True)((), tracks)
    assert list(short.success) == [True, False, False] and list(short.crashed) == [False, True, False]
    for a, b in zip(jax.tree.leaves(short), jax.tree.leaves(jax.device_get(full))):
        np.testing.assert_array_equal(a, b)


def test_each_crash_is_named():
    course = _climb_course()
    up = course.rot[0]
    beside = make_track([[0, 0, 4.0], [0, 30.0, 4.0]], rot=np.stack([up, np.eye(3)]), start_pos=[0, 0, 1.0],
                        start_yaw=0.0, closed=False)  # gate 2's plane is never crossed: up and out of the box
    tracks = stack_tracks([course, course.replace(pos=course.pos.at[1, 0].add(5.0)), beside,
                           course.replace(pos=course.pos.at[1, 0].add(1.0))])
    steps = race_steps(tracks, 1, 6.0, EnvConfig().sim.ctrl_dt)
    params = make_params(QUAD, course)
    climb = race_many(batched_race(EnvConfig(), params, steps, 1, lambda: lambda s, o, k: jnp.ones(4)), (), tracks)
    fall = race_many(batched_race(EnvConfig(), params, steps, 1, lambda: lambda s, o, k: -jnp.ones(4)), (), tracks)
    assert [r["crash"] for r in rows(climb)] == ["", "missed gate", "out of bounds", "gate frame"]
    assert {r["crash"] for r in rows(fall)} == {"ground"}
    assert aggregate(climb)["crash_kinds"] == {"gate frame": 1, "missed gate": 1, "out of bounds": 1}


def test_crash_places_name_the_gate_heading_for_and_the_first_lap():
    from types import SimpleNamespace
    # 11-gate circuits: crashed heading for G1 from the start (0 passed), for G2 (1 passed), for G1 again
    # at the end of the first lap (11), for G3 in the third lap (24); one race finished (45 passed)
    result = SimpleNamespace(crashed=np.array([True, True, True, True, False]),
                             gates_passed=np.array([0, 1, 11, 24, 45]))
    places = crash_places(result, np.full(5, 11))
    assert places == {"crash_gates": {"1": 2, "2": 1, "3": 1}, "first_lap_crashes": 3}
    assert crash_places(SimpleNamespace(crashed=np.zeros(2, bool), gates_passed=np.array([3, 4])),
                        np.array([4, 4])) == {"crash_gates": {}, "first_lap_crashes": 0}


def test_course_time_ratio_counts_only_courses_both_finished():
    from droneracing.reproduce import _ratio_to_optimal
    races = [{"success": True, "lap_time_s": 6.0}, {"success": False, "lap_time_s": None},
             {"success": True, "lap_time_s": 10.0}, {"success": True, "lap_time_s": 9.0}]
    r = _ratio_to_optimal(races, [4.0, 4.0, 5.0, None])  # the planner failed on course 3
    assert r["optimal_courses_flown"] == 2 and r["mean_ratio_to_time_optimal"] == pytest.approx((1.5 + 2.0) / 2)
    assert r["mean_time_optimal_s_on_those"] == pytest.approx(4.5)
    assert _ratio_to_optimal(races[1:2], [4.0])["mean_ratio_to_time_optimal"] is None


def test_table2_first_lap_crashes_from_the_summary_or_its_races():
    from droneracing.table_runs import first_lap_per_1000
    races = [{"crashed": True, "gates_passed": 3, "gates": 11}, {"crashed": True, "gates_passed": 11, "gates": 11},
             {"crashed": True, "gates_passed": 12, "gates": 11}, {"crashed": False, "gates_passed": 44, "gates": 11}]
    assert first_lap_per_1000({"tracks": 4, "races": races}) == 500.0  # crashed heading for G1..G11 of lap 1
    assert first_lap_per_1000({"tracks": 4, "races": races, "first_lap_crashes": 1}) == 250.0  # the summary's own


def test_the_evaluation_of_a_run_on_perturbed_tracks_flies_its_nominal_track():
    import dataclasses

    from droneracing.ppo.report import make_evaluator
    from droneracing.ppo.train import make_train
    cfg = PPOConfig(track="alphapilot", track_sampler="perturbed", track_level=1.0, num_envs=16, num_steps=8,
                    hidden=(16, 16), eval_max_lap_s=2.0)
    perturbed = make_train(cfg)
    ts = perturbed.init(jax.random.PRNGKey(0))
    fixed = make_train(dataclasses.replace(cfg, track_sampler="fixed"))
    ro_p, _ = make_evaluator(perturbed, 1)(ts.net_params, ts.stats)
    ro_f, _ = make_evaluator(fixed, 1)(ts.net_params, ts.stats)
    np.testing.assert_array_equal(ro_p.states, ro_f.states)  # the same policy on the same (nominal) track


def test_sampled_track_files_are_the_courses_evaluate_draws(tmp_path):
    from droneracing.multitrack import perturbed_tracks, random_tracks, sample_track_files
    from droneracing.ppo.evaluation import load_track_dir
    paths = sample_track_files(tmp_path / "r", random_tracks=3, level=0.7, seed=4, gates=9, gate_size=1.2, twr=5.0)
    assert [p.name for p in paths] == ["random_0000.yaml", "random_0001.yaml", "random_0002.yaml"]
    drawn = random_tracks(jax.random.PRNGKey(4), 3, 9, 0.7, 1.2)  # what `evaluate --random-tracks 3 --seed 4` races
    loaded = load_track_dir(tmp_path / "r")
    for i, (_, t, meta) in enumerate(loaded):
        assert not t.closed and t.num_gates == 9 and meta["thrust_to_weight"] == 5.0
        np.testing.assert_allclose(t.pos, drawn.pos[i], atol=1e-4)
        np.testing.assert_allclose(t.rot, drawn.rot[i], atol=1e-5)
        np.testing.assert_allclose(t.size, 1.2)
        np.testing.assert_allclose(t.start_pos, drawn.start_pos[i], atol=1e-4)
    nominal, _ = get_track("alphapilot")
    sample_track_files(tmp_path / "p", track="alphapilot", randomize_gates=0.5, samples=2, seed=1)
    drawn = perturbed_tracks(jax.random.PRNGKey(1), 2, nominal, 0.5, (1.0, 1.0, 0.5, 0.3))
    loaded = load_track_dir(tmp_path / "p")
    assert [name for name, _, _ in loaded] == ["perturbed_0000.yaml", "perturbed_0001.yaml"]
    for i, (_, t, meta) in enumerate(loaded):
        assert t.closed and meta["thrust_to_weight"] == 6.4  # the track's own
        np.testing.assert_allclose(t.pos, drawn.pos[i], atol=1e-4)
        np.testing.assert_allclose(t.rot, drawn.rot[i], atol=1e-5)
        assert 0.0 < np.max(np.abs(t.pos - nominal.pos)) <= 0.5 + 1e-4  # displaced, within half the 1 m bound
    with pytest.raises(ValueError, match="already holds track files"):  # never over a user's files
        sample_track_files(tmp_path / "p", random_tracks=1)

"""The racing environment's contract: auto-reset, flags, lap timing, reproducibility, batching."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import GRAVITY, paper_quad, to_vector
from droneracing.core.env import (
    EnvConfig,
    action_to_thrust,
    demo_pool,
    make_env,
    make_params,
    start_shares,
    thrust_to_action,
)
from droneracing.core.rewards import reward_params
from droneracing.core.track import get_track, make_track
from droneracing.evaluation.rollout import Rollout, evaluate, split_times, summarize

QUAD = paper_quad(3.3)
HOVER = thrust_to_action(QUAD, QUAD.mass * GRAVITY / 4.0)
SPLIT_S = make_params(QUAD, get_track("split_s")[0])


def coast(env, params, state, vel, n, key=jax.random.PRNGKey(0)):
    """Step n times with hover thrust from a state moving at constant velocity ``vel``."""
    state = state.replace(quad=state.quad.replace(vel=jnp.asarray(vel, jnp.float32)))
    out, step = [], jax.jit(env.step)
    for i in range(n):
        state, obs, r, term, trunc, info = step(jax.random.fold_in(key, i), params, state, jnp.full(4, HOVER))
        out.append((state, r, term, trunc, info))
    return out


def test_action_mapping_covers_the_rotor_range():
    np.testing.assert_allclose(action_to_thrust(QUAD, jnp.array([-1.0, 1.0, 0.0, 5.0])),
                               [0.0, QUAD.thrust_max, QUAD.thrust_max / 2, QUAD.thrust_max], rtol=1e-6)


def test_passing_gates_and_interpolated_lap_time():
    # A closed two-gate track along x; fly at 10 m/s straight through gate 0 then gate 1 is 20 m away.
    track = make_track([[0.0, 0.0, 2.0], [20.0, 0.0, 2.0]], yaw=[0.0, 0.0], start_pos=[-1.05, 0.0, 2.0],
                       start_yaw=0.0)
    params = make_params(QUAD, track)
    env = make_env(EnvConfig(init="start", max_steps=10_000))
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    out = coast(env, params, state, [10.0, 0.0, 0.0], 8)
    # Gate 0 (x = 0) is crossed 1.05 / 10 = 0.105 s in: during step 6 (0.10-0.12 s), at frac 0.25.
    passed = [bool(o[4].gate_passed) for o in out]
    assert passed == [False] * 5 + [True] + [False] * 2
    assert float(out[5][4].cross_time) == pytest.approx(0.105, abs=1e-4)
    assert float(out[5][0].lap_start) == pytest.approx(0.105, abs=1e-4)
    assert int(out[5][0].next_gate) == 1 and not any(bool(o[2]) for o in out)


def test_crash_terminates_and_auto_resets_with_the_crash_reward():
    env = make_env(EnvConfig(init="start"))
    state, obs0 = env.reset(jax.random.PRNGKey(0), SPLIT_S)
    state = state.replace(quad=state.quad.replace(pos=jnp.array([-5.0, -4.5, 0.001])))
    nxt, obs, r, term, trunc, info = jax.jit(env.step)(jax.random.PRNGKey(1), SPLIT_S, state, jnp.full(4, -1.0))
    assert bool(term) and not bool(trunc) and bool(info.crashed)
    assert float(info.final_state.quad.pos[2]) < 0.0
    # reset: back at the start, counters cleared, obs is the reset obs
    np.testing.assert_allclose(nxt.quad.pos, SPLIT_S.track.start_pos)
    assert int(nxt.steps) == 0
    np.testing.assert_allclose(obs, obs0, atol=1e-6)
    d_g = np.linalg.norm(np.asarray(info.final_state.quad.pos) - np.asarray(SPLIT_S.track.pos[0]))
    assert float(info.terms.crash) == pytest.approx(-min((d_g / 1.6) ** 2, 20.0), rel=1e-4)
    assert float(info.terms.collision) == -1.0 and float(info.terms.gate) == 0.0


def test_crash_penalties_and_gate_bonus_are_paid_per_event():
    params = SPLIT_S.replace(reward=reward_params(progress=0.0, crash=0.0, crash_penalty=3.0, gate_bonus=2.0))
    env = make_env(EnvConfig(init="start"))
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(env.step)
    # a crash into the ground pays exactly -3
    low = state.replace(quad=state.quad.replace(pos=jnp.array([-5.0, -4.5, 0.001])))
    *_, r, term, _, info = step(jax.random.PRNGKey(1), params, low, jnp.full(4, -1.0))
    assert bool(term) and float(r) == pytest.approx(-3.0)
    # ... and with crash_speed 0.5 s, another 0.5 s times the speed at the crash
    fast = low.replace(quad=low.quad.replace(vel=jnp.array([0.0, 3.0, -4.0])))
    paid = params.replace(reward=params.reward.replace(crash_speed=jnp.float32(0.5)))
    *_, r, term, _, info = step(jax.random.PRNGKey(1), paid, fast, jnp.full(4, -1.0))
    speed = float(jnp.linalg.norm(info.final_state.quad.vel))
    assert bool(term) and speed > 5.0 and float(info.terms.impact) == pytest.approx(-speed)
    assert float(r) == pytest.approx(-3.0 - 0.5 * speed, rel=1e-5)
    # flying through G1's centre along its normal earns exactly +2
    g = params.track.pos[0]
    near = state.replace(quad=state.quad.replace(pos=g - jnp.array([0.05, 0.0, 0.0]), vel=jnp.array([10.0, 0.0, 0.0])))
    *_, r, term, _, info = step(jax.random.PRNGKey(1), params, near, jnp.zeros(4))
    assert bool(info.gate_passed) and not bool(term)
    assert float(info.terms.gate) == 1.0 and float(r) == pytest.approx(2.0)


def test_time_limit_truncates_not_terminates():
    env = make_env(EnvConfig(init="start", max_steps=3))
    state, _ = env.reset(jax.random.PRNGKey(0), SPLIT_S)
    flags = [(bool(o[2]), bool(o[3])) for o in coast(env, SPLIT_S, state, [0.0, 0.0, 0.0], 3)]
    assert flags == [(False, False), (False, False), (False, True)]


def test_reward_is_the_weighted_sum_of_named_terms():
    params = SPLIT_S.replace(reward=reward_params(progress=2.0, approach=0.7, safety=0.5, body_rate=0.01, crash=1.0,
                                                   d_max=5.0))
    env = make_env(EnvConfig(init="start"))
    state, _ = env.reset(jax.random.PRNGKey(0), params)
    _, _, r, _, _, info = jax.jit(env.step)(jax.random.PRNGKey(1), params, state, jnp.array([1.0, -1.0, 0.5, 0.2]))
    t = info.terms
    expected = 2.0 * t.progress + 0.7 * t.approach + 0.5 * t.safety - 0.01 * t.body_rate + t.crash
    params = params.replace(reward=params.reward.replace(crash_penalty=jnp.float32(4.0), gate_bonus=jnp.float32(1.5),
                                                         crash_speed=jnp.float32(2.0)))
    _, _, r2, _, _, _ = jax.jit(env.step)(jax.random.PRNGKey(1), params, state, jnp.array([1.0, -1.0, 0.5, 0.2]))
    assert float(r2) == pytest.approx(float(r), rel=1e-6)  # neither event happened
    assert float(r) == pytest.approx(float(expected), rel=1e-5)
    assert float(t.body_rate) > 0.0 and float(t.safety) < 0.0 and float(t.approach) != 0.0


def test_same_key_same_rollout_and_vmap_equals_loop():
    env = make_env(EnvConfig())
    keys = jax.random.split(jax.random.PRNGKey(7), 4)
    actions = jax.random.uniform(jax.random.PRNGKey(8), (4, 4), minval=-1, maxval=1)

    def run(key, action):
        def body(carry, k):
            state, _ = carry
            state, obs, *_ = env.step(k, SPLIT_S, state, action)
            return (state, obs), None

        (state, obs), _ = jax.lax.scan(body, env.reset(key, SPLIT_S), jax.random.split(key, 5))
        return to_vector(state.quad), obs

    batched = jax.jit(jax.vmap(run))(keys, actions)
    for i in range(4):
        one = jax.jit(run)(keys[i], actions[i])
        np.testing.assert_allclose(one[0], batched[0][i], atol=1e-5)
        np.testing.assert_allclose(one[1], batched[1][i], atol=1e-4)
    again = jax.jit(jax.vmap(run))(keys, actions)
    np.testing.assert_array_equal(batched[0], again[0])


def test_distributed_init_covers_every_segment_at_hover():
    env = make_env(EnvConfig(init="distributed"))
    states, _ = jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.PRNGKey(0), 512), SPLIT_S)
    assert set(np.asarray(states.next_gate).tolist()) == set(range(7))
    np.testing.assert_allclose(states.quad.vel, 0.0)
    assert float(jnp.min(states.quad.pos[:, 2])) >= 0.5
    # every start is at least init_behind (1 m) behind the plane of the gate it must pass next
    t = SPLIT_S.track
    behind = jnp.einsum("ni,ni->n", states.quad.pos - t.pos[states.next_gate], t.normal[states.next_gate])
    assert float(behind.max()) <= -1.0 + 1e-5
    # about one start in eight (7 segments + the race start) is the race start itself
    at_start = np.all(np.isclose(np.asarray(states.quad.pos), np.asarray(t.start_pos)), axis=1)
    assert 0.07 < at_start.mean() < 0.19
    assert np.all(np.asarray(states.next_gate)[at_start] == 0)


def test_pool_states_are_used_with_their_probability():
    env = make_env(EnvConfig(init="distributed"))
    pool = SPLIT_S.pool
    special = pool.quad.replace(pos=jnp.array([[1.0, 2.0, 3.0]]), vel=jnp.array([[4.0, 0.0, 0.0]]))
    params = SPLIT_S.replace(pool=pool.replace(quad=special, next_gate=jnp.array([3]), count=jnp.int32(1),
                                                prob=jnp.float32(0.5)))
    states, _ = jax.vmap(env.reset, (0, None))(jax.random.split(jax.random.PRNGKey(0), 1000), params)
    from_pool = np.asarray(states.quad.vel[:, 0]) == 4.0
    assert 0.4 < from_pool.mean() < 0.6
    assert np.all(np.asarray(states.next_gate)[from_pool] == 3)


def test_race_starts_take_their_share_and_leave_the_other_resets_as_they_were():
    pool = SPLIT_S.pool
    params = SPLIT_S.replace(pool=pool.replace(quad=pool.quad.replace(vel=jnp.array([[4.0, 0.0, 0.0]])),
                                               next_gate=jnp.array([3]), count=jnp.int32(1), prob=jnp.float32(1.0)))
    keys = jax.random.split(jax.random.PRNGKey(3), 4000)
    reset = lambda cfg: jax.vmap(make_env(cfg).reset, (0, None))(keys, params)[0]  # noqa: E731
    plain, raced = reset(EnvConfig(init="distributed")), reset(EnvConfig(init="distributed", race_start_prob=0.3))
    at_rest = np.asarray(raced.quad.vel[:, 0]) != 4.0  # every other reset is the pooled state
    assert abs(at_rest.mean() - 0.3) < 0.03  # 4 standard errors at n = 4000
    np.testing.assert_allclose(np.asarray(raced.quad.pos)[at_rest], np.broadcast_to(SPLIT_S.track.start_pos,
                                                                                   (at_rest.sum(), 3)))
    np.testing.assert_allclose(np.asarray(raced.quad.vel)[at_rest], 0.0)
    assert np.all(np.asarray(raced.next_gate)[at_rest] == 0)
    for a, b in zip(jax.tree.leaves(plain.quad), jax.tree.leaves(raced.quad)):
        np.testing.assert_array_equal(np.asarray(a)[~at_rest], np.asarray(b)[~at_rest])


def test_start_shares_are_what_the_probabilities_say():
    # pool.prob 0.5 with a trajectory share set but no trajectory states: half the resets from the pool
    # (drawing from it whenever u < 0.25 + 0.75 * 0.5 gave 62.5%); with 10 trajectory states, a quarter
    # from them and 0.75 * 0.5 = 37.5% from the pool.
    env = make_env(EnvConfig(init="distributed"))
    pool, keys = SPLIT_S.pool, jax.random.split(jax.random.PRNGKey(1), 20_000)
    pooled = pool.replace(quad=pool.quad.replace(vel=jnp.array([[4.0, 0.0, 0.0]])), count=jnp.int32(1),
                          prob=jnp.float32(0.5))
    shown = jax.tree.map(lambda x: jnp.repeat(x, 10, axis=0),
                         pool.quad).replace(vel=jnp.tile(jnp.array([[0.0, 7.0, 0.0]]), (10, 1)))
    for demo, want_demo, want_pool in [(SPLIT_S.demo.replace(prob=jnp.float32(0.25)), 0.0, 0.5),
                                       (demo_pool(shown, jnp.zeros(10, jnp.int32), 0.25), 0.25, 0.375)]:
        params = SPLIT_S.replace(pool=pooled, demo=demo)
        states, _ = jax.vmap(env.reset, (0, None))(keys, params)
        vel = np.asarray(states.quad.vel)
        assert abs((vel[:, 0] == 4.0).mean() - want_pool) < 0.012  # 3.4 standard errors at n = 20,000
        assert abs((vel[:, 1] == 7.0).mean() - want_demo) < 0.012
        np.testing.assert_allclose(start_shares(params.pool, params.demo), (want_demo, want_pool))


def test_evaluate_a_straight_open_course():
    # Two gates along x; a policy that tilts nowhere and hovers never reaches them: no crash, 0 gates.
    track = make_track([[5.0, 0.0, 2.0], [10.0, 0.0, 2.0]], yaw=[0.0, 0.0], closed=False)
    params = make_params(QUAD, track)
    roll = evaluate(EnvConfig(), params, lambda s, o, k: jnp.full(4, HOVER), laps=1, max_time=1.0)
    s = summarize(roll, 1)
    assert s["gates_passed"] == 0 and not s["crashed"] and s["duration_s"] == pytest.approx(1.0)
    assert roll.states.shape == (51, 13) and roll.thrusts.shape == (51, 4)


def test_reset_to_a_flying_state_observes_its_acceleration():
    env = make_env(EnvConfig())
    quad = SPLIT_S.pool.quad
    falling = jax.tree.map(lambda x: x[0], quad).replace(thrust=jnp.zeros(4))  # rotors off: free fall
    state, obs = env.reset_to(SPLIT_S, falling, jnp.int32(2))
    np.testing.assert_allclose(state.acc, [0.0, 0.0, -GRAVITY], atol=1e-5)
    np.testing.assert_allclose(obs[3:6], [0.0, 0.0, -GRAVITY], atol=1e-5)
    assert int(state.next_gate) == 2


def test_episode_clock_does_not_drift():
    env = make_env(EnvConfig(init="start", max_steps=10_000))
    state, _ = env.reset(jax.random.PRNGKey(0), SPLIT_S)
    state = state.replace(steps=jnp.int32(4999), time=jnp.float32(4999 * 0.02))
    nxt, *_ = jax.jit(env.step)(jax.random.PRNGKey(1), SPLIT_S, state, jnp.full(4, HOVER))
    assert float(nxt.time) == pytest.approx(100.0, abs=1e-5)  # summing 0.02 in float32 gives 99.995


def test_split_times_cut_flying_laps_at_gate_1():
    # lead-in to gate 1 at 1.0 s, one lap of three gates, then a crash before gate 3 of the second
    t = np.array([1.0, 1.5, 2.25, 3.0, 3.5])
    roll = Rollout(t=np.zeros(1), states=np.zeros((1, 13)), thrusts=np.zeros((1, 4)), lap_times=[2.0], crashed=True,
                   gates_passed=5, gate_index=[0, 1, 2, 0, 1], gate_offsets=np.zeros((5, 2)), gate_sizes=np.ones(5),
                   gate_times=t, first_crossing_time=1.0, gate_margins=np.zeros(5), clearance=np.zeros(1))
    assert split_times(roll) == [[0.5, 0.75, 0.75], [0.5]]
    assert split_times(dataclasses.replace(roll, gate_index=[1, 2, 1, 2, 1])) == []  # gate 1 never passed

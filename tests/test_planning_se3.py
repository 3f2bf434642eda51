"""SE(3) tracking of a min-snap reference in the JAX simulator."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.baselines.minsnap import MinSnapConfig, plan_min_snap
from droneracing.baselines.se3 import make_tracking_policy, reference_from_plan, sample
from droneracing.core.dynamics import QuadState, SimConfig, make_step, paper_quad


class FakeEnvState(NamedTuple):
    quad: QuadState
    time: jax.Array


def test_se3_tracks_min_snap_lap(five_gates):
    params = paper_quad(3.3)
    track = five_gates
    plan = plan_min_snap(track, params, MinSnapConfig(opt_iters=10, refine_iters=0))
    ref = reference_from_plan(plan, params)
    policy = jax.jit(make_tracking_policy(ref, params))
    step = make_step(SimConfig())
    x0 = jnp.asarray(plan.states[0], jnp.float32)
    state = FakeEnvState(QuadState(x0[:3] + jnp.array([0.1, -0.1, 0.0]), x0[3:7], x0[7:10], x0[10:13],
                                   jnp.asarray(plan.thrusts[0], jnp.float32)), jnp.float32(0.0))

    def body(s, _):
        a = policy(s, None, jax.random.key(0))
        cmd = params.thrust_min + 0.5 * (a + 1.0) * (params.thrust_max - params.thrust_min)
        s = FakeEnvState(step(params, s.quad, cmd), s.time + 0.02)
        return s, (s.quad.pos, s.time)

    n = int(1.5 * plan.lap_time / 0.02)  # one and a half laps: the reference wraps around
    _, (pos, t) = jax.lax.scan(body, state, None, length=n)
    ref_pos = jax.vmap(lambda tt: sample(ref, tt).pos)(t)
    err = np.linalg.norm(np.asarray(pos - ref_pos), axis=1)
    assert err[-n // 2:].max() < 0.1, err.max()  # initial 14 cm offset decays, then stays small


def test_allocation_gives_up_yaw_before_thrust():
    from droneracing.baselines.se3 import allocate
    from droneracing.core.dynamics import allocation_matrix
    params = paper_quad(3.3)
    a = np.asarray(allocation_matrix(params))
    hover = float(params.mass) * 9.81
    small = np.asarray(allocate(params, jnp.float32(hover), jnp.array([0.01, -0.02, 0.005])))
    np.testing.assert_allclose(a @ small, [hover, 0.01, -0.02, 0.005], rtol=1e-4, atol=1e-6)  # exact when it fits
    # A yaw torque of 1 N m needs 25 N per rotor pair (kappa = 0.01 m): far beyond f_max = 5.9 N.
    big = np.asarray(allocate(params, jnp.float32(hover), jnp.array([0.01, -0.02, 1.0])))
    assert big.min() >= -1e-5 and big.max() <= float(params.thrust_max) + 1e-5
    np.testing.assert_allclose((a @ big)[:3], [hover, 0.01, -0.02], rtol=1e-4, atol=1e-6)  # thrust, roll, pitch kept
    assert 0.0 < (a @ big)[3] < 1.0


def test_lead_in_starts_at_rest_and_reference_repeats_the_lap(five_gates):
    from droneracing.baselines.tracking import lead_in
    params = paper_quad(3.3)
    track = five_gates
    plan = plan_min_snap(track, params, MinSnapConfig(opt_iters=10, refine_iters=0))
    flight = lead_in(plan, track, params)
    k = len(flight.times) - len(plan.times)
    np.testing.assert_allclose(flight.states[0, :3], [-3.0, -2.0, 2.0], atol=1e-6)
    np.testing.assert_allclose(flight.states[0, 7:], 0.0, atol=1e-6)  # at rest
    np.testing.assert_allclose(flight.states[k], plan.states[0], atol=1e-6)  # joins the lap at gate 1
    assert flight.times[k] == flight.loop_start > 0 and np.all(np.diff(flight.times) > 0)
    assert flight.thrusts.max() <= float(params.thrust_max) + 1e-6
    ref = reference_from_plan(flight, params)
    t = jnp.array([0.3, 1.1]) * plan.lap_time
    after = jax.vmap(lambda tt: sample(ref, flight.loop_start + tt).pos)(t)
    later = jax.vmap(lambda tt: sample(ref, flight.loop_start + 2 * plan.lap_time + tt).pos)(t)
    np.testing.assert_allclose(np.asarray(after), np.asarray(later), atol=1e-3)
    np.testing.assert_allclose(np.asarray(sample(ref, jnp.float32(0.0)).pos), [-3.0, -2.0, 2.0], atol=1e-5)

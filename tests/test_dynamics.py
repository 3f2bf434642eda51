"""Physics of the quadrotor model against analytic cases and a high-accuracy ODE solver."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from droneracing.core.dynamics import (
    GRAVITY,
    QuadState,
    SimConfig,
    allocation_matrix,
    hover_state,
    make_derivative,
    make_step,
    mix,
    paper_quad,
    to_vector,
)
from droneracing.core.vecmath import quat_from_yaw, quat_mul, quat_to_rot, rotate

PARAMS = paper_quad(3.3)
STEP = jax.jit(make_step(SimConfig()))


def level(pos=(0.0, 0.0, 5.0), yaw=0.3):
    return hover_state(PARAMS, jnp.array(pos), quat_from_yaw(jnp.float32(yaw)))


def fly(state, thrust, n):
    for _ in range(n):
        state = STEP(PARAMS, state, thrust)
    return state


def test_hover_thrust_holds_the_drone_still():
    hover = float(PARAMS.mass) * GRAVITY / 4.0  # m g / 4 = 0.73 * 9.81 / 4 = 1.790 N per rotor
    s = fly(level(), jnp.full(4, hover), 100)  # 2 s
    np.testing.assert_allclose(s.pos, [0.0, 0.0, 5.0], atol=1e-5)
    np.testing.assert_allclose(s.vel, 0.0, atol=1e-5)
    np.testing.assert_allclose(s.ang_vel, 0.0, atol=1e-6)


def test_free_fall_matches_half_g_t_squared():
    s = fly(level(pos=(1.0, 2.0, 50.0)), jnp.zeros(4), 50)  # 1 s with rotors off
    np.testing.assert_allclose(s.pos, [1.0, 2.0, 50.0 - 0.5 * GRAVITY * 1.0 ** 2], atol=1e-4)
    np.testing.assert_allclose(s.vel, [0.0, 0.0, -GRAVITY], atol=1e-4)


@pytest.mark.parametrize("rotor, signs", [
    # eta = [l/sqrt2 (f1 - f2 - f3 + f4), l/sqrt2 (-f1 - f2 + f3 + f4), kappa (f1 - f2 + f3 - f4)]
    (0, (+1, -1, +1)), (1, (-1, -1, -1)), (2, (-1, +1, +1)), (3, (+1, +1, -1))])
def test_single_rotor_torque_signs_follow_the_mixing(rotor, signs):
    df = 0.1
    thrust = jnp.full(4, 1.0).at[rotor].add(df)
    c, eta = mix(PARAMS, thrust)
    arm = 0.17 / np.sqrt(2.0)
    np.testing.assert_allclose(c, (4.0 + df) / 0.73, rtol=1e-6)
    np.testing.assert_allclose(eta, np.array(signs) * np.array([arm, arm, 0.01]) * df, rtol=1e-5, atol=1e-9)
    # and the simulated body rates turn the same way
    s = fly(level(), jnp.full(4, float(PARAMS.mass) * GRAVITY / 4).at[rotor].add(df), 1)
    np.testing.assert_array_equal(np.sign(s.ang_vel), signs)


def test_allocation_matrix_inverts_the_mixing():
    f = jnp.array([1.0, 2.0, 3.0, 4.0])
    c, eta = mix(PARAMS, f)
    wrench = jnp.concatenate([PARAMS.mass * c[None], eta])
    np.testing.assert_allclose(jnp.linalg.solve(allocation_matrix(PARAMS), wrench), f, rtol=1e-4)


def _random_state(key):
    k = jax.random.split(key, 4)
    q = jax.random.normal(k[0], (4,))
    return QuadState(pos=jax.random.normal(k[1], (3,)), quat=q / jnp.linalg.norm(q),
                     vel=3.0 * jax.random.normal(k[2], (3,)), ang_vel=2.0 * jax.random.normal(k[3], (3,)),
                     thrust=jnp.zeros(4))


def test_rk4_matches_a_high_accuracy_ode_solution():
    state = _random_state(jax.random.PRNGKey(3))
    thrust = jnp.array([2.0, 3.0, 2.5, 1.5])
    f = make_derivative()
    def rhs(t, x):
        return np.asarray(f(PARAMS, jnp.asarray(x, jnp.float32), thrust), float)
    ref = solve_ivp(rhs, (0.0, 0.2), np.asarray(to_vector(state), float), rtol=1e-10, atol=1e-10).y[:, -1]
    s = state
    for _ in range(10):  # 10 control periods of 20 ms, 4 RK4 sub-steps each
        s = STEP(PARAMS, s, thrust)
    x = np.asarray(to_vector(s))
    ref[3:7] /= np.linalg.norm(ref[3:7])
    np.testing.assert_allclose(x, ref, atol=2e-4)


def test_rk4_converges_at_fourth_order():
    """Halving the step divides the error by about 2^4 = 16 (in float64 to see past round-off)."""
    with jax.enable_x64(True):
        p = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), PARAMS)
        s = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), _random_state(jax.random.PRNGKey(5)))
        thrust = jnp.array([2.0, 3.0, 2.5, 1.5], jnp.float64)
        def end(h):
            return to_vector(make_step(SimConfig(ctrl_dt=0.1, max_substep=h))(p, s, thrust))
        ref = end(0.1 / 256)
        errors = [float(jnp.linalg.norm(end(0.1 / n) - ref)) for n in (4, 8, 16)]
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 10.0) & (ratios < 24.0)), ratios


def test_quaternion_stays_unit_under_aggressive_inputs():
    s = _random_state(jax.random.PRNGKey(1))
    for i in range(200):
        s = STEP(PARAMS, s, jnp.array([4.0, 0.0, 4.0, 0.0]) if i % 2 else jnp.array([0.0, 4.0, 0.5, 3.0]))
    assert abs(float(jnp.linalg.norm(s.quat)) - 1.0) < 1e-6


def test_rotation_conventions():
    q = quat_from_yaw(jnp.float32(np.pi / 2))  # heading +y
    np.testing.assert_allclose(rotate(q, jnp.array([1.0, 0, 0])), [0.0, 1.0, 0.0], atol=1e-6)
    r = quat_to_rot(quat_mul(q, q))
    np.testing.assert_allclose(r @ jnp.array([1.0, 0, 0]), [-1.0, 0.0, 0.0], atol=1e-6)


def test_thrust_commands_are_clipped_to_rotor_limits():
    s = fly(level(), jnp.full(4, 1e3), 1)
    np.testing.assert_allclose(s.thrust, float(PARAMS.thrust_max))


def test_motor_lag_follows_a_first_order_response():
    cfg = SimConfig(motor_lag=True)
    step = jax.jit(make_step(cfg))
    s = level().replace(thrust=jnp.zeros(4))
    cmd = jnp.full(4, 2.0)
    s = step(PARAMS, s, cmd)  # after 20 ms: f = 2 (1 - exp(-0.02 / tau))
    np.testing.assert_allclose(s.thrust, 2.0 * (1.0 - np.exp(-0.02 / float(PARAMS.motor_tau))), rtol=1e-5)


def test_drag_slows_a_level_drone():
    step = jax.jit(make_step(SimConfig(drag=True)))
    s = level().replace(vel=jnp.array([10.0, 0.0, 0.0]))
    hover = jnp.full(4, float(PARAMS.mass) * GRAVITY / 4.0)
    s1 = step(PARAMS, s, hover)
    # dv/dt = -0.3 v along body x: v(0.02) = 10 exp(-0.006)
    np.testing.assert_allclose(s1.vel[0], 10.0 * np.exp(-0.3 * 0.02), rtol=1e-5)


def test_vmap_of_step_equals_a_loop():
    keys = jax.random.split(jax.random.PRNGKey(0), 8)
    states = jax.vmap(_random_state)(keys)
    thrust = jax.random.uniform(jax.random.PRNGKey(1), (8, 4), maxval=4.0)
    batched = jax.vmap(STEP, in_axes=(None, 0, 0))(PARAMS, states, thrust)
    for i in range(8):
        one = STEP(PARAMS, jax.tree.map(lambda x: x[i], states), thrust[i])
        np.testing.assert_allclose(to_vector(one), jax.vmap(to_vector)(batched)[i], atol=1e-6)


def test_gradients_through_a_step_are_finite():
    s = _random_state(jax.random.PRNGKey(2))
    g = jax.grad(lambda u: jnp.sum(STEP(PARAMS, s, u).pos ** 2))(jnp.full(4, 1.5))
    assert np.all(np.isfinite(g)) and np.any(g != 0)

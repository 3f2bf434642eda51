"""Time-optimal planner: CasADi twin of the dynamics, hand-bounded case, comparisons."""

import math

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.baselines.casadi_model import rk4_step_sx
from droneracing.baselines.minsnap import MinSnapConfig, plan_min_snap
from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.baselines.trajectory import attach_resim
from droneracing.core.dynamics import make_derivative, paper_quad, rk4
from droneracing.core.track import make_track


def test_casadi_step_equals_jax_rk4():
    params = paper_quad(3.3)
    step = rk4_step_sx(params)
    f = make_derivative(False)
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        p64 = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), params)
        for _ in range(20):
            x = np.r_[rng.normal(size=3), rng.normal(size=4), 3 * rng.normal(size=3), 5 * rng.normal(size=3)]
            x[3:7] /= np.linalg.norm(x[3:7])
            u = rng.uniform(0.0, float(params.thrust_max), 4)
            dt = float(rng.uniform(0.005, 0.05))
            ref = np.array(rk4(f, p64, jnp.asarray(x), jnp.asarray(u), dt))
            ref[3:7] /= np.linalg.norm(ref[3:7])
            np.testing.assert_allclose(np.asarray(step(x, u, dt)).ravel(), ref, rtol=1e-9, atol=1e-9)


def _line_track():
    return make_track([[10.0, 0.0, 3.0], [20.0, 0.0, 3.0]], yaw=0.0, start_pos=[0.0, 0.0, 3.0], start_yaw=0.0,
                      closed=False)


def test_straight_line_time_near_bang_bang_bound():
    params = paper_quad(3.3)
    plan = plan_time_optimal(_line_track(), params, TimeOptConfig(gate_mode="disc", tol=0.3))
    assert plan.extras["success"], plan.solver_status
    # Lower bound: from rest, the largest horizontal acceleration that still holds altitude is
    # a = sqrt((4 f_max / m)^2 - g^2) = g sqrt(3.3^2 - 1) = 30.85 m/s^2, over 20 - 0.3 m:
    # t >= sqrt(2 * 19.7 / 30.85) = 1.130 s. Rotating to the tilt costs a little on top.
    a = 9.81 * math.sqrt(3.3 ** 2 - 1)
    bound = math.sqrt(2 * (20.0 - 0.3) / a)
    assert bound - 1e-3 <= plan.lap_time <= 1.15 * bound
    assert np.max(plan.extras["node_gate_error"]) <= 0.3 + 1e-4


def test_small_closed_lap_faster_than_min_snap_and_resim_close(five_gates):
    params = paper_quad(3.3)
    track = five_gates
    to = plan_time_optimal(track, params)
    ms = plan_min_snap(track, params, MinSnapConfig(opt_iters=10, refine_iters=0))
    assert to.extras["success"]
    assert to.lap_time <= ms.lap_time
    q = np.linalg.norm(to.states[:, 3:7], axis=1)
    np.testing.assert_allclose(q, 1.0, atol=1e-6)  # normalization inside the transcription
    np.testing.assert_allclose(to.states[-1], to.states[0], atol=1e-6)  # periodic lap
    attach_resim(params, track, to)
    # The judge's rule: each crossing inside the opening less the body (0.8 - 0.2335 m on either
    # axis, so at most 0.80 m from the centre), plus open-loop drift.
    assert np.max(to.resim_gate_error) < 0.5665 * math.sqrt(2) + 0.15
    assert np.max(to.extras["node_gate_error"]) > 0.3  # it uses more of the opening than CPC's 0.3 m disc


def test_node_doubling_changes_lap_little(five_gates):
    params = paper_quad(3.3)
    track = five_gates
    a = plan_time_optimal(track, params).lap_time
    b = plan_time_optimal(track, params, TimeOptConfig(nodes_per_m=2 / 0.3)).lap_time
    assert abs(a - b) / b < 0.01


def test_opening_mode_crosses_inside_with_margin(five_gates):
    params = paper_quad(3.3)
    track = five_gates
    plan = plan_time_optimal(track, params, TimeOptConfig(gate_mode="opening", margin=0.4))
    local = np.einsum("gji,gj->gi", np.asarray(track.rot), plan.states[plan.gate_index, :3] - np.asarray(track.pos))
    np.testing.assert_allclose(local[:, 0], 0.0, atol=1e-5)
    assert np.all(np.abs(local[:, 1:]) <= 0.4 + 1e-5)


def test_disc_mode_crosses_the_gate_plane_within_tol(five_gates):
    params = paper_quad(3.3)
    track = five_gates
    sphere = plan_time_optimal(track, params, TimeOptConfig(gate_mode="tolerance"))
    disc = plan_time_optimal(track, params, TimeOptConfig(gate_mode="disc"))
    local = np.einsum("gji,gj->gi", np.asarray(track.rot), disc.states[disc.gate_index, :3] - np.asarray(track.pos))
    np.testing.assert_allclose(local[:, 0], 0.0, atol=1e-5)  # the node is on the plane ...
    assert np.max(disc.gate_error) <= 0.3 + 1e-4  # ... so the crossing is within tol
    assert disc.lap_time >= sphere.lap_time - 1e-6  # a tighter constraint never helps
    normal_speed = np.einsum("gi,gi->g", np.asarray(track.normal), disc.states[disc.gate_index, 7:10])
    speed = np.linalg.norm(disc.states[disc.gate_index, 7:10], axis=1)
    assert np.all(normal_speed >= 0.5 * speed - 1e-4)  # through the gate within 60 deg of its normal, not along it

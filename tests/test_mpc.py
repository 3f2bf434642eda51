"""The tracking MPC (droneracing.baselines.mpc): references, the time index, flights through the judge."""

import numpy as np
import pytest

from droneracing.baselines.mpc import (
    MPCConfig,
    MPCController,
    _env_functions,
    fly_mpc,
    reference_for_plan,
    reference_from_arrays,
    reference_from_csv,
)
from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.baselines.tracking import reduce_thrust
from droneracing.core.dynamics import paper_quad, to_vector
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.files import write_trajectory_csv
from droneracing.core.track import make_track
from droneracing.evaluation.rollout import summarize

QUAD = paper_quad(3.3)
DT = EnvConfig().sim.ctrl_dt


def straight_course():
    """An open course with gates 20 and 25 m ahead of the start: the 2 s flights below stay far from them."""
    return make_track([[20.0, 0.0, 2.0], [25.0, 0.0, 2.0]], yaw=[0.0, 0.0], size=1.6, start_pos=[0.0, 0.0, 2.0],
                      start_yaw=0.0, closed=False)


@pytest.fixture(scope="module")
def forward_flight():
    """(t, states, thrusts) of 2 s the environment flies open loop from the start at rest: hover, pitch
    forward about 0.16 rad and stop the rotation, then hold the collective that keeps the height."""
    hover = float(QUAD.mass * QUAD.gravity) / 4
    thrusts = np.full((100, 4), hover)
    pitch = np.array([-1.0, -1.0, 1.0, 1.0]) * 0.1  # positive torque about body y: thrust tilts to +x
    thrusts[10:15] += pitch
    thrusts[15:20] -= pitch
    thrusts[20:] /= np.cos(0.16)
    params = make_params(QUAD, straight_course())
    reset, step = _env_functions(EnvConfig())  # the very step a flight of fly_mpc takes
    state = reset(params)
    states = [np.asarray(to_vector(state.quad), float)]
    for u in thrusts:
        state, _, info, x = step(params, QUAD, state, np.asarray(u, np.float32))
        assert not bool(info.crashed)
        states.append(np.asarray(x, float))
    states = np.stack(states)
    return np.arange(101) * DT, states, np.concatenate([thrusts, thrusts[-1:]])


def test_forward_flight_moves_forward(forward_flight):
    _, states, _ = forward_flight
    assert states[-1, 0] > 1.5 and abs(states[-1, 2] - 2.0) < 0.3  # a reference worth tracking: forward, level


def test_reference_read_from_trajectory_csv(tmp_path, forward_flight):
    t, states, thrusts = forward_flight
    write_trajectory_csv(tmp_path / "trajectory.csv", t, states, thrusts)
    read, made = reference_from_csv(tmp_path / "trajectory.csv", QUAD), reference_from_arrays(t, states, thrusts, QUAD)
    assert float(read.period) == 0.0 and read.pos.shape == made.pos.shape
    for a, b in zip(read[3:], made[3:]):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-3)
    np.testing.assert_allclose(np.asarray(read.pos)[[0, -1]], states[[0, -1], :3], atol=1e-4)


def test_time_index_clamps_a_finite_reference_and_wraps_a_periodic_one():
    t = np.linspace(0.0, 3.0, 151)
    lap = t >= 1.0  # at rest for 1 s, then a circle of radius 2 m every 2 s
    phase = np.where(lap, np.pi * (t - 1.0), 0.0)
    states = np.zeros((len(t), 13))
    states[:, 0], states[:, 1], states[:, 2], states[:, 3] = 2 * np.cos(phase), 2 * np.sin(phase), 2.0, 1.0
    states[:, 7], states[:, 8] = -2 * np.pi * np.sin(phase) * lap, 2 * np.pi * np.cos(phase) * lap
    thrusts = np.full((len(t), 4), 2.0)
    periodic = MPCController(reference_from_arrays(t, states, thrusts, QUAD, period=2.0, loop_start=1.0), QUAD)
    x = states[0]
    now, later = periodic.horizon_reference(1.3, x)[0], periodic.horizon_reference(1.3 + 2 * 2.0, x)[0]
    np.testing.assert_allclose(now, later, atol=1e-3)
    assert np.linalg.norm(now[:3, -1] - now[:3, 0]) > 0.5  # the horizon moves along the circle
    finite = MPCController(reference_from_arrays(t, states, thrusts, QUAD), QUAD)
    end = finite.horizon_reference(10.0, x)[0]
    np.testing.assert_allclose(end, np.repeat(states[-1][:, None], end.shape[1], axis=1), atol=1e-4)
    with pytest.raises(ValueError, match="period"):
        reference_from_arrays(t, states, thrusts, QUAD, period=1.5, loop_start=1.0)


def test_both_solvers_solve_the_same_problem(forward_flight):
    t, states, thrusts = forward_flight
    ref = reference_from_arrays(t, states, thrusts, QUAD)
    x = states[40].copy()
    x[:3] += [0.05, -0.05, 0.03]  # off the reference: the thrusts differ from the reference's
    u = [MPCController(ref, QUAD, MPCConfig(solver=s, tol=1e-6, max_iter=100))(t[40], x) for s in ("ipopt", "sqp")]
    np.testing.assert_allclose(u[0], u[1], atol=1e-3)
    assert np.abs(u[0] - thrusts[40]).max() > 0.01


def test_mpc_tracks_what_the_simulator_flew(tmp_path, forward_flight):
    t, states, thrusts = forward_flight
    write_trajectory_csv(tmp_path / "trajectory.csv", t, states, thrusts)
    ref = reference_from_csv(tmp_path / "trajectory.csv", QUAD)
    flight = fly_mpc(ref, straight_course(), QUAD, QUAD, laps=1, max_time=1.5)  # a horizon before the end
    f = flight.figures()
    assert not f["crashed"] and f["crash_kind"] == "none" and len(flight.rollout.t) == 76
    assert f["rms_error_m"] < 1e-3 and f["max_error_m"] < 2e-3, f
    assert f["solves"] == 75 and f["solver_failures"] == 0


@pytest.mark.parametrize("mass_factor", [0.8, 1.2])
def test_mpc_flies_a_quadrotor_of_another_mass(forward_flight, mass_factor):
    """The model keeps the nominal mass; the flown quadrotor is 20% lighter or heavier."""
    t, states, thrusts = forward_flight
    world = QUAD.replace(mass=QUAD.mass * mass_factor)
    flight = fly_mpc(reference_from_arrays(t, states, thrusts, QUAD), straight_course(), world, QUAD, laps=1,
                     max_time=1.5)
    f = flight.figures()
    assert not f["crashed"] and len(flight.rollout.t) == 76
    assert 1e-3 < f["rms_error_m"] < 0.03 and f["max_error_m"] < 0.04, f  # the world is not the model, yet close


def test_commands_are_shares_of_the_model_rotor_range(forward_flight):
    """A flight controller sends u / thrust_max of its model; rotors 10% stronger than modelled make 10% more."""
    t, states, thrusts = forward_flight
    world = QUAD.replace(thrust_max=QUAD.thrust_max * 1.1)
    flight = fly_mpc(reference_from_arrays(t, states, thrusts, QUAD), straight_course(), world, QUAD, laps=1,
                     max_time=0.04)
    hover = float(QUAD.mass * QUAD.gravity) / 4  # what the MPC asks for at rest on the reference
    np.testing.assert_allclose(flight.rollout.thrusts[0], 1.1 * hover, rtol=1e-3)


def test_mpc_tracks_a_time_optimal_lap(five_gates):
    """Planned for 85% of the rotor thrust, flown on the full quadrotor, from rest through one timed lap."""
    weak = reduce_thrust(QUAD, 0.15)
    plan = plan_time_optimal(five_gates, weak, TimeOptConfig(clearance=0.1))
    flight = fly_mpc(reference_for_plan(plan, five_gates, weak), five_gates, QUAD, QUAD, laps=1,
                     env_cfg=EnvConfig(bounds_margin=10.0))
    f, s = flight.figures(), summarize(flight.rollout, 1)
    assert not f["crashed"] and s["laps_completed"] == 1 and s["gates_passed"] == 6
    assert abs(f["lap_times_s"][0] - plan.lap_time) < 0.02, (f["lap_times_s"], plan.lap_time)
    assert f["rms_error_m"] < 0.02 and f["max_error_m"] < 0.05, f
    assert f["peak_speed_mps"] > 10.0

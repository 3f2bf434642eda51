"""The tracking MPC (droneracing.baselines.mpc): references, the time index, flights through the judge, the
model's motor lag, drag and delay compensation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.baselines.casadi_model import model_step_sx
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
from droneracing.core.dynamics import SimConfig, from_vector, make_step, paper_quad, to_vector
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


_PLANNED: dict = {}
"""The five-gate plan of :func:`five_gate_lap`, planned once for this module's tests."""


@pytest.fixture
def five_gate_lap(five_gates):
    """(track, plan, reference): the lap of ``five_gates`` planned time-optimal for 85% of the rotor thrust,
    and its reference with the lead-in from rest."""
    if "lap" not in _PLANNED:
        weak = reduce_thrust(QUAD, 0.15)
        plan = plan_time_optimal(five_gates, weak, TimeOptConfig(clearance=0.1))
        _PLANNED["lap"] = five_gates, plan, reference_for_plan(plan, five_gates, weak)
    return _PLANNED["lap"]


def test_mpc_tracks_a_time_optimal_lap(five_gate_lap):
    """Planned for 85% of the rotor thrust, flown on the full quadrotor, from rest through one timed lap."""
    track, plan, reference = five_gate_lap
    flight = fly_mpc(reference, track, QUAD, QUAD, laps=1, env_cfg=EnvConfig(bounds_margin=10.0))
    f, s = flight.figures(), summarize(flight.rollout, 1)
    assert not f["crashed"] and s["laps_completed"] == 1 and s["gates_passed"] == 6
    assert abs(f["lap_times_s"][0] - plan.lap_time) < 0.02, (f["lap_times_s"], plan.lap_time)
    assert f["rms_error_m"] < 0.02 and f["max_error_m"] < 0.05, f
    assert f["peak_speed_mps"] > 10.0


@pytest.mark.parametrize("motor_lag, drag", [(False, True), (True, True)])
def test_casadi_model_step_equals_the_simulator_step(motor_lag, drag):
    """One control period of model_step_sx equals make_step's (float64) with the same sub-steps."""
    sim = SimConfig(motor_lag=motor_lag, drag=drag)
    step, model = jax.jit(make_step(sim)), model_step_sx(QUAD, sim.num_substeps, motor_lag, drag)
    rng = np.random.default_rng(2)
    with jax.enable_x64(True):
        p64 = jax.tree.map(lambda v: jnp.asarray(v, jnp.float64), QUAD)
        for _ in range(10):
            x = np.r_[rng.normal(size=3), rng.normal(size=4), 3 * rng.normal(size=3), 5 * rng.normal(size=3)]
            x[3:7] /= np.linalg.norm(x[3:7])
            f0, u = rng.uniform(0.0, float(QUAD.thrust_max), (2, 4))
            new = step(p64, from_vector(jnp.asarray(x), jnp.asarray(f0)), jnp.asarray(u))
            want = np.r_[np.asarray(to_vector(new)), np.asarray(new.thrust) if motor_lag else []]
            got = np.asarray(model(np.r_[x, f0] if motor_lag else x, u, sim.ctrl_dt)).ravel()
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_config_follows_the_simulator_unless_set():
    sim = SimConfig(motor_lag=True, drag=True)
    assert MPCConfig().resolved(sim) == MPCConfig(motor_lag=True, drag=True)
    assert MPCConfig(drag=False).resolved(sim) == MPCConfig(motor_lag=True, drag=False)
    assert MPCConfig().resolved(SimConfig()) == MPCConfig(motor_lag=False, drag=False)


def test_a_lagged_model_needs_the_produced_thrust(forward_flight):
    t, states, thrusts = forward_flight
    ref = reference_from_arrays(t, states, thrusts, QUAD)
    controller = MPCController(ref, QUAD, MPCConfig(motor_lag=True))
    assert controller.nx == 17
    with pytest.raises(ValueError, match="produced rotor thrusts"):
        controller(t[60], states[60])
    u = controller(t[60], states[60], thrusts[60])  # on the reference in its steady part, the motors at its thrust
    np.testing.assert_allclose(u, thrusts[60], atol=1e-3)


def test_modelling_lag_and_drag_flies_the_lap_that_a_rigid_body_model_crashes(five_gate_lap):
    """The world's simulator has motor lag and drag. The MPC that models both (by default: as the simulator)
    flies the time-optimal lap from rest, within 1.5 cm RMS; with the rigid-body model it crashes before gate 1."""
    track, plan, reference = five_gate_lap
    env = EnvConfig(bounds_margin=10.0, sim=SimConfig(motor_lag=True, drag=True))
    flight = fly_mpc(reference, track, QUAD, QUAD, laps=1, env_cfg=env)
    f, s = flight.figures(), summarize(flight.rollout, 1)
    assert not f["crashed"] and s["laps_completed"] == 1 and s["gates_passed"] == 6, f
    assert abs(f["lap_times_s"][0] - plan.lap_time) < 0.02, (f["lap_times_s"], plan.lap_time)
    assert f["rms_error_m"] < 0.015 and f["max_error_m"] < 0.05, f
    rigid = fly_mpc(reference, track, QUAD, QUAD, laps=1, env_cfg=env, mpc=MPCConfig(motor_lag=False, drag=False))
    g = rigid.figures()
    assert g["crashed"] and summarize(rigid.rollout, 1)["gates_passed"] == 0, g
    assert g["rms_error_m"] > 10 * f["rms_error_m"], (g, f)


def test_delay_compensation_tracks_through_a_command_latency(forward_flight):
    """With one control period of latency, solving from the state the model predicts under the command still in
    the delay line tracks the open-loop flight exactly (model = world); solving from the measurement lags it."""
    t, states, thrusts = forward_flight
    ref = reference_from_arrays(t, states, thrusts, QUAD)
    env = EnvConfig(latency=1)
    on, off = (fly_mpc(ref, straight_course(), QUAD, QUAD, laps=1, env_cfg=env, max_time=1.5,
                       mpc=MPCConfig(delay_compensation=c)).figures() for c in (True, False))
    assert not on["crashed"] and not off["crashed"]
    assert on["rms_error_m"] < 1e-3 and on["max_error_m"] < 2e-3, on
    assert off["rms_error_m"] > 0.01 and off["rms_error_m"] > 20 * on["rms_error_m"], (on, off)

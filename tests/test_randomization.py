"""Dynamics randomization, command latency, observation noise, the rate-command interface and the
model-mismatch races: checked against the nominal simulator and against analytic responses."""

import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import GRAVITY, SimConfig, hover_state, make_step, paper_quad
from droneracing.core.env import EnvConfig, hover_action, make_env, make_params
from droneracing.core.randomization import Randomization, draw_quad, mismatch
from droneracing.core.track import get_track
from droneracing.core.vecmath import quat_from_yaw
from droneracing.evaluation.races import make_race, mismatch_races

QUAD = paper_quad()
SPLIT_S = get_track("split_s")[0]


def _flight(cfg: EnvConfig, actions, key=jax.random.PRNGKey(3), params=None):
    """Quad states (T, ...) of a flight of ``actions`` (T, 4) from a reset with ``key``."""
    env = make_env(cfg)
    params = params or make_params(QUAD, SPLIT_S)

    @jax.jit
    def fly(key, actions, params):  # params an argument, not a constant the compiler folds into the program
        state, _ = env.reset(key, params)

        def body(state, a):
            nxt, *_ , info = env.step(jax.random.PRNGKey(0), params, state, a)
            return nxt, (info.final_state.quad, info.command)

        return jax.lax.scan(body, state, actions)[1]

    return jax.device_get(fly(key, jnp.asarray(actions, jnp.float32), params))


def _actions(n=60, seed=1):
    hover = float(hover_action(SimConfig(), QUAD)[0])
    return np.clip(hover + 0.15 * np.random.default_rng(seed).standard_normal((n, 4)), -1, 1).astype(np.float32)


def test_each_episode_draws_its_own_quadrotor_fixed_by_its_key():
    r = Randomization(mass=0.2, inertia=0.1, thrust=0.15, arm_length=0.05, latency=2)
    env = make_env(EnvConfig(randomize=r))
    params = make_params(QUAD, SPLIT_S)
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    state, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    again, _ = jax.vmap(env.reset, in_axes=(0, None))(keys, params)
    w = state.world
    assert len(np.unique(np.asarray(w.mass))) == 64  # every environment its own
    np.testing.assert_array_equal(np.asarray(w.mass), np.asarray(again.world.mass))  # a key fixes the draw
    for value, nominal, rel in ((w.mass, QUAD.mass, 0.2), (w.thrust_max, QUAD.thrust_max, 0.15),
                                (w.arm_length, QUAD.arm_length, 0.05), (w.inertia, QUAD.inertia, 0.1)):
        f = np.asarray(value) / np.asarray(nominal)
        assert f.min() >= 1 - rel - 1e-6 and f.max() <= 1 + rel + 1e-6 and f.max() - f.min() > rel
    assert set(np.asarray(state.delay).tolist()) == {0, 1, 2}
    # The drone starts hovering on its own mass: every rotor at its hover thrust.
    np.testing.assert_allclose(np.asarray(state.quad.thrust[:, 0]), np.asarray(w.mass) * GRAVITY / 4, rtol=1e-6)


def _same_flight(a, b):
    """Equal flights of two programs: to float32 rounding (differently compiled programs may fuse and
    round operations differently, by an ulp)."""
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-6)


def test_zero_ranges_fly_the_nominal_quadrotor_exactly():
    params = make_params(QUAD, SPLIT_S)
    state, _ = make_env(EnvConfig(randomize=Randomization())).reset(jax.random.PRNGKey(3), params)
    for drawn, nominal in zip(jax.tree.leaves(state.world), jax.tree.leaves(QUAD)):
        np.testing.assert_array_equal(drawn, nominal)  # the very same numbers
    actions = _actions()
    _same_flight(_flight(EnvConfig(), actions), _flight(EnvConfig(randomize=Randomization()), actions))


@pytest.mark.parametrize("k", [1, 3])
def test_a_latency_of_k_periods_delays_the_response_by_k_steps(k):
    actions = _actions()
    hover = np.asarray(hover_action(SimConfig(), QUAD))
    late, late_cmd = _flight(EnvConfig(init="start", latency=k), actions)
    shifted = np.concatenate([np.repeat(hover[None], k, 0), actions[:-k]])
    now, now_cmd = _flight(EnvConfig(init="start"), shifted)
    _same_flight(late, now)
    _same_flight(late_cmd, now_cmd)  # the recorded command is the one that acted
    assert not np.allclose(late.pos, _flight(EnvConfig(init="start"), actions)[0].pos)


def test_the_last_actions_are_observed_latest_first_after_the_hover_command():
    cfg = EnvConfig(observed_actions=2, latency=1)
    env, plain = make_env(cfg), make_env(EnvConfig(latency=1))
    assert cfg.obs_size == EnvConfig().obs_size + 8
    params = make_params(QUAD, SPLIT_S)
    state, obs = env.reset(jax.random.PRNGKey(2), params)
    hover = np.asarray(hover_action(SimConfig(), QUAD))
    np.testing.assert_array_equal(np.asarray(obs[-8:]), np.tile(hover, 2))
    actions = _actions(3)
    for a in actions:
        state, obs, *_ = env.step(jax.random.PRNGKey(0), params, state, jnp.asarray(a))
    np.testing.assert_array_equal(np.asarray(obs[-8:]), np.concatenate([actions[2], actions[1]]))
    other, _ = plain.reset(jax.random.PRNGKey(2), params)  # observing them changes nothing of the flight
    for a in actions:
        other, *_ = plain.step(jax.random.PRNGKey(0), params, other, jnp.asarray(a))
    np.testing.assert_array_equal(np.asarray(other.quad.pos), np.asarray(state.quad.pos))


def test_observation_noise_perturbs_what_the_policy_sees_not_the_flight():
    env, noisy = make_env(EnvConfig()), make_env(EnvConfig(obs_noise=(0.1, 0.2, 0.05, 0.3)))
    params = make_params(QUAD, SPLIT_S)
    key = jax.random.PRNGKey(5)
    s0, o0 = env.reset(key, params)
    s1, o1 = noisy.reset(key, params)
    np.testing.assert_array_equal(np.asarray(s0.quad.pos), np.asarray(s1.quad.pos))
    assert 0 < np.abs(np.asarray(o1 - o0)).max() < 2.0
    a = jnp.asarray(_actions(1)[0])
    n0 = env.step(key, params, s0, a)
    n1 = noisy.step(key, params, s1, a)
    np.testing.assert_array_equal(np.asarray(n0[0].quad.pos), np.asarray(n1[0].quad.pos))


def test_the_rate_controller_follows_a_body_rate_step_as_its_first_order_law():
    """Unsaturated, each sub-step closes (1 - K dt) of the gap: omega_n = omega_cmd (1 - (1 - K dt)^n);
    the 10-90% rise is within ln(9) / K plus one sub-step."""
    sim = SimConfig(action="rate")
    step = jax.jit(make_step(sim))
    s = hover_state(QUAD, jnp.array([0.0, 0, 5]), quat_from_yaw(0.0))
    cmd = jnp.array([GRAVITY, 2.0, 0.0, 1.0])  # hover collective, 2 rad/s roll, 1 rad/s yaw
    dt = sim.ctrl_dt / sim.num_substeps
    rates = []
    for _ in range(8):
        s = step(QUAD, s, cmd)
        rates.append(np.asarray(s.ang_vel))
    rates = np.asarray(rates)
    n = np.arange(1, 9) * sim.num_substeps
    for axis, target in ((0, 2.0), (2, 1.0)):
        gain = sim.rate_gain[axis]
        np.testing.assert_allclose(rates[:, axis], target * (1 - (1 - gain * dt) ** n), rtol=2e-3, atol=1e-4)
    np.testing.assert_allclose(rates[:, 1], 0.0, atol=1e-3)  # the gyroscopic term changes within a sub-step
    rise = math.log(9) / sim.rate_gain[0]
    reached = n[np.argmax(rates[:, 0] >= 0.9 * 2.0)] * dt
    assert reached <= rise + sim.ctrl_dt


def test_a_rate_command_of_hover_collective_holds_altitude_and_more_climbs():
    sim = SimConfig(action="rate")
    step = jax.jit(make_step(sim))
    s = hover_state(QUAD, jnp.array([0.0, 0, 5]), quat_from_yaw(0.3))
    held = s
    for _ in range(25):
        held = step(QUAD, held, jnp.array([GRAVITY, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(np.asarray(held.pos), [0, 0, 5], atol=1e-4)
    climb = step(QUAD, s, jnp.array([GRAVITY + 2.0, 0.0, 0.0, 0.0]))
    np.testing.assert_allclose(float(climb.vel[2]), 2.0 * sim.ctrl_dt, rtol=1e-4)


def test_a_rate_controller_tuned_for_the_nominal_drone_flies_a_heavier_one_lower():
    """The controller's model is the nominal quadrotor: its collective thrust does not lift more mass."""
    sim = SimConfig(action="rate")
    step = jax.jit(make_step(sim))
    heavy = QUAD.replace(mass=QUAD.mass * 1.2)
    s = hover_state(heavy, jnp.array([0.0, 0, 5]), quat_from_yaw(0.0))
    s = step(heavy, s, jnp.array([GRAVITY, 0.0, 0.0, 0.0]), QUAD)
    np.testing.assert_allclose(float(s.vel[2]), (1 / 1.2 - 1) * GRAVITY * sim.ctrl_dt, rtol=1e-3)


def test_mismatch_levels_draw_within_their_bounds():
    r = mismatch(0.3, 0.02, motor_lag=False, drag=False)
    assert r.latency == 2 and set(r.unmodelled) == {"drag", "motor_tau"}
    assert mismatch(0.1, 0.02, True, True).latency == 1 and mismatch(0.0, 0.02, True, True).latency == 0
    quads = jax.vmap(lambda k: draw_quad(k, QUAD, r))(jax.random.split(jax.random.PRNGKey(0), 200))
    tau = np.asarray(quads.motor_tau)
    assert tau.min() >= 0 and tau.max() <= 0.3 * float(QUAD.motor_tau) and tau.max() > 0.2 * float(QUAD.motor_tau)
    f = np.asarray(quads.mass) / float(QUAD.mass)
    assert 0.7 <= f.min() < 0.75 and 1.25 < f.max() <= 1.3
    with pytest.raises(ValueError, match="mismatch level"):
        mismatch(1.0, 0.02, True, True)


def test_mismatch_races_at_level_zero_are_the_nominal_race(climb_course):
    def full_thrust(state, obs, key):
        return jnp.ones(4)

    cfg = EnvConfig()
    params = make_params(QUAD, climb_course)
    nominal = jax.device_get(jax.jit(make_race(cfg, full_thrust, 200, 1))(params, jax.random.PRNGKey(0)))
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    zero = jax.device_get(mismatch_races(cfg, params, 200, 1, full_thrust, 0.0, keys))
    for field in dataclasses.fields(nominal):
        np.testing.assert_array_equal(np.asarray(getattr(zero, field.name)),
                                      np.broadcast_to(np.asarray(getattr(nominal, field.name)), (3,)))
    assert bool(nominal.success) and float(nominal.lap_time) > 0
    off = jax.device_get(mismatch_races(cfg, params, 200, 1, full_thrust, 0.3, jax.random.split(keys[0], 8)))
    times = np.asarray(off.lap_time)[np.asarray(off.success)]
    assert len(np.unique(times)) > 1  # other quadrotors climb at other speeds


@pytest.mark.slow
def test_a_run_trains_on_rate_commands_with_randomized_dynamics_and_races_mismatched_drones(tmp_path):
    from tiny import TINY

    from droneracing.learning import checkpoint as ckpt
    from droneracing.learning.loop import run_training
    from droneracing.runs.evaluation import evaluate_mismatch, evaluate_run
    from droneracing.runs.export import export_policy
    from droneracing.runs.run import Run

    cfg = dataclasses.replace(TINY, action="rate", motor_lag=True, drag=True, latency=1, observed_actions=2,
                              randomize_mass=0.1,
                              randomize_thrust=0.1, randomize_motor_tau=0.2, randomize_latency=1,
                              obs_noise=(0.01, 0.02, 0.01, 0.05))
    run_training(cfg, tmp_path, steps=2 * TINY.batch_size, quiet=True)
    loaded, data = ckpt.load_config(tmp_path)
    assert loaded == cfg and data["config"]["dynamics"]["randomize_mass"] == 0.1
    run = Run.load(tmp_path)
    env_cfg = run.env_config
    assert env_cfg.sim.action == "rate" and env_cfg.sim.motor_lag and env_cfg.latency == 1
    assert env_cfg.randomize == Randomization(mass=0.1, thrust=0.1, motor_tau=0.2, latency=1)
    assert run.model.action_bias[1:] == (0.0, 0.0, 0.0)  # hover: the collective of hover at zero body rates
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0].split(",")
    assert {"dynamics/mass_factor_std", "dynamics/latency_periods_mean"} <= set(header)  # the draws are logged

    nominal = evaluate_run(tmp_path, laps=1)
    zero = evaluate_mismatch(tmp_path, 0.0, samples=3, laps=1)
    assert zero["tracks"] == 3 and zero["mismatch"] == 0.0
    assert {r["crashed"] for r in zero["races"]} == {nominal["crashed"]}
    assert {r["gates_passed"] for r in zero["races"]} == {nominal["gates_passed"]}
    assert len({r["duration_s"] for r in zero["races"]}) == 1
    assert {(r["mass_factor"], r["thrust_factor"], r["latency_periods"]) for r in zero["races"]} == {(1.0, 1.0, 1)}
    assert (tmp_path / "eval_mismatch_0_3_seed1" / "races.csv").exists()
    # The sim-to-real table's MPC flies the very quadrotors the policy's mismatch races drew.
    from droneracing.experiments.simreal import mismatched_worlds
    off = evaluate_mismatch(tmp_path, 0.3, samples=4, laps=1, out=tmp_path / "off")
    worlds = mismatched_worlds(run, 0.3, 1, 4)
    factors = [round(float(q.mass) / float(run.quad.mass), 5) for q, _ in worlds]
    assert factors == [r["mass_factor"] for r in off["races"]]
    assert [c.latency for _, c in worlds] == [r["latency_periods"] for r in off["races"]]
    assert all(c.sim.motor_lag and c.sim.drag and c.randomize is None for _, c in worlds)

    header = (export_policy(run, "c", tmp_path / "c") / "droneracing_policy.h").read_text()
    assert "#define DRONERACING_ACTION_RATE 1" in header and "#define DRONERACING_MAX_RATE_X 12.0f" in header


def test_the_sim_to_real_table_gives_every_method_at_every_level_and_the_nominal_lap_cost():
    from droneracing.experiments.simreal import simreal_lines
    from droneracing.experiments.table_runs import TableSpec, over_seeds

    def cell(ok, lap, err=None):
        return {"success_rate": ok, "mean_lap_time_s": lap, "rms_error_m": err, "closest_m": 0.1}

    rows = [{"track": "split_s", "seed": 0, "mismatch": level, "base": cell(1.0 - level, 6.19),
             "nominal": cell(1.0 - 2 * level, 6.25), "randomized": cell(1.0, 6.40),
             "mpc_policy": cell(0.5, 6.3, 0.05), "mpc_time_optimal": cell(0.0, None, 1.2),
             "nominal_lap_s": {"nominal": 6.25, "randomized": 6.40}} for level in (0.0, 0.3)]
    data = {"samples": 100, "mpc_quads": 5, "test_seed": 1, "levels": [0.0, 0.3], "rows": rows, "runs": [],
            "nominal_lap_cost_pct": {"split_s": over_seeds([100 * (6.40 / 6.25 - 1)])}}
    text = "\n".join(simreal_lines(data, TableSpec(runs=Path("r"), out=Path("o"))))
    row = "| split_s | 30% | 70% / 6.190 | 40% / 6.250 | 100% / 6.400 | 50% / 6.300 / 0.05 m | 0% / - / 1.20 m |"
    assert row in text
    assert "split_s +2.40" in text
    from droneracing.experiments.simreal import mpc_row
    skipped = mpc_row(Path("o"), "x", None, None, 0.1, 1, 0, 4)  # --mpc-quads 0: nothing flown, no 0%
    assert skipped["success_rate"] is None and skipped["quads"] == 0

"""One judge: the environment's rollout, a recorded path judged chord by chord, and the replay page
give the same passages and splits."""

import jax.numpy as jnp
import numpy as np

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.gates import frame_clearance
from droneracing.evaluation.rollout import evaluate, group_laps, path_passages, split_times
from droneracing.interfaces.replay import gate_passages

QUAD = paper_quad(3.3)


def test_a_recorded_race_judged_again_gives_the_evaluators_passages(climb_course):
    roll = evaluate(EnvConfig(), make_params(QUAD, climb_course), lambda s, o, k: jnp.ones(4), laps=1, max_time=10.0)
    assert roll.gates_passed == 2 and not roll.crashed
    times, gates, crash = path_passages(climb_course, roll.t, roll.states[:, :3], float(QUAD.radius))
    np.testing.assert_allclose(times, roll.gate_times, atol=1e-6)
    assert gates.tolist() == roll.gate_index and crash == -1
    replayed = gate_passages(climb_course, roll.t, roll.states[:, :3], float(QUAD.radius))
    assert [g for _, g in replayed] == roll.gate_index
    np.testing.assert_allclose([t for t, _ in replayed], roll.gate_times, atol=1e-6)
    np.testing.assert_allclose(group_laps(times, gates), split_times(roll), atol=1e-6)
    assert len(split_times(roll)) == 1 and len(split_times(roll)[0]) == 1


def test_a_path_that_grazes_a_frame_stops_the_passages_there(climb_course):
    # Straight up beside the first gate's opening: 0.1 m inside its edge, nearer than the body radius.
    x = 0.8 - 0.1
    t = np.arange(0, 41) * 0.1
    pos = np.stack([np.full_like(t, x), np.zeros_like(t), 1.0 + 2.5 * t], axis=1)  # 1 m to 11 m
    times, gates, crash = path_passages(climb_course, t, pos, float(QUAD.radius))
    assert crash >= 0 and len(times) == 0
    times, gates, crash = path_passages(climb_course, t, pos, 0.05)  # a body thinner than 0.1 m passes
    assert crash == -1 and gates.tolist() == [0, 1]


def test_a_time_optimal_plan_under_the_judges_rule_is_accepted_by_the_judge(five_gates):
    from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
    plan = plan_time_optimal(five_gates, QUAD, TimeOptConfig())
    assert plan.extras["success"]
    # The periodic lap starts on gate 1's plane: judge it from after the last gate, then twice round.
    k = int(plan.gate_index[-1]) + 1
    t = np.concatenate([plan.times[k:], plan.times[1:] + plan.lap_time, plan.times[1:] + 2 * plan.lap_time])
    pos = np.concatenate([plan.states[k:, :3], plan.states[1:, :3], plan.states[1:, :3]])
    times, gates, crash = path_passages(five_gates, t, pos, float(QUAD.radius))
    assert crash == -1 and gates.tolist() == [0, 1, 2, 3, 4] * 2 + [0]
    # The body only just clears: the plan uses the opening to the limit the judge allows.
    clear = [float(frame_clearance(five_gates, jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32),
                                   float(QUAD.radius)).min()) for a, b in zip(pos[:-1], pos[1:])]
    assert -1e-5 < min(clear) < 0.01

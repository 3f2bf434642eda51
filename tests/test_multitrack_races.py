"""Races on many tracks at once: the figures of the per-track evaluation, one compiled program per
setting, crashes named and placed, and evaluations of runs on perturbed and sampled tracks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.generate import perturb_track
from droneracing.core.track import get_track, make_track, stack_tracks
from droneracing.evaluation.races import (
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
from droneracing.evaluation.rollout import evaluate
from droneracing.learning.config import PPOConfig
from droneracing.learning.train import make_train

QUAD = paper_quad(6.4)


def _hover_policy(state, obs, key):
    return jnp.zeros(4) - 0.55  # about hover thrust at thrust-to-weight 6.4: drifts, then times out or crashes


def test_a_race_gives_the_figures_of_the_per_track_evaluation(climb_course):
    course = climb_course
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
    margin = ref.gate_margins  # from the body's surface: the 0.8 m half-opening less the body radius
    assert margin.min() == pytest.approx(0.8 - float(QUAD.radius), abs=1e-4)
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


def test_races_of_equal_settings_share_one_compiled_program(climb_course):
    course = climb_course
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


def test_a_race_that_stops_when_all_have_ended_gives_the_full_length_figures(climb_course):
    course = climb_course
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


def test_each_crash_is_named(climb_course):
    course = climb_course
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
    from droneracing.experiments.tables import _ratio_to_optimal
    races = [{"success": True, "lap_time_s": 6.0}, {"success": False, "lap_time_s": None},
             {"success": True, "lap_time_s": 10.0}, {"success": True, "lap_time_s": 9.0}]
    r = _ratio_to_optimal(races, [4.0, 4.0, 5.0, None])  # the planner failed on course 3
    assert r["optimal_courses_flown"] == 2 and r["mean_ratio_to_time_optimal"] == pytest.approx((1.5 + 2.0) / 2)
    assert r["mean_time_optimal_s_on_those"] == pytest.approx(4.5)
    assert r["median_ratio_to_time_optimal"] == pytest.approx(1.75) and r["worst_ratio_to_time_optimal"] == 2.0
    assert _ratio_to_optimal(races[1:2], [4.0])["mean_ratio_to_time_optimal"] is None


def test_table2_first_lap_crashes_from_the_summary_or_its_races():
    from droneracing.experiments.table_runs import first_lap_per_1000
    races = [{"crashed": True, "gates_passed": 3, "gates": 11}, {"crashed": True, "gates_passed": 11, "gates": 11},
             {"crashed": True, "gates_passed": 12, "gates": 11}, {"crashed": False, "gates_passed": 44, "gates": 11}]
    assert first_lap_per_1000({"tracks": 4, "races": races}) == 500.0  # crashed heading for G1..G11 of lap 1
    assert first_lap_per_1000({"tracks": 4, "races": races, "first_lap_crashes": 1}) == 250.0  # the summary's own


def test_the_evaluation_of_a_run_on_perturbed_tracks_flies_its_nominal_track():
    import dataclasses

    from droneracing.learning.report import make_evaluator
    cfg = PPOConfig(track="alphapilot", track_sampler="perturbed", track_level=1.0, num_envs=16, num_steps=8,
                    hidden=(16, 16), eval_max_lap_s=2.0)
    perturbed = make_train(cfg)
    ts = perturbed.init(jax.random.PRNGKey(0))
    fixed = make_train(dataclasses.replace(cfg, track_sampler="fixed"))
    ro_p, _ = make_evaluator(perturbed, 1)(ts.net_params, ts.stats)
    ro_f, _ = make_evaluator(fixed, 1)(ts.net_params, ts.stats)
    np.testing.assert_array_equal(ro_p.states, ro_f.states)  # the same policy on the same (nominal) track


def test_sampled_track_files_are_the_courses_evaluate_draws(tmp_path):
    from droneracing.evaluation.races import perturbed_tracks, random_tracks
    from droneracing.interfaces.track_files import sample_track_files
    from droneracing.runs.evaluation import load_track_dir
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

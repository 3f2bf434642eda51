"""``droneracing reproduce table1|table2|table3|table4|table5``: the paper's tables, our figures beside its own.

Each table is a set of training runs, each trained with ``--seeds`` seeds (``--seed``, ``--seed`` + 1,
...; 3), one directory per run and seed (``<runs>/<run>/seed<k>``); every seed is evaluated on the
same unseen tracks (seeded by ``--seed`` + 1), and a row gives the median over the seeds, the worst
seed and each seed's figure. ``--train`` trains the runs that are missing or unfinished (resuming
them): within ``--minutes`` each where given (Tables I and III have default budgets), else each to
its config's ``total_steps`` (Tables II, IV and V: NOMINAL_STEPS and FINE_TUNE_STEPS, so that the
runs are those of the documented figures whatever the machine's speed); without
``--train`` the existing runs are evaluated as they are. The table is written as markdown and JSON,
each run with the command that made it and the commit it was trained on.

* Table I (:mod:`droneracing.experiments.table1`): min-snap, time-optimal and PPO on the three built-in tracks.
* Table II: AlphaPilot trained without gate randomization (the nominal run), then from its last
  policy with gate randomization at level 1 (the randomized run, the same seed), raced on
  ``--samples`` perturbed tracks at levels 0, 0.5, 0.75 and 1; the nominal-lap cost is the
  randomized run's nominal lap against the nominal run's.
* Table III: the universal policy on random tracks with the safety reward and the curriculum, and
  the two ablations (no safety reward with and without the curriculum), raced on ``--samples``
  unseen random courses of full complexity.
* Tables IV and V: the ablations of observed gates and of the safety threshold, AlphaPilot with
  gate randomization (:mod:`droneracing.experiments.ablations`); their runs share Table II's directory.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np

from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.core.dynamics import BODY_RADIUS, paper_quad
from droneracing.core.files import provenance, write_json
from droneracing.core.track import unpad_track
from droneracing.evaluation.races import random_tracks
from droneracing.experiments.table_runs import (
    PolicyOf,
    RunOptions,
    TableSpec,
    crash_kinds,
    first_lap_per_1000,
    has_policy,
    need_run,
    nominal_lap,
    runs_lines,
    seed_run,
    seeds_cell,
    seeds_text,
    spread,
    write_table,
)
from droneracing.learning import checkpoint as ckpt

PAPER_TABLE2 = {0.0: (8.32, 0), 0.5: (8.43, 0), 0.75: (8.55, 2), 1.0: (8.73, 25)}
"""Gate randomization level -> (mean lap time s, crashes per 1000) of the paper's Table II."""
PAPER_TABLE2_NOMINAL_COST = 2.21
"""% by which the randomization-trained policy's nominal lap is slower (the paper's)."""
PAPER_TABLE3 = {"safety_curriculum": 26, "curriculum": 47, "plain": 71}
"""Configuration -> crashes per 1000 random tracks of the paper's Table III."""

SAFETY = {"safety": 0.1}
"""The safety reward of Table III's first row (weight a; d_max is PPOConfig's)."""

TABLE3_RUNS = {
    "safety_curriculum": ("yes", "yes", {"random_tracks": True, "curriculum": True, "safety": SAFETY["safety"]}),
    "curriculum": ("no", "yes", {"random_tracks": True, "curriculum": True, "safety": 0.0}),
    "plain": ("no", "no", {"random_tracks": True, "curriculum": False, "safety": 0.0}),
}
"""Run name -> (safety reward, curriculum, train options) of Table III."""
NOMINAL_STEPS = 227_409_920
"""Steps of Table II's nominal run: those of the README's AlphaPilot PPO figure (Table I)."""
FINE_TUNE_STEPS = 250_000_000
"""Steps of Table II's randomized run, fine-tuning the nominal run's last policy."""
TABLE2_NOMINAL: RunOptions = {"track": "alphapilot", "total_steps": NOMINAL_STEPS}
"""Train options of Table II's nominal run (the track's own settings, Table I's recipe)."""
RANDOMIZED: RunOptions = {"track": "alphapilot", "randomize_gates": 1.0, "curriculum": True,
                          "total_steps": FINE_TUNE_STEPS}
"""Train options of every run with gate randomization (``recipe.RANDOMIZED_GATES_SETTINGS``) of Tables II, IV and V."""


def randomized_run(observe: RunOptions | None = None, nominal: str = "nominal", **options) -> dict:
    """Train options of a run with gate randomization: RANDOMIZED, ``observe`` (fields of the
    observation, which its nominal run shares) and ``options``, starting from the last policy of the
    same seed's nominal run ``nominal``, trained with TABLE2_NOMINAL and ``observe``."""
    observe = dict(observe or {})
    return {**RANDOMIZED, **observe, **options,
            "init_policy": PolicyOf(nominal, tuple({**TABLE2_NOMINAL, **observe}.items()))}


TABLE2_RUNS = {"nominal": dict(TABLE2_NOMINAL), "randomized": randomized_run()}
"""Run name -> train options of Table II: the nominal run, then the randomized run (with
``recipe.RANDOMIZED_GATES_SETTINGS``) starting from the nominal run's last policy of the same seed."""


OPTIMAL_COURSES = 20
"""Test courses of Table III that the time-optimal planner also flies (the mean-lap comparison)."""


def optimal_course_times(out: Path, seed: int, samples: int, n: int, twr: float, gates: int, size: float) -> list:
    """Time-optimal times (s, from rest through every gate) of the first ``n`` of the ``samples`` random
    test courses of ``seed`` (those of ``evaluate --random-tracks samples --seed seed``), planned once
    and kept in out/time_optimal_courses.json (None where the planner did not converge)."""

    path = out / "time_optimal_courses.json"
    key = {"seed": seed, "samples": samples, "thrust_to_weight": round(twr, 4), "gates": gates, "gate_size": size,
           "gate_mode": TimeOptConfig().gate_mode, "body_radius_m": round(BODY_RADIUS, 4)}  # the judge's rule
    try:
        kept = json.loads(path.read_text()) if path.exists() else {}
    except (json.JSONDecodeError, UnicodeDecodeError):
        kept = {}  # written atomically, so only a hand-edited file gets here: planned again
    done = kept.get("courses", []) if all(kept.get(k) == v for k, v in key.items()) else []
    if len(done) < n:
        tracks = random_tracks(jax.random.PRNGKey(seed), samples, gates, 1.0, size)
        quad = paper_quad(twr)
        for i in range(len(done), n):
            track = unpad_track(jax.tree.map(lambda x, i=i: np.asarray(x[i]), tracks))
            plan = plan_time_optimal(track, quad)
            ok = bool(plan.extras["success"])
            done.append({"index": i, "time_s": plan.lap_time if ok else None, "status": plan.solver_status,
                         "compute_s": round(plan.compute_time_s, 2)})
            write_json(path, {**key, "courses": done, **provenance(seed)})  # kept as they come: resumable
    return [c["time_s"] for c in done[:n]]


def _ratio_to_optimal(races: list[dict], optimal: list) -> dict:
    """Mean, median and worst of the policy's course time over the time-optimal one, on the courses
    both finished."""
    pairs = [(races[i]["lap_time_s"], t) for i, t in enumerate(optimal)
             if t and races[i]["success"] and races[i]["lap_time_s"]]
    if not pairs:
        return {"optimal_courses_flown": 0, "mean_ratio_to_time_optimal": None}
    ratios = sorted(a / b for a, b in pairs)
    return {"optimal_courses_flown": len(pairs),
            "mean_ratio_to_time_optimal": sum(ratios) / len(ratios),
            "median_ratio_to_time_optimal": ratios[len(ratios) // 2] if len(ratios) % 2
            else 0.5 * (ratios[len(ratios) // 2 - 1] + ratios[len(ratios) // 2]),
            "worst_ratio_to_time_optimal": ratios[-1],
            "mean_course_time_s_on_those": sum(a for a, _ in pairs) / len(pairs),
            "mean_time_optimal_s_on_those": sum(b for _, b in pairs) / len(pairs)}


def table3(spec: TableSpec, optimal: int = OPTIMAL_COURSES) -> dict:
    """Train and evaluate the seeds of Table III's three runs; write table3.md and table3.json. The
    first ``optimal`` test courses are also planned time-optimally, for the ratio of course times. A
    run not trained (without ``train``) is left out of its row, which counts its seeds."""
    samples, rows = spec.samples, []
    for name, (safety, curriculum, options) in TABLE3_RUNS.items():
        raced = []
        for k in spec.keys:
            run = spec.run(name, k, options)
            if not has_policy(run):  # a table of the runs there are; --train makes the others
                continue
            s = spec.raced_many(run, f"{name}_seed{k}", random_tracks=samples)
            cfg = ckpt.load_config(run)[0]
            times = optimal_course_times(spec.out, spec.test_seed, samples, min(optimal, samples),
                                         s["thrust_to_weight"],
                                         cfg.random_gates, float(cfg.gate_size or 1.6)) if optimal else []
            raced.append({**s, **_ratio_to_optimal(s["races"], times)})
        row = {"run": name, "safety_reward": safety, "curriculum": curriculum, "seeds_trained": len(raced),
               "trained": bool(raced), "paper_crashes_per_1000": PAPER_TABLE3[name]}
        if raced:
            row.update({**spread("crashes_per_1000", [s["crashes_per_1000"] for s in raced]),
                        **spread("success_rate", [s["success_rate"] for s in raced], higher_is_worse=False),
                        "incomplete_seeds": [s["incomplete"] for s in raced], "crash_kinds": crash_kinds(raced),
                        **spread("mean_lap_time_s", [s["mean_lap_time_s"] for s in raced]),
                        **spread("mean_ratio_to_time_optimal", [s["mean_ratio_to_time_optimal"] for s in raced]),
                        "optimal_courses_flown_seeds": [s["optimal_courses_flown"] for s in raced]})
        rows.append(row)
    made = spec.run_rows({name: options for name, (_, _, options) in TABLE3_RUNS.items()})
    data = {"table": "III", "test_tracks": samples, "test_seed": spec.test_seed, "seeds": list(spec.keys),
            "rows": rows, "runs": made, **spec.provenance(safety=SAFETY)}
    lines = ["# Table III: universal policy on random tracks", "",
             f"{samples} unseen random courses of full complexity (seed {spec.test_seed}), each flown once from its "
             f"start at rest by the {spec.policy} policy of the runs of {seeds_text(spec.keys)}: the median over the "
             "seeds, each seed's figure in brackets. `incomplete`: neither crashed nor finished within the time limit.",
             "", f"`x time-optimal`: the policy's course time over the time-optimal planner's, mean over those of the "
             f"first {min(optimal, samples)} courses the policy finished.", "",
             "| safety reward | curriculum | crashes / 1000 (ours) | worst seed | paper | success (%) | incomplete "
             "| mean course time (s) | x time-optimal | seeds trained |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if not r["trained"]:
            lines.append(f"| {r['safety_reward']} | {r['curriculum']} | not trained | | {r['paper_crashes_per_1000']} "
                         f"| | | | | 0 of {spec.seeds} |")
            continue
        lines.append(f"| {r['safety_reward']} | {r['curriculum']} | {seeds_cell(r['crashes_per_1000_seeds'], '.0f')} | "
                     f"{r['crashes_per_1000_worst']:.0f} | {r['paper_crashes_per_1000']} | "
                     f"{seeds_cell([100 * v for v in r['success_rate_seeds']], '.1f')} | "
                     f"{' / '.join(map(str, r['incomplete_seeds']))} | "
                     f"{seeds_cell(r['mean_lap_time_s_seeds'], '.2f')} | "
                     f"{seeds_cell(r['mean_ratio_to_time_optimal_seeds'], '.2f')} | "
                     f"{r['seeds_trained']} of {spec.seeds} |")
    kinds = [f"- {r['safety_reward']} / {r['curriculum']}: "
             + (", ".join(f"{n} {k}" for k, n in r["crash_kinds"].items()) or "none")
             for r in rows if r["trained"]]
    lines += ["", "Crashes by kind, all seeds (safety reward / curriculum):", "", *kinds, "", "Runs:", "",
              *runs_lines(made)]
    write_table(spec.out, "table3", data, lines)
    return data


def table2(spec: TableSpec) -> dict:
    """Train and evaluate the seeds of Table II's two runs (the nominal run first: the randomized run
    starts from its last policy); write table2.md and table2.json. The nominal-lap cost is each
    seed's randomized run against its nominal run."""
    for k in spec.keys:
        for name, options in TABLE2_RUNS.items():
            need_run(spec.run(name, k, options))
    randomized = [seed_run(spec.runs, "randomized", k) for k in spec.keys]
    rows = []
    for level, (paper_lap, paper_crashes) in PAPER_TABLE2.items():
        raced = [spec.raced_many(run, f"randomized_seed{k}_level_{level:g}", randomize_gates=level,
                                 samples=spec.samples)
                 for k, run in zip(spec.keys, randomized)]
        rows.append({"level": level, **spread("crashes_per_1000", [s["crashes_per_1000"] for s in raced]),
                     **spread("first_lap_crashes_per_1000", [first_lap_per_1000(s) for s in raced]),
                     **spread("mean_lap_time_s", [s["mean_lap_time_s"] for s in raced]),
                     **spread("success_rate", [s["success_rate"] for s in raced], higher_is_worse=False),
                     "paper_mean_lap_time_s": paper_lap, "paper_crashes_per_1000": paper_crashes})
    nominal = {name: [nominal_lap(spec.raced(seed_run(spec.runs, name, k))) for k in spec.keys] for name in TABLE2_RUNS}
    costs = [100 * (a / b - 1) if a and b else None for a, b in zip(nominal["randomized"], nominal["nominal"])]
    made = spec.run_rows(TABLE2_RUNS)
    data = {"table": "II", "samples": spec.samples, "test_seed": spec.test_seed, "seeds": list(spec.keys),
            "rows": rows, "nominal_lap_s": nominal, **spread("nominal_cost_pct", costs),
            "paper_nominal_cost_pct": PAPER_TABLE2_NOMINAL_COST, "runs": made, **spec.provenance()}
    lines = ["# Table II: gate randomization on AlphaPilot", "",
             f"{spec.samples} perturbed tracks per level (seed {spec.test_seed}), 4 laps each from the start at rest, "
             f"by the {spec.policy} policy of the randomized runs of {seeds_text(spec.keys)}: the median over the "
             "seeds, each seed's figure in brackets.", "",
             "| level | mean lap (s), ours | paper | crashes / 1000, ours | worst seed "
             "| of them in the first lap | paper |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['level']:g} | {seeds_cell(r['mean_lap_time_s_seeds'], '.2f')} | "
                     f"{r['paper_mean_lap_time_s']} "
                     f"| {seeds_cell(r['crashes_per_1000_seeds'], '.0f')} | {r['crashes_per_1000_worst']:.0f} | "
                     f"{seeds_cell(r['first_lap_crashes_per_1000_seeds'], '.0f')} | {r['paper_crashes_per_1000']} |")
    lines += ["", "The first-lap crashes are those before the first gate's second pass: the crashes a one-lap race "
              "from rest would have (the paper does not say how many laps its test races fly).", "",
              f"Nominal lap of the randomized policy against the nominal one of the same seed (%): "
              f"{seeds_cell(costs, '+.2f')} (paper +{PAPER_TABLE2_NOMINAL_COST}); nominal laps (s) randomized "
              f"{seeds_cell(nominal['randomized'], '.2f')}, nominal {seeds_cell(nominal['nominal'], '.2f')}.", "",
              "Runs:", "", *runs_lines(made)]
    write_table(spec.out, "table2", data, lines)
    return data


SHARED_RUNS = {"table4": "table2", "table5": "table2"}
"""Table -> the table whose runs directory it shares by default (the ablations reuse Table II's randomized run)."""

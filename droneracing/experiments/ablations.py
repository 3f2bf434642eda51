"""``droneracing reproduce table4|table5``: the paper's ablations on AlphaPilot with gate randomization.

* Table IV: how many future gates the policy observes (1, 2, 3).
* Table V: the safety reward's threshold d_max (0 m: no safety reward; 2.5 and 5 m at weight
  ``reproduce.SAFETY``).

Every run trains as Table II's randomized run (``--track alphapilot --randomize-gates 1.0
--curriculum``, fine-tuning the last policy of a nominal run of the same seed) plus the option of
its row; the row of 2 observed gates and the row of d_max 0 are that run itself (named
``randomized`` in both tables and in Table II), so the three tables share a runs directory
(``runs/table2`` by default) and it is trained once per seed, as is the nominal run the runs of
Table V start from (those of 1 and 3 observed gates start from nominal runs that observe as many).
Each run's best policy flies the
nominal track for 4 laps from the start at rest (its nominal lap; a crash has none) and
``--samples`` perturbed tracks at level 1 (mean lap of the crash-free races, crash ratio, and the
safety margin of every gate crossing: mean and standard deviation); a row gives the median of each
figure over the seeds, each seed's in brackets.
"""

from __future__ import annotations

from droneracing.experiments.table_runs import (
    TableSpec,
    crash_kinds,
    need_run,
    nominal_lap,
    runs_lines,
    seeds_cell,
    seeds_text,
    spread,
    write_table,
)
from droneracing.experiments.tables import SAFETY, TABLE2_RUNS, randomized_run

RANDOMIZED = TABLE2_RUNS["randomized"]
"""Train options of Table II's randomized run, the row of 2 observed gates and of d_max 0."""


def _observing(gates: int) -> tuple[str, list]:
    return f"gates{gates}", randomized_run(observe={"num_gates_observed": gates}, nominal=f"nominal_gates{gates}")


TABLE4_RUNS = {1: _observing(1), 2: ("randomized", RANDOMIZED), 3: _observing(3)}
"""Future gates observed -> (run name, train options) of Table IV: a run observing 1 or 3 gates starts
from a nominal run that observes as many."""
PAPER_TABLE4 = {1: (8.20, 9.92, 23.0), 2: (8.14, 8.32, 2.5), 3: (8.16, 8.36, 2.3)}
"""Gates observed -> (nominal lap s, mean lap on randomized tracks s, crash ratio %) of the paper's Table IV."""

TABLE5_RUNS = {0.0: ("randomized", RANDOMIZED),
               2.5: ("safety_dmax2.5", randomized_run(safety=SAFETY["safety"], d_max=2.5)),
               5.0: ("safety_dmax5", randomized_run(safety=SAFETY["safety"], d_max=5.0))}
"""d_max (m; 0: no safety reward) -> (run name, train options) of Table V."""
PAPER_TABLE5 = {0.0: (8.32, 2.5, 0.67, 0.28), 2.5: (8.42, 0.8, 0.95, 0.34), 5.0: (8.48, 0.6, 0.94, 0.35)}
"""d_max -> (nominal lap s, crash ratio %, safety margin mean m, its std m) of the paper's Table V."""

LEVEL = 1.0
"""Gate randomization level of the test tracks (the full displacement bounds)."""


FIGURES = ("nominal_lap_s", "mean_lap_time_s", "crash_ratio_pct", "margin_mean_m", "margin_std_m")
"""The figures of an ablation row, each the median over seeds (with each seed's: ``<figure>_seeds``)."""


def _row(spec: TableSpec, name: str, options: list[str]) -> dict:
    """Train (``spec.train``) one ablation run with each seed, fly its nominal track and the spec's
    perturbed test tracks."""
    per_seed, raced = [], []
    for k in spec.keys:
        run = need_run(spec.run(name, k, options))
        s = spec.raced_many(run, f"{name}_seed{k}_level_{LEVEL:g}", randomize_gates=LEVEL, samples=spec.samples)
        margin = s["crossing_margin_m"] or {}
        per_seed.append({"nominal_lap_s": nominal_lap(spec.raced(run)), "mean_lap_time_s": s["mean_lap_time_s"],
                         "crash_ratio_pct": 100.0 * s["crashes"] / s["tracks"], "margin_mean_m": margin.get("mean"),
                         "margin_std_m": margin.get("std"), "crossings": margin.get("crossings", 0)})
        raced.append(s)
    figures = {}
    for f in FIGURES:  # a smaller margin is the worse one
        figures.update(spread(f, [p[f] for p in per_seed], higher_is_worse=f != "margin_mean_m"))
    return {"run": name, **figures, "crash_kinds": crash_kinds(raced),
            "crossings": sum(p["crossings"] for p in per_seed)}


def _cell(r: dict, figure: str, fmt: str = ".2f") -> str:
    return seeds_cell(r[f"{figure}_seeds"], fmt)


def _header(spec: TableSpec) -> list[str]:
    return [f"AlphaPilot, every run trained with gate randomization (Table II's randomized run plus the row's option), "
            f"with {seeds_text(spec.keys)}, raced by its {spec.policy} policy: the median over the seeds, each seed's "
            f"figure in brackets. Nominal lap: 4 laps from the start at rest on the nominal track (- if it crashed). "
            f"Randomized: {spec.samples} perturbed tracks at level {LEVEL:g} (seed {spec.test_seed}), "
            "4 laps each; mean "
            "lap of the crash-free races, crash ratio of all.", ""]


def _footer(rows: list[dict], made: list[dict]) -> list[str]:
    kinds = [f"- {r['run']}: " + (", ".join(f"{n} {k}" for k, n in r["crash_kinds"].items()) or "none") for r in rows]
    return ["", "Crashes by kind, all seeds:", "", *kinds, "", "Runs:", "", *runs_lines(made)]


def table4(spec: TableSpec) -> dict:
    """Train (``spec.train``) and evaluate the seeds of Table IV's three runs; write table4.md and table4.json."""
    rows = []
    for gates, (name, options) in TABLE4_RUNS.items():
        nominal, lap, crash = PAPER_TABLE4[gates]
        rows.append({"gates_observed": gates, **_row(spec, name, options), "paper_nominal_lap_s": nominal,
                     "paper_mean_lap_time_s": lap, "paper_crash_ratio_pct": crash})
    made = spec.run_rows(dict(TABLE4_RUNS.values()))
    data = {"table": "IV", "samples": spec.samples, "level": LEVEL, "test_seed": spec.test_seed,
            "seeds": list(spec.keys),
            "rows": rows, "runs": made, **spec.provenance()}
    lines = ["# Table IV: number of observed gates", "", *_header(spec),
             "| gates observed | nominal lap (s), ours | paper | randomized: mean lap (s), ours "
             "| crash ratio (%), ours "
             "| paper: mean lap / crash ratio |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['gates_observed']} | {_cell(r, 'nominal_lap_s')} | {r['paper_nominal_lap_s']} | "
                     f"{_cell(r, 'mean_lap_time_s')} | {_cell(r, 'crash_ratio_pct', '.1f')} | "
                     f"{r['paper_mean_lap_time_s']} / {r['paper_crash_ratio_pct']} |")
    write_table(spec.out, "table4", data, lines + _footer(rows, made))
    return data


def table5(spec: TableSpec) -> dict:
    """Train (``spec.train``) and evaluate the seeds of Table V's three runs; write table5.md and table5.json."""
    rows = []
    for d_max, (name, options) in TABLE5_RUNS.items():
        nominal, crash, margin, std = PAPER_TABLE5[d_max]
        rows.append({"d_max": d_max, **_row(spec, name, options), "paper_nominal_lap_s": nominal,
                     "paper_crash_ratio_pct": crash, "paper_margin_mean_m": margin, "paper_margin_std_m": std})
    made = spec.run_rows(dict(TABLE5_RUNS.values()))
    data = {"table": "V", "samples": spec.samples, "level": LEVEL, "test_seed": spec.test_seed,
            "seeds": list(spec.keys),
            "rows": rows, "runs": made, **spec.provenance(safety=SAFETY)}
    lines = ["# Table V: the safety reward's threshold d_max", "", *_header(spec),
             f"d_max 0: no safety reward; else weight a = {SAFETY['safety']:g}. Safety margin: the distance from the "
             "drone to the nearest edge of the opening at every gate crossing of the randomized races (mean +- "
             "standard deviation; at most half the gate's side).", "",
             "| d_max (m) | nominal lap (s), ours | paper | crash ratio (%), ours | paper | safety margin (m), ours: "
             "mean +- std | paper |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['d_max']:g} | {_cell(r, 'nominal_lap_s')} | {r['paper_nominal_lap_s']} | "
                     f"{_cell(r, 'crash_ratio_pct', '.1f')} | {r['paper_crash_ratio_pct']} | "
                     f"{_cell(r, 'margin_mean_m')} "
                     f"+- {_cell(r, 'margin_std_m')} | {r['paper_margin_mean_m']} +- {r['paper_margin_std_m']} |")
    write_table(spec.out, "table5", data, lines + _footer(rows, made))
    return data


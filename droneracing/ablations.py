"""``droneracing reproduce table4|table5``: the paper's ablations on AlphaPilot with gate randomization.

* Table IV: how many future gates the policy observes (1, 2, 3).
* Table V: the safety reward's threshold d_max (0 m: no safety reward; 2.5 and 5 m at weight
  ``reproduce.SAFETY``).

Every run trains as Table II's randomized run (``--track alphapilot --randomize-gates 1.0
--curriculum``) plus the option of its row; the row of 2 observed gates and the row of d_max 0 are
that run itself (named ``randomized`` in both tables and in Table II), so the three tables share a
runs directory (``runs/table2`` by default) and it is trained once per seed. Each run's best policy flies the
nominal track for 4 laps from the start at rest (its nominal lap; a crash has none) and
``--samples`` perturbed tracks at level 1 (mean lap of the crash-free races, crash ratio, and the
safety margin of every gate crossing: mean and standard deviation); a row gives the median of each
figure over the seeds, each seed's in brackets.
"""

from __future__ import annotations

from pathlib import Path

from droneracing.reproduce import SAFETY, TABLE2_RUNS
from droneracing.table_runs import (
    need_run,
    raced_many,
    raced_run,
    run_rows,
    runs_lines,
    seed_run,
    seeds_cell,
    seeds_text,
    spread,
    train_run,
    write_table,
)

RANDOMIZED = TABLE2_RUNS["randomized"]
"""Train options every ablation run shares: Table II's randomized run."""

TABLE4_RUNS = {1: ("gates1", [*RANDOMIZED, "--num-gates-observed", "1"]), 2: ("randomized", RANDOMIZED),
               3: ("gates3", [*RANDOMIZED, "--num-gates-observed", "3"])}
"""Future gates observed -> (run name, train options) of Table IV."""
PAPER_TABLE4 = {1: (8.20, 9.92, 23.0), 2: (8.14, 8.32, 2.5), 3: (8.16, 8.36, 2.3)}
"""Gates observed -> (nominal lap s, mean lap on randomized tracks s, crash ratio %) of the paper's Table IV."""

TABLE5_RUNS = {0.0: ("randomized", RANDOMIZED),
               2.5: ("safety_dmax2.5", [*RANDOMIZED, "--safety", str(SAFETY["safety"]), "--d-max", "2.5"]),
               5.0: ("safety_dmax5", [*RANDOMIZED, "--safety", str(SAFETY["safety"]), "--d-max", "5"])}
"""d_max (m; 0: no safety reward) -> (run name, train options) of Table V."""
PAPER_TABLE5 = {0.0: (8.32, 2.5, 0.67, 0.28), 2.5: (8.42, 0.8, 0.95, 0.34), 5.0: (8.48, 0.6, 0.94, 0.35)}
"""d_max -> (nominal lap s, crash ratio %, safety margin mean m, its std m) of the paper's Table V."""

LEVEL = 1.0
"""Gate randomization level of the test tracks (the full displacement bounds)."""


FIGURES = ("nominal_lap_s", "mean_lap_time_s", "crash_ratio_pct", "margin_mean_m", "margin_std_m")
"""The figures of an ablation row, each the median over seeds (with each seed's: ``<figure>_seeds``)."""


def _row(runs: Path, out: Path, name: str, options: list[str], minutes: float | None, seeds: range, test_seed: int,
         samples: int, train: bool, quiet: bool, config: str | None) -> dict:
    """Train (``train``) one ablation run with each seed, fly its nominal track and ``samples`` perturbed
    tracks (of ``test_seed``)."""
    per_seed, kinds, crossings = [], {}, 0
    for k in seeds:
        run = seed_run(runs, name, k)
        if train:
            train_run(run, options, minutes, k, quiet, config)
        need_run(run)
        nominal = raced_run(run)
        s = raced_many(run, out / f"eval_{name}_seed{k}_level_{LEVEL:g}", randomize_gates=LEVEL, samples=samples,
                       seed=test_seed)
        margin = s["crossing_margin_m"] or {}
        per_seed.append({"nominal_lap_s": None if nominal["crashed"] else nominal["lap_time_s"],
                         "mean_lap_time_s": s["mean_lap_time_s"], "crash_ratio_pct": 100.0 * s["crashes"] / s["tracks"],
                         "margin_mean_m": margin.get("mean"), "margin_std_m": margin.get("std")})
        crossings += margin.get("crossings", 0)
        for kind, n in s["crash_kinds"].items():
            kinds[kind] = kinds.get(kind, 0) + n
    figures = {}
    for f in FIGURES:  # a smaller margin is the worse one
        figures.update(spread(f, [p[f] for p in per_seed], higher_is_worse=f != "margin_mean_m"))
    return {"run": name, **figures, "crash_kinds": kinds, "crossings": crossings}


def _cell(r: dict, figure: str, fmt: str = ".2f") -> str:
    return seeds_cell(r[f"{figure}_seeds"], fmt)


def _header(samples: int, seed: int, seeds: range) -> list[str]:
    return [f"AlphaPilot, every run trained with gate randomization (Table II's randomized run plus the row's option), "
            f"with {seeds_text(seeds)}: the median over the seeds, each seed's figure in brackets. "
            f"Nominal lap: 4 laps from the start at rest on the nominal track (- if it crashed). Randomized: "
            f"{samples} perturbed tracks at level {LEVEL:g} (seed {seed + 1}), 4 laps each; mean lap of the "
            "crash-free races, crash ratio of all.", ""]


def _footer(rows: list[dict], made: list[dict]) -> list[str]:
    kinds = [f"- {r['run']}: " + (", ".join(f"{n} {k}" for k, n in r["crash_kinds"].items()) or "none") for r in rows]
    return ["", "Crashes by kind, all seeds:", "", *kinds, "", "Runs:", "", *runs_lines(made)]


def table4(runs: Path, out: Path, minutes: float | None, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None, seeds: int = 1) -> dict:
    """Train (``train``) and evaluate ``seeds`` seeds of Table IV's three runs; write table4.md and table4.json."""
    from droneracing.io import provenance
    keys = range(seed, seed + seeds)
    rows = []
    for gates, (name, options) in TABLE4_RUNS.items():
        nominal, lap, crash = PAPER_TABLE4[gates]
        rows.append({"gates_observed": gates, **_row(runs, out, name, options, minutes, keys, seed + 1, samples, train,
                                                      quiet, config),
                     "paper_nominal_lap_s": nominal, "paper_mean_lap_time_s": lap, "paper_crash_ratio_pct": crash})
    made = run_rows(runs, dict(TABLE4_RUNS.values()), keys, minutes, config)
    data = {"table": "IV", "samples": samples, "level": LEVEL, "test_seed": seed + 1, "seeds": list(keys), "rows": rows,
            "runs": made, **provenance(seed, {"minutes": minutes, "samples": samples, "seeds": seeds})}
    lines = ["# Table IV: number of observed gates", "", *_header(samples, seed, keys),
             "| gates observed | nominal lap (s), ours | paper | randomized: mean lap (s), ours | crash ratio (%), ours "
             "| paper: mean lap / crash ratio |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['gates_observed']} | {_cell(r, 'nominal_lap_s')} | {r['paper_nominal_lap_s']} | "
                     f"{_cell(r, 'mean_lap_time_s')} | {_cell(r, 'crash_ratio_pct', '.1f')} | "
                     f"{r['paper_mean_lap_time_s']} / {r['paper_crash_ratio_pct']} |")
    write_table(out, "table4", data, lines + _footer(rows, made))
    return data


def table5(runs: Path, out: Path, minutes: float | None, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None, seeds: int = 1) -> dict:
    """Train (``train``) and evaluate ``seeds`` seeds of Table V's three runs; write table5.md and table5.json."""
    from droneracing.io import provenance
    keys = range(seed, seed + seeds)
    rows = []
    for d_max, (name, options) in TABLE5_RUNS.items():
        nominal, crash, margin, std = PAPER_TABLE5[d_max]
        rows.append({"d_max": d_max, **_row(runs, out, name, options, minutes, keys, seed + 1, samples, train, quiet,
                                            config),
                     "paper_nominal_lap_s": nominal, "paper_crash_ratio_pct": crash, "paper_margin_mean_m": margin,
                     "paper_margin_std_m": std})
    made = run_rows(runs, dict(TABLE5_RUNS.values()), keys, minutes, config)
    data = {"table": "V", "samples": samples, "level": LEVEL, "test_seed": seed + 1, "seeds": list(keys), "rows": rows,
            "runs": made, **provenance(seed, {"minutes": minutes, "samples": samples, "safety": SAFETY, "seeds": seeds})}
    lines = ["# Table V: the safety reward's threshold d_max", "", *_header(samples, seed, keys),
             f"d_max 0: no safety reward; else weight a = {SAFETY['safety']:g}. Safety margin: the distance from the "
             "drone to the nearest edge of the opening at every gate crossing of the randomized races (mean +- "
             "standard deviation; at most half the gate's side).", "",
             "| d_max (m) | nominal lap (s), ours | paper | crash ratio (%), ours | paper | safety margin (m), ours: "
             "mean +- std | paper |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['d_max']:g} | {_cell(r, 'nominal_lap_s')} | {r['paper_nominal_lap_s']} | "
                     f"{_cell(r, 'crash_ratio_pct', '.1f')} | {r['paper_crash_ratio_pct']} | {_cell(r, 'margin_mean_m')} "
                     f"+- {_cell(r, 'margin_std_m')} | {r['paper_margin_mean_m']} +- {r['paper_margin_std_m']} |")
    write_table(out, "table5", data, lines + _footer(rows, made))
    return data


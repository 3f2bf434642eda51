"""``droneracing reproduce table4|table5``: the paper's ablations on AlphaPilot with gate randomization.

* Table IV: how many future gates the policy observes (1, 2, 3).
* Table V: the safety reward's threshold d_max (0 m: no safety reward; 2.5 and 5 m at weight
  ``reproduce.SAFETY``).

Every run trains as Table II's randomized run (``--track alphapilot --randomize-gates 1.0
--curriculum``) plus the option of its row; the row of 2 observed gates and the row of d_max 0 are
that run itself (named ``randomized`` in both tables and in Table II), so the three tables share a
runs directory (``runs/table2`` by default) and it is trained once. Each run's best policy flies the
nominal track for 4 laps from the start at rest (its nominal lap; a crash has none) and
``--samples`` perturbed tracks at level 1 (mean lap of the crash-free races, crash ratio, and the
safety margin of every gate crossing: mean and standard deviation).
"""

from __future__ import annotations

from pathlib import Path

from droneracing.reproduce import (
    SAFETY,
    TABLE2_RUNS,
    need_run,
    raced_many,
    raced_run,
    run_command,
    train_run,
    trained_figures,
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


def _row(runs: Path, out: Path, name: str, options: list[str], minutes: float | None, seed: int, samples: int, train: bool,
         quiet: bool, config: str | None) -> dict:
    """Train (``train``) one ablation run, fly its nominal track and ``samples`` perturbed tracks."""
    run = runs / name
    if train:
        train_run(run, options, minutes, seed, quiet, config)
    need_run(run)
    nominal = raced_run(run)
    s = raced_many(run, out / f"eval_{name}_level_{LEVEL:g}", randomize_gates=LEVEL, samples=samples, seed=seed + 1)
    margin = s["crossing_margin_m"] or {}
    return {"run": name, "nominal_lap_s": None if nominal["crashed"] else nominal["lap_time_s"],
            "mean_lap_time_s": s["mean_lap_time_s"], "crash_ratio_pct": 100.0 * s["crashes"] / s["tracks"],
            "crash_kinds": s["crash_kinds"], "margin_mean_m": margin.get("mean"), "margin_std_m": margin.get("std"),
            "crossings": margin.get("crossings", 0), **trained_figures(run),
            "command": run_command(run, options, minutes, seed, config)}


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def _header(samples: int, seed: int) -> list[str]:
    return [f"AlphaPilot, every run trained with gate randomization (Table II's randomized run plus the row's option). "
            f"Nominal lap: 4 laps from the start at rest on the nominal track (- if it crashed). Randomized: "
            f"{samples} perturbed tracks at level {LEVEL:g} (seed {seed + 1}), 4 laps each; mean lap of the "
            "crash-free races, crash ratio of all.", ""]


def _footer(rows: list[dict]) -> list[str]:
    kinds = [f"- {r['run']}: " + (", ".join(f"{n} {k}" for k, n in r["crash_kinds"].items()) or "none") for r in rows]
    return ["", "Crashes by kind:", "", *kinds, "", "Commands:", ""] + [f"- `{r['command']}`" for r in rows]


def table4(runs: Path, out: Path, minutes: float | None, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None) -> dict:
    """Train (``train``) and evaluate the three runs of Table IV; write table4.md and table4.json."""
    from droneracing.io import provenance
    rows = []
    for gates, (name, options) in TABLE4_RUNS.items():
        nominal, lap, crash = PAPER_TABLE4[gates]
        rows.append({"gates_observed": gates, **_row(runs, out, name, options, minutes, seed, samples, train, quiet,
                                                      config),
                     "paper_nominal_lap_s": nominal, "paper_mean_lap_time_s": lap, "paper_crash_ratio_pct": crash})
    data = {"table": "IV", "samples": samples, "level": LEVEL, "test_seed": seed + 1, "rows": rows,
            **provenance(seed, {"minutes": minutes, "samples": samples})}
    lines = ["# Table IV: number of observed gates", "", *_header(samples, seed),
             "| gates observed | nominal lap (s), ours | paper | randomized: mean lap (s) / crash ratio (%), ours | paper "
             "| trained (min, M steps) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['gates_observed']} | {_num(r['nominal_lap_s'])} | {r['paper_nominal_lap_s']} | "
                     f"{_num(r['mean_lap_time_s'])} / {r['crash_ratio_pct']:.1f} | {r['paper_mean_lap_time_s']} / "
                     f"{r['paper_crash_ratio_pct']} | {r['train_minutes']:g}, {_num(_m(r['train_steps']), '.0f')} |")
    write_table(out, "table4", data, lines + _footer(rows))
    return data


def table5(runs: Path, out: Path, minutes: float | None, seed: int, samples: int, train: bool, quiet: bool,
           config: str | None = None) -> dict:
    """Train (``train``) and evaluate the three runs of Table V; write table5.md and table5.json."""
    from droneracing.io import provenance
    rows = []
    for d_max, (name, options) in TABLE5_RUNS.items():
        nominal, crash, margin, spread = PAPER_TABLE5[d_max]
        rows.append({"d_max": d_max, **_row(runs, out, name, options, minutes, seed, samples, train, quiet, config),
                     "paper_nominal_lap_s": nominal, "paper_crash_ratio_pct": crash, "paper_margin_mean_m": margin,
                     "paper_margin_std_m": spread})
    data = {"table": "V", "samples": samples, "level": LEVEL, "test_seed": seed + 1, "rows": rows,
            **provenance(seed, {"minutes": minutes, "samples": samples, "safety": SAFETY})}
    lines = ["# Table V: the safety reward's threshold d_max", "", *_header(samples, seed),
             f"d_max 0: no safety reward; else weight a = {SAFETY['safety']:g}. Safety margin: the distance from the "
             "drone to the nearest edge of the opening at every gate crossing of the randomized races (mean +- "
             "standard deviation; at most half the gate's side).", "",
             "| d_max (m) | nominal lap (s), ours | paper | crash ratio (%), ours | paper | safety margin (m), ours "
             "| paper | trained (min, M steps) |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        margin = "-" if r["margin_mean_m"] is None else f"{r['margin_mean_m']:.2f} +- {r['margin_std_m']:.2f}"
        lines.append(f"| {r['d_max']:g} | {_num(r['nominal_lap_s'])} | {r['paper_nominal_lap_s']} | "
                     f"{r['crash_ratio_pct']:.1f} | {r['paper_crash_ratio_pct']} | {margin} | "
                     f"{r['paper_margin_mean_m']} +- {r['paper_margin_std_m']} | {r['train_minutes']:g}, "
                     f"{_num(_m(r['train_steps']), '.0f')} |")
    write_table(out, "table5", data, lines + _footer(rows))
    return data


def _m(steps: int | None) -> float | None:
    return None if steps is None else steps / 1e6

"""``droneracing reproduce simreal``: the sim-to-real table. How the racing policy and model-predictive
tracking hold up when the drone is not the one they were made for.

Per track (Split-S and AlphaPilot) and seed, three runs (``<runs>/<track>_<run>/seed<k>``):

* ``base``: Table I's recipe at its step budget (the paper's simulator: no motor lag, no drag);
* ``nominal``: fine-tuned from base's last policy for FINE_TUNE_STEPS in the world a real drone flies
  (REAL_WORLD: motor lag and drag simulated), without randomization;
* ``randomized``: the same fine-tune with dynamics randomization (RANDOMIZATION).

The three policies, and the tracking MPC (:mod:`droneracing.baselines.mpc`; its model is the nominal
quadrotor with motor lag and drag, and it compensates the nominal latency, not a drawn one) of the
nominal policy's deterministic 4-lap race (the paper's deployment) and of the time-optimal plan, fly
the same quadrotors (the base policy, trained without lag and drag, flies its own world's): at each
mismatch level, the ``--samples`` quadrotors of ``evaluate RUN --mismatch LEVEL --seed S`` (S: the
table's test seed) drawn around the nominal one (:func:`droneracing.core.randomization.mismatch`), of
which the MPC flies the first ``mpc_quads`` (it solves an optimization every control period).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import numpy as np

from droneracing.baselines.mpc import MPCConfig, fly_mpc, reference_for_plan, reference_from_csv
from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.baselines.tracking import reduce_thrust
from droneracing.baselines.trajectory import Plan
from droneracing.core.files import read_summary, write_json
from droneracing.core.randomization import episode_world
from droneracing.evaluation.races import race_config
from droneracing.evaluation.rollout import race_times
from droneracing.experiments.table1 import TABLE1_TRACKS
from droneracing.experiments.table_runs import (
    PolicyOf,
    RunOptions,
    TableSpec,
    need_run,
    over_seeds,
    raced_run,
    runs_lines,
    seeds_cell,
    seeds_text,
    write_table,
)
from droneracing.learning import checkpoint as ckpt
from droneracing.runs.evaluation import evaluate_mismatch
from droneracing.runs.run import Run

SIMREAL_TRACKS = ("split_s", "alphapilot")
LEVELS = (0.0, 0.1, 0.2, 0.3)
"""Mismatch levels of the table's rows."""
MPC_QUADS = 10
"""Quadrotors per level that the MPC flies (the first of the policies' samples)."""
FINE_TUNE_STEPS = 39_976_960
"""Steps of the nominal and randomized fine-tunes: 61 chunks of 20 updates of 512 x 64 steps (about 40 M)."""
REAL_WORLD: RunOptions = {"motor_lag": True, "drag": True, "observed_actions": 2}
"""The simulator of the fine-tunes: motor lag and drag, as a real quadrotor has them; the policy also
observes its last two actions (the commands a latency holds back; the base policy's weights are
widened with zeros for them, ``checkpoint.widened_policy``)."""
RANDOMIZATION: RunOptions = {"randomize_mass": 0.3, "randomize_inertia": 0.3, "randomize_thrust": 0.3,
                             "randomize_drag": 0.3, "randomize_motor_tau": 0.3, "randomize_latency": 2}
"""The randomized fine-tune's ranges: the widest mismatch of the table (0.3, a latency of up to 2 periods)."""
TRACK_MARGIN = 0.15
"""Share of rotor thrust the MPC's time-optimal reference leaves for feedback (``plan --track-margin``)."""
TRACK_CLEARANCE = 0.1
"""Distance (m) the MPC's time-optimal reference keeps between the body and the frames (``plan --track-clearance``)."""
ANCHOR = "Song et al. 2023 report learned policies keeping 100% success at 0-30% model mismatch where trackers fail"


def simreal_runs(track: str) -> dict[str, RunOptions]:
    """Run name -> train options of one track's runs."""
    base = {"track": track, "total_steps": TABLE1_TRACKS[track][0] or 0}
    if not base["total_steps"]:
        del base["total_steps"]
    start = PolicyOf(f"{track}_base", tuple(base.items()))
    tune = {"track": track, **REAL_WORLD, "total_steps": FINE_TUNE_STEPS, "init_policy": start}
    return {f"{track}_base": base, f"{track}_nominal": tune, f"{track}_randomized": {**tune, **RANDOMIZATION}}


def _plan_file(out: Path, track: str) -> Path:
    return out / "plans" / f"{track}_time-optimal_tracked_m{TRACK_MARGIN:g}_c{TRACK_CLEARANCE:g}.npz"


def tracked_plan(out: Path, run: Run) -> Plan:
    """The time-optimal plan of the run's track for its quadrotor with TRACK_MARGIN of the thrust kept and
    TRACK_CLEARANCE from the frames, the tracked reference of ``droneracing plan`` (planned once into
    out/plans/<track>_time-optimal_tracked.npz)."""
    path = _plan_file(out, run.config.track)
    if path.exists():
        z = np.load(path, allow_pickle=False)
        meta = json.loads(str(z["meta"]))
        return Plan(method="time-optimal", times=z["times"], states=z["states"], thrusts=z["thrusts"],
                    gate_times=z["gate_times"], gate_index=z["gate_index"], gate_error=z["gate_error"], **meta)
    plan = plan_time_optimal(run.track, reduce_thrust(run.quad, TRACK_MARGIN), TimeOptConfig(clearance=TRACK_CLEARANCE))
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"lap_time": plan.lap_time, "closed": plan.closed, "compute_time_s": plan.compute_time_s,
            "solver_status": plan.solver_status, "iterations": plan.iterations}
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, times=plan.times, states=plan.states, thrusts=plan.thrusts, gate_times=plan.gate_times,
             gate_index=plan.gate_index, gate_error=plan.gate_error, meta=json.dumps(meta))
    tmp.replace(path)
    return plan


def mismatched_worlds(run: Run, level: float, seed: int, n: int) -> list[tuple]:
    """(quadrotor, environment settings) of the first ``n`` quadrotors of ``evaluate --mismatch level
    --seed seed``: each with its drawn latency, motor lag and drag simulated."""
    env_cfg = run.env_config
    world = race_config(env_cfg, 1, level).randomize
    keys = jax.random.split(jax.random.PRNGKey(seed), max(n, 1))[:n]
    out = []
    for k in keys:
        quad, extra = jax.device_get(episode_world(world, k, run.quad))
        cfg = dataclasses.replace(env_cfg, latency=env_cfg.latency + int(extra), randomize=None,
                                  sim=dataclasses.replace(env_cfg.sim, motor_lag=True, drag=True))
        out.append((quad, cfg))
    return out


def mpc_row(out: Path, name: str, run: Run, reference, level: float, seed: int, n: int, laps: int) -> dict:
    """The MPC's flights of ``reference`` on the first ``n`` mismatched quadrotors of ``level``: success
    rate, mean flying lap, RMS tracking error; kept in out/eval_simreal/<name>_<level>.json."""
    if n == 0:  # the MPC not flown (--mpc-quads 0): no figures, not a 0% success
        return {"name": name, "mismatch": level, "quads": 0, "success_rate": None, "mean_lap_time_s": None,
                "rms_error_m": None, "solve_ms_mean": None, "flights": []}
    path = out / "eval_simreal" / f"{name}_mismatch{level:g}_seed{seed}_{n}.json"
    if path.exists():
        return _with_flying_laps(read_summary(path))
    flights, flown = [], {}
    for quad, cfg in mismatched_worlds(run, level, seed, n):
        same = (cfg.latency, *(np.asarray(x).tobytes() for x in jax.tree.leaves(quad)))
        if same not in flown:  # the flight is deterministic: an equal quadrotor (every one at level 0) is flown once
            flight = fly_mpc(reference, run.track, quad, run.quad, laps=laps, env_cfg=cfg, mpc=MPCConfig(),
                             known_latency=run.env_config.latency)
            figures = flight.figures()
            ok = not figures["crashed"] and len(figures["lap_times_s"]) >= laps
            rest, _ = race_times(flight.rollout)
            flown[same] = {**figures, "success": ok, "from_rest_s": rest if ok else None}
        flights.append(flown[same])
    summary = {"name": name, "mismatch": level, "quads": n, "seed": seed,
               "success_rate": sum(f["success"] for f in flights) / max(n, 1),
               "rms_error_m": float(np.mean([f["rms_error_m"] for f in flights])) if flights else None,
               "solve_ms_mean": float(np.mean([f["solve_ms_mean"] for f in flights if f["solve_ms_mean"]]))
               if flights else None, "flights": flights}
    write_json(path, summary)
    return _with_flying_laps(summary)


def _with_flying_laps(summary: dict) -> dict:
    """An MPC row with the mean flying lap (laps 2..K, as the policies' races) of its successful flights."""
    laps = [float(np.mean(f["lap_times_s"][1:])) for f in summary["flights"]
            if f["success"] and len(f["lap_times_s"]) > 1]
    return {**summary, "mean_lap_time_s": float(np.mean(laps)) if laps else None}


def _policy_row(spec: TableSpec, run_dir: Path, level: float) -> dict:
    where = spec.out / "eval_simreal" / f"{run_dir.parent.name}_{run_dir.name}_mismatch{level:g}"
    steps = ckpt.load_meta(run_dir).get("steps")
    if (where / "summary.json").exists():
        s = read_summary(where / "summary.json")
        if s.get("train_steps") == steps and s.get("tracks") == spec.samples and s.get("seed") == spec.test_seed:
            return s
    return evaluate_mismatch(run_dir, level, samples=spec.samples, seed=spec.test_seed, out=where, policy=spec.policy)


def simreal(spec: TableSpec, tracks: tuple[str, ...] = SIMREAL_TRACKS, levels: tuple[float, ...] = LEVELS,
            mpc_quads: int = MPC_QUADS, laps: int = 4) -> dict:
    """Train (``spec.train``) and race the table's runs, fly the MPC, write simreal.md and simreal.json."""
    rows, made = [], []
    for track in tracks:
        runs = simreal_runs(track)
        made += spec.run_rows(runs)
        for k in spec.keys:
            base_dir = need_run(spec.run(f"{track}_base", k, runs[f"{track}_base"]))
            nominal_dir = need_run(spec.run(f"{track}_nominal", k, runs[f"{track}_nominal"]))
            randomized_dir = need_run(spec.run(f"{track}_randomized", k, runs[f"{track}_randomized"]))
            nominal_race = raced_run(nominal_dir, spec.policy)  # writes the 4-lap trajectory.csv the MPC tracks
            randomized_race = raced_run(randomized_dir, spec.policy)
            run = Run.load(nominal_dir, spec.policy)
            trajectory = (nominal_dir if spec.policy == "best" else nominal_dir / "eval_last") / "trajectory.csv"
            references = {"mpc_policy": reference_from_csv(trajectory, run.quad),
                          "mpc_time_optimal": reference_for_plan(tracked_plan(spec.out, run), run.track,
                                                                 reduce_thrust(run.quad, TRACK_MARGIN))}
            for level in levels:
                row = {"track": track, "seed": k, "mismatch": level}
                for name, run_dir in (("base", base_dir), ("nominal", nominal_dir), ("randomized", randomized_dir)):
                    s = _policy_row(spec, run_dir, level)
                    row[name] = {"success_rate": s["success_rate"], "mean_lap_time_s": s["mean_lap_time_s"],
                                 "closest_m": (s["min_margin_m"] or {}).get("min")}
                for name, ref in references.items():
                    m = mpc_row(spec.out, f"{track}_seed{k}_{name}", run, ref, level, spec.test_seed, mpc_quads, laps)
                    row[name] = {key: m[key] for key in ("success_rate", "mean_lap_time_s", "rms_error_m", "quads",
                                                         "solve_ms_mean")}
                row["nominal_lap_s"] = {"nominal": nominal_race["lap_time_s"] if not nominal_race["crashed"] else None,
                                        "randomized": randomized_race["lap_time_s"]
                                        if not randomized_race["crashed"] else None}
                rows.append(row)
    costs: dict[str, list] = {}
    for r in rows:
        if r["mismatch"] == levels[0]:
            a, b = r["nominal_lap_s"]["nominal"], r["nominal_lap_s"]["randomized"]
            costs.setdefault(r["track"], []).append(None if not (a and b) else 100 * (b / a - 1))
    data = {"table": "sim-to-real", "levels": list(levels), "samples": spec.samples, "mpc_quads": mpc_quads,
            "test_seed": spec.test_seed, "seeds": list(spec.keys), "randomization": dict(RANDOMIZATION),
            "real_world": dict(REAL_WORLD), "fine_tune_steps": FINE_TUNE_STEPS, "anchor": ANCHOR, "rows": rows,
            "nominal_lap_cost_pct": {t: over_seeds(v) for t, v in costs.items()},
            "runs": made, **spec.provenance()}
    write_table(spec.out, "simreal", data, simreal_lines(data, spec))
    return data


def _pct(values: list) -> str:
    return seeds_cell([None if v is None else 100 * v for v in values], ".0f")


def simreal_lines(data: dict, spec: TableSpec) -> list[str]:
    """The markdown of the table: per track and level, success (%) and mean lap (s) of each method over seeds."""
    lines = ["# Sim-to-real: model mismatch", "",
             f"{seeds_text(spec.keys)}; {data['samples']} quadrotors per level for the policies, the first "
             f"{data['mpc_quads']} for the MPC (test seed {data['test_seed']}). Cells: success % / mean flying lap of "
             "the successful races (s), median over seeds (each seed in brackets); MPC also its mean RMS tracking "
             f"error (m). Anchor: {ANCHOR}.", "",
             "| track | mismatch | policy, paper's simulator | policy, nominal | policy, randomized "
             "| MPC on the policy's race | MPC on time-optimal |",
             "|---|---|---|---|---|---|---|"]
    by = {}
    for r in data["rows"]:
        by.setdefault((r["track"], r["mismatch"]), []).append(r)
    for (track, level), group in by.items():
        cells = []
        for name in ("base", "nominal", "randomized", "mpc_policy", "mpc_time_optimal"):
            ok = _pct([g[name]["success_rate"] for g in group])
            lap = seeds_cell([g[name]["mean_lap_time_s"] for g in group], ".3f")
            err = (" / " + seeds_cell([g[name]["rms_error_m"] for g in group], ".2f") + " m"
                   if name.startswith("mpc") else "")
            cells.append(f"{ok}{'' if ok == '-' else '%'} / {lap}{err}")
        lines.append(f"| {track} | {100 * level:.0f}% | " + " | ".join(cells) + " |")
    costs = data["nominal_lap_cost_pct"]
    lines += ["", "Cost of randomization on the nominal lap (the randomized fine-tune's 4-lap race against the nominal "
              "one's, %): " + ", ".join(f"{t} {seeds_cell(v['seeds'], '+.2f')}" for t, v in costs.items()),
              "", "## Runs", "", *runs_lines(data["runs"])]
    return lines

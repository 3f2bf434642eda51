"""A training run's result file: what it learned, when, and everything that made it.

Reads a run directory (config.json, evals.csv, summary.json of `droneracing evaluate RUN`) and
writes one JSON with the run's commands, the git state of every training of it, its config,
versions and seed, the evaluations made during training and a summary of them: how many passed
every gate, how many flew a lap, how many were crash-free races of all their laps, the best lap,
and the final evaluation. A run trained on random or perturbed tracks (validated on many tracks)
gets its validation curve instead, the best validation crash ratio and where it was reached, and
the aggregate of every many-track evaluation in the run (`droneracing evaluate RUN --random-tracks
N` and the like: its eval_*/summary.json, without the per-race rows).

    python benchmarks/record_run.py runs/airsim --what "AirSim, seed 0, ..." --out benchmarks/results/x.json
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import sys
from pathlib import Path

from droneracing.core.files import write_json
from droneracing.core.track import get_track
from droneracing.core.validation import InputError, one_line
from droneracing.learning.report import better_validation


def _float(text: str) -> float | None:
    return float(text) if text not in ("", None) else None


def summarize(run: Path) -> dict:
    """The record of run directory ``run`` (InputError naming the file if one is missing)."""
    for name in ("config.json", "evals.csv"):
        if not (run / name).is_file():
            raise InputError(f"{run / name}: not found (is {run} a training run directory?)")
    meta = json.loads((run / "config.json").read_text())
    cfg = meta["config"]
    laps = cfg["evaluation"]["eval_laps"]
    with open(run / "evals.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if "success_rate" in (rows[0] if rows else {}):
        return _with_provenance(meta, *_validated(run, rows))
    if "gates_passed" not in (rows[0] if rows else {}):
        raise InputError(f"{run / 'evals.csv'}: no 'gates_passed' column (a fixed-track run's evaluations are needed)")
    track, _ = get_track(str(run / "track.yaml") if (run / "track.yaml").is_file() else cfg["env"]["track"])
    gates = int(track.num_gates)
    evals = [{"steps": int(r["steps"]), "wall_s": round(float(r["wall_s"]), 1), "gates_passed": int(r["gates_passed"]),
              "laps_completed": int(r["laps_completed"]), "crashed": int(r["crashed"]),
              "lap_time_s": _float(r["lap_time_s"]),
              **{k: _float(r[k]) for k in ("validation_crash_ratio", "validation_lap_time_s") if k in r}} for r in rows]
    all_gates = [e for e in evals if e["gates_passed"] >= gates]
    races = [e for e in evals if not e["crashed"] and e["laps_completed"] >= laps]
    laps_flown = [e["lap_time_s"] for e in evals if e["laps_completed"] > 0 and e["lap_time_s"] is not None]
    result = {"train_steps": evals[-1]["steps"] if evals else 0, "train_wall_s": evals[-1]["wall_s"] if evals else 0.0,
              "evaluations": len(evals), "gates": gates, "eval_laps": laps,
              "evaluations_passing_every_gate": len(all_gates),
              "first_every_gate_at_steps": all_gates[0]["steps"] if all_gates else None,
              "evaluations_with_a_lap": sum(e["laps_completed"] > 0 for e in evals),
              "crash_free_races": len(races), "first_race_at_steps": races[0]["steps"] if races else None,
              "best_lap_time_s": min(laps_flown) if laps_flown else None}
    keys = ("policy_file", "laps_completed", "crashed", "gates_passed", "lap_time_s", "from_rest_s", "flying_lap_s",
            "lap_times_s", "duration_s", "safety_margin_m", "min_clearance_m")
    for name, where in (("final_evaluation", run), ("last_policy_evaluation", run / "eval_last")):
        if (where / "summary.json").is_file():  # droneracing evaluate RUN [--policy last]
            s = json.loads((where / "summary.json").read_text())
            result[name] = {k: s.get(k) for k in keys}
    return _with_provenance(meta, result, evals)


def _validated(run: Path, rows: list[dict]) -> tuple[dict, list[dict]]:
    """(result, evaluations) of a run validated on many tracks (evals.csv of validation races)."""
    evals = [{"steps": int(r["steps"]), "wall_s": round(float(r["wall_s"]), 1),
              **{k: _float(r[k]) for k in ("crash_ratio", "success_rate", "lap_time_s", "gates_passed", "min_margin_m",
                                           "level", "best_crash_ratio")}} for r in rows]
    scored = [e for e in evals if e["crash_ratio"] is not None]
    best = None  # the trainer's rule: the lowest crash ratio, then the fastest mean lap
    for e in scored:
        if better_validation({**e, "mean_lap_time_s": e["lap_time_s"]},
                             best and {**best, "mean_lap_time_s": best["lap_time_s"]}):
            best = e
    full = [e for e in evals if e["level"] is not None and e["level"] >= 1.0 - 1e-6]
    tests = {}
    for path in sorted(run.glob("eval_*/summary.json")):
        s = json.loads(path.read_text())
        tests[path.parent.name] = {k: v for k, v in s.items() if k not in ("races", "train_config")}
    result = {"train_steps": evals[-1]["steps"] if evals else 0, "train_wall_s": evals[-1]["wall_s"] if evals else 0.0,
              "evaluations": len(evals), "best_validation_crash_ratio": best and best["crash_ratio"],
              "best_validation_at_steps": best and best["steps"],
              "first_full_level_at_steps": full[0]["steps"] if full else None, "test_evaluations": tests}
    return result, evals


def _with_provenance(meta: dict, result: dict, evals: list[dict]) -> dict:
    first = (meta.get("trained_on") or [meta.get("git")])[0]
    return {"result": result, "commands": meta.get("commands", []), "trained_on": meta.get("trained_on"),
            "git": first, "config": meta["config"], "versions": meta.get("versions"), "seed": meta.get("seed"),
            "devices": meta.get("devices"), "evaluations": evals}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", help="training run directory")
    parser.add_argument("--what", required=True, help="one sentence: what the run tests")
    parser.add_argument("--machine", default="2-core CPU, 2 JAX CPU devices")
    parser.add_argument("--out", required=True, help="result file to write (JSON)")
    args = parser.parse_args(argv)
    try:
        record = summarize(Path(args.run))
    except InputError as err:
        print(f"record_run: {one_line(err)}", file=sys.stderr)
        return 2
    record = {"what": args.what, "date": datetime.date.today().isoformat(), "machine": args.machine, **record}
    write_json(Path(args.out), record)
    print(json.dumps(record["result"], indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

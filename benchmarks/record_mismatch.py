"""One result file of model-mismatch evaluations: the figures of every ``evaluate RUN --mismatch LEVEL``
summary.json under the given directories, each with the run it raced (its training commands and
commit), and the MPC flights of ``reproduce simreal`` found there.

Usage: python benchmarks/record_mismatch.py DIR... --what "..." --out benchmarks/results/NAME.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from droneracing.core.files import provenance, write_json


def run_facts(run: Path) -> dict:
    """The training commands, the first training's commit and the steps of a run directory."""
    try:
        config = json.loads((run / "config.json").read_text())
        meta = json.loads((run / "checkpoint.json").read_text())
    except (OSError, ValueError):
        return {}
    first = (config.get("trained_on") or [config.get("git")])[0] or {}
    return {"commands": config.get("commands"), "trained_on": {k: first.get(k) for k in ("commit", "dirty")},
            "train_steps": meta.get("steps"), "train_wall_s": meta.get("wall_s"),
            "dynamics": config.get("config", {}).get("dynamics")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", type=Path)
    parser.add_argument("--what", required=True, help="what the evaluations are, for the record")
    parser.add_argument("--out", required=True, type=Path)
    args = parser.parse_args()
    rows, mpc = [], []
    for d in args.dirs:
        for f in sorted(d.rglob("summary.json")):
            s = json.loads(f.read_text())
            if "mismatch" not in s:
                continue
            rows.append({"file": str(f), "run": s["run"], "policy_file": s["policy_file"], "mismatch": s["mismatch"],
                         "quads": s["tracks"], "success_rate": s["success_rate"],
                         "mean_lap_time_s": s["mean_lap_time_s"], "crash_kinds": s["crash_kinds"],
                         "closest_m": (s["min_margin_m"] or {}).get("min"), "evaluated_at": s["git"],
                         "success_by_latency": {str(k): [sum(r["success"] for r in s["races"]
                                                             if r["latency_periods"] == k),
                                                         sum(r["latency_periods"] == k for r in s["races"])]
                                                for k in sorted({r["latency_periods"] for r in s["races"]})},
                         "trained": run_facts(Path(s["run"]))})
        for f in sorted(d.rglob("*_mpc_*.json")):
            m = json.loads(f.read_text())
            mpc.append({"file": str(f), **{k: m.get(k) for k in ("name", "mismatch", "quads", "success_rate",
                                                               "mean_lap_time_s", "rms_error_m", "solve_ms_mean")},
                        "crash_kinds": [x.get("crash_kind") for x in m.get("flights", [])]})
    config = {"dirs": [str(d) for d in args.dirs], "what": args.what, "out": str(args.out)}
    write_json(args.out, {"what": args.what, "policies": rows, "mpc": mpc, **provenance(config=config)})
    print(f"wrote {args.out}: {len(rows)} policy evaluations, {len(mpc)} MPC rows")


if __name__ == "__main__":
    main()

"""Both planners on the three built-in tracks, with the time-optimal node-doubling check.

Usage: .venv/bin/python benchmarks/bench_planners_builtin.py
Writes benchmarks/results/planners_builtin.json.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from droneracing.dynamics import paper_quad
from droneracing.planning.commands import PAPER_TABLE
from droneracing.planning.io import atomic_write_bytes, versions
from droneracing.planning.minsnap import plan_min_snap
from droneracing.planning.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.planning.trajectory import attach_resim
from droneracing.track import get_track

RESULTS = Path(__file__).parent / "results"


def main() -> None:
    """Plan every built-in track with both methods and write the table."""
    rows = []
    for name in ("alphapilot", "split_s", "airsim"):
        track, meta = get_track(name)
        params = paper_quad(float(meta["thrust_to_weight"]))
        load = os.getloadavg()[0]
        to = plan_time_optimal(track, params)
        attach_resim(params, track, to)
        fine = plan_time_optimal(track, params, TimeOptConfig(nodes_per_m=2 / 0.3))
        ms = plan_min_snap(track, params)
        attach_resim(params, track, ms)
        row = {"track": name, "thrust_to_weight": meta["thrust_to_weight"], "load_1min": load,
               "timeopt_lap_s": to.lap_time, "timeopt_compute_s": to.compute_time_s, "timeopt_status": to.solver_status,
               "timeopt_iters": to.iterations, "timeopt_nodes": int(to.extras["nodes"].sum()),
               "timeopt_resim_max_gate_error_m": to.max_gate_error,
               "timeopt_planned_max_gate_error_m": float(to.gate_error.max()),
               "doubled_lap_s": fine.lap_time, "doubled_compute_s": fine.compute_time_s,
               "doubling_change_pct": 100 * (to.lap_time - fine.lap_time) / fine.lap_time,
               "minsnap_lap_s": ms.lap_time, "minsnap_compute_s": ms.compute_time_s,
               "minsnap_resim_max_gate_error_m": ms.max_gate_error, "ratio_minsnap": ms.lap_time / to.lap_time,
               "paper_timeopt_s": PAPER_TABLE["time-optimal"][name], "paper_minsnap_s": PAPER_TABLE["min-snap"][name],
               "paper_ratio_minsnap": PAPER_TABLE["min-snap"][name] / PAPER_TABLE["time-optimal"][name]}
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {"rows": rows, "cpus": os.cpu_count(), "versions": versions()}
    atomic_write_bytes(RESULTS / "planners_builtin.json", (json.dumps(out, indent=2) + "\n").encode())


if __name__ == "__main__":
    main()

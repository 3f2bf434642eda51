"""Both planners on the three built-in tracks: planned laps, node doubling, and closed-loop tracking.

The time-optimal plan is made under the judge's rule (gate mode 'body': the quadrotor's body clear
of every frame), periodic and from rest. Each plan is flown with the SE(3) tracker through the
judge, ``droneracing.evaluation.rollout`` (from the start at rest, 4 timed laps), once as planned (at the
rotor limits) and once re-planned with 15% of the rotor thrust kept for feedback and, for the
time-optimal plan, 0.1 m between the body and the frames (``droneracing plan``'s defaults
``--track-margin 0.15 --track-clearance 0.1``).

Usage: .venv/bin/python benchmarks/bench_planners_builtin.py [--tracks ...] [--margin 0.15] [--doubled]
Writes benchmarks/results/planners_builtin.json.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from droneracing.baselines.minsnap import plan_min_snap
from droneracing.baselines.timeopt import TimeOptConfig, plan_from_rest, plan_time_optimal
from droneracing.baselines.tracking import fly, reduce_thrust
from droneracing.baselines.trajectory import attach_resim
from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig
from droneracing.core.files import provenance, write_json
from droneracing.core.track import get_track
from droneracing.evaluation.rollout import summarize
from droneracing.experiments.table1 import PAPER_TABLE1

RESULTS = Path(__file__).parent / "results"
LAPS = 4
ENV = EnvConfig(bounds_margin=10.0)  # as `droneracing plan`: planned paths swing wider than PPO's 2 m


def tracked(plan, track, params, ref_params, prefix: str) -> dict:
    """Closed-loop figures of flying ``plan`` (made for ``ref_params``) on ``params``."""
    try:
        s = summarize(fly(plan, track, params, LAPS, ENV, reference_params=ref_params), LAPS)
    except ValueError as err:  # no lead-in found
        return {f"{prefix}_error": str(err)}
    return {f"{prefix}_lap_s": s["lap_time_s"], f"{prefix}_from_rest_s": s["from_rest_s"],
            f"{prefix}_laps_s": s["lap_times_s"], f"{prefix}_crashed": s["crashed"],
            f"{prefix}_min_clearance_m": s["min_clearance_m"],
            f"{prefix}_gates_passed": s["gates_passed"], f"{prefix}_max_gate_error_m": s["max_gate_error_m"],
            f"{prefix}_safety_margin_min_m": (s["safety_margin_m"] or {}).get("min")}


def bench_track(name: str, margin: float, clearance: float, doubled: bool) -> dict:
    """One row: both planners, the doubled time-optimal plan, tracking at 0 and ``margin``."""
    track, meta = get_track(name)
    params = paper_quad(float(meta["thrust_to_weight"]))
    weak = reduce_thrust(params, margin)
    row = {"track": name, "thrust_to_weight": meta["thrust_to_weight"], "load_1min": os.getloadavg()[0],
           "track_margin": margin, "track_clearance": clearance, "body_radius_m": float(params.radius),
           "frame": {"width_m": track.frame_width, "depth_m": track.frame_depth}}
    to = plan_time_optimal(track, params)
    attach_resim(params, track, to)
    rest = plan_from_rest(track, params)
    fine = plan_time_optimal(track, params, TimeOptConfig(nodes_per_m=2 / 0.3)) if doubled else None
    to_weak = plan_time_optimal(track, weak, TimeOptConfig(clearance=clearance))
    row.update({"timeopt_lap_s": to.lap_time, "timeopt_compute_s": to.compute_time_s,
                "timeopt_from_rest_s": rest.lap_time, "timeopt_from_rest_status": rest.solver_status,
                "timeopt_status": to.solver_status,
                "timeopt_iters": to.iterations, "timeopt_nodes": int(to.extras["nodes"].sum()),
                "timeopt_resim_max_gate_error_m": to.max_gate_error,
                "timeopt_planned_max_gate_error_m": float(to.gate_error.max()),
                **({"doubled_lap_s": fine.lap_time, "doubled_compute_s": fine.compute_time_s,
                    "doubling_change_pct": 100 * (to.lap_time - fine.lap_time) / fine.lap_time} if fine else {}),
                "timeopt_margin_lap_s": to_weak.lap_time, "timeopt_margin_compute_s": to_weak.compute_time_s})
    row.update(tracked(to, track, params, params, "timeopt_tracked_nomargin"))
    row.update(tracked(to_weak, track, params, weak, "timeopt_tracked"))
    ms = plan_min_snap(track, params)
    attach_resim(params, track, ms)
    ms_weak = plan_min_snap(track, weak, warm=ms)
    row.update({"minsnap_lap_s": ms.lap_time, "minsnap_compute_s": ms.compute_time_s,
                "minsnap_resim_max_gate_error_m": ms.max_gate_error, "ratio_minsnap": ms.lap_time / to.lap_time,
                "minsnap_margin_lap_s": ms_weak.lap_time})
    row.update(tracked(ms, track, params, params, "minsnap_tracked_nomargin"))
    row.update(tracked(ms_weak, track, params, weak, "minsnap_tracked"))
    row.update({"paper_timeopt_s": PAPER_TABLE1["time-optimal"][name],
                "paper_minsnap_s": PAPER_TABLE1["min-snap"][name],
                "paper_ratio_minsnap": PAPER_TABLE1["min-snap"][name] / PAPER_TABLE1["time-optimal"][name]})
    return row


def main() -> None:
    """Plan and fly every built-in track with both methods and write the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tracks", nargs="+", default=["alphapilot", "split_s", "airsim"])
    ap.add_argument("--margin", type=float, default=0.15)
    ap.add_argument("--clearance", type=float, default=0.1)
    ap.add_argument("--doubled", action="store_true", help="also plan with twice the nodes (convergence check)")
    args = ap.parse_args()
    rows = []
    for name in args.tracks:
        rows.append(bench_track(name, args.margin, args.clearance, args.doubled))
        print({k: v for k, v in rows[-1].items() if not k.endswith("laps_s")}, flush=True)
    write_json(RESULTS / "planners_builtin.json", {"rows": rows, "laps": LAPS,
                                                   "env": {"bounds_margin": ENV.bounds_margin},
                                                   "cpus": os.cpu_count(), **provenance(config=vars(args))})


if __name__ == "__main__":
    main()

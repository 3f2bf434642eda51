"""Planner computation time vs number of gates on seeded random closed tracks (paper's Fig.).

Tracks: ``droneracing.core.generate.random_circuit(PRNGKey(seed + gates), gates)``, the generator the
RL side uses, so both methods can be timed on the same courses.

Usage: .venv/bin/python benchmarks/bench_planner_scaling.py [--gates 5 7 11 ...] [--seed 0]
Writes benchmarks/results/planner_scaling.json and .png.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import jax
import numpy as np

from droneracing.baselines.minsnap import plan_min_snap
from droneracing.baselines.timeopt import plan_time_optimal
from droneracing.core.dynamics import paper_quad
from droneracing.core.files import provenance, write_json
from droneracing.core.generate import random_circuit
from droneracing.core.track import track_length
from droneracing.evaluation.plots import save_figure

RESULTS = Path(__file__).parent / "results"
PAPER_CPC_H = {5: (0.10, 0.23), 7: (0.13, 0.13), 11: (0.77, 0.77), 15: (1.15, 2.33), 21: (6.6, 6.6),
               30: (8.6, 12.0), 35: (22.2, 22.2)}


def run(gates: list[int], seed: int, twr: float) -> list[dict]:
    """One random track per gate count; both planners; timings and lap times."""
    params = paper_quad(twr)
    rows = []
    for g in gates:
        track = random_circuit(jax.random.PRNGKey(seed + g), g)
        load = os.getloadavg()[0]
        to = plan_time_optimal(track, params)
        ms = plan_min_snap(track, params)
        row = {"gates": g, "length_m": track_length(track), "nodes": int(to.extras["nodes"].sum()),
               "timeopt_s": to.compute_time_s, "timeopt_lap_s": to.lap_time, "timeopt_status": to.solver_status,
               "timeopt_iters": to.iterations, "minsnap_s": ms.compute_time_s, "minsnap_lap_s": ms.lap_time,
               "load_1min": load, "paper_cpc_h": PAPER_CPC_H.get(g)}
        rows.append(row)
        print(f"{g:3d} gates {row['length_m']:6.0f} m {row['nodes']:5d} nodes | time-opt {to.compute_time_s:7.1f} s "
              f"lap {to.lap_time:6.2f} s {to.solver_status} | min-snap {ms.compute_time_s:5.1f} s lap "
              f"{ms.lap_time:6.2f} s | load {load:.1f}", flush=True)
    return rows


def plot(rows: list[dict], path: Path) -> None:
    """Log-scale compute time vs gates, ours beside the paper's CPC."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    g = [r["gates"] for r in rows]
    ax.semilogy(g, [r["timeopt_s"] / 3600 for r in rows], "o-", label="time-optimal (ours)")
    ax.semilogy(g, [r["minsnap_s"] / 3600 for r in rows], "s-", label="min-snap (ours)")
    pg = sorted(PAPER_CPC_H)
    ax.fill_between(pg, [PAPER_CPC_H[k][0] for k in pg], [PAPER_CPC_H[k][1] for k in pg], alpha=0.3, color="r")
    ax.semilogy(pg, [np.mean(PAPER_CPC_H[k]) for k in pg], "r^--", label="CPC (paper)")
    ax.axhline(2.4, color="gray", ls=":", label="RL training (paper, up to 2.4 h)")
    ax.set_xlabel("number of gates")
    ax.set_ylabel("computation time (h)")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def main() -> None:
    """Run the benchmark and write its results."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--gates", type=int, nargs="+", default=[5, 7, 11, 15, 21, 30, 35])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--twr", type=float, default=3.3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = run(args.gates, args.seed, args.twr)
    out = {"rows": rows, "seed": args.seed, "twr": args.twr, "cpus": os.cpu_count(),
           **provenance(args.seed, vars(args)),
           "wall_s": time.perf_counter() - t0}
    write_json(RESULTS / "planner_scaling.json", out)
    plot(rows, RESULTS / "planner_scaling.png")


if __name__ == "__main__":
    main()

"""summary.json records of a planning run; the files themselves go through :mod:`droneracing.core.files`."""

from __future__ import annotations

from typing import Any

import numpy as np

from droneracing.baselines.trajectory import Plan, gate_margin
from droneracing.core.files import provenance
from droneracing.core.track import Track


def plan_summary(plan: Plan, track: Track, track_name: str, config: dict[str, Any], seed: int = 0,
                 radius: float = 0.0) -> dict[str, Any]:
    """The planned figures, in the summary.json fields shared with RL runs (method 'ppo'); the
    safety margin is from the surface of a body of ``radius`` (m) at each gate node.

    ``lap_time_s`` is the planned lap; ``crashed`` and ``gates_passed`` describe the plan itself
    (a plan cannot crash); the closed-loop figures are added by :func:`tracked_fields`.
    """
    margin = gate_margin(track, plan.states[:, :3], plan.gate_index) - radius
    return {
        "track": track_name, "method": plan.method, "lap_time_s": plan.lap_time, "planned_lap_time_s": plan.lap_time,
        "lap_times_s": [plan.lap_time], "crashed": False, "gates_passed": int(track.num_gates),
        "safety_margin_m": float(np.min(margin)), "compute_time_s": plan.compute_time_s,
        "solver_status": plan.solver_status, "iterations": plan.iterations,
        "max_gate_error_m": plan.max_gate_error,
        "planned_gate_error_m": [float(v) for v in plan.gate_error],
        "resim_gate_error_m": None if plan.resim_gate_error is None else [float(v) for v in plan.resim_gate_error],
        "closed": plan.closed, **provenance(seed, config),
    }


def tracked_fields(figures: dict[str, Any]) -> dict[str, Any]:
    """``tracked_*`` fields from :func:`droneracing.evaluation.rollout.summarize` of the closed-loop flight."""
    keys = ("lap_time_s", "from_rest_s", "flying_lap_s", "lap_times_s", "laps_requested", "laps_completed",
            "crashed", "gates_passed", "min_clearance_m", "safety_margin_m", "gate_distance_m", "max_gate_error_m",
            "duration_s", "split_times_s")
    return {f"tracked_{k}": figures[k] for k in keys}

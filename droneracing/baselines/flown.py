"""A baseline planned and flown by the judge: plan a track with the time-optimal or minimum-snap
planner, re-simulate the plan open loop, fly a tracked reference closed loop through the same
environment and rules as the policies, and write the result files."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from droneracing.baselines.minsnap import MinSnapConfig, plan_min_snap
from droneracing.baselines.plan_files import plan_summary, tracked_fields
from droneracing.baselines.timeopt import TimeOptConfig, from_rest_track, plan_time_optimal
from droneracing.baselines.tracking import fly, reduce_thrust
from droneracing.baselines.trajectory import attach_resim
from droneracing.core.build import FILE_TWR
from droneracing.core.dynamics import paper_quad
from droneracing.core.env import EnvConfig
from droneracing.core.files import write_json, write_trajectory_csv
from droneracing.core.track import get_track, track_name
from droneracing.core.validation import SEED, InputError, Rule, at_least, check, documented, option, positive
from droneracing.evaluation.plots import plot_trajectory
from droneracing.evaluation.rollout import summarize

METHODS = ("time-optimal", "min-snap")
GATE_MODES = ("body", "disc", "tolerance", "opening")


@dataclasses.dataclass(frozen=True)
class PlanRequest:
    """What to plan and fly (the fields of ``droneracing plan``, whose options they are)."""

    method: str = documented(dataclasses.MISSING, "time-optimal or min-snap.")
    track: str = documented(dataclasses.MISSING, "Built-in track name or path of a .yaml track.")
    out: Path = documented(dataclasses.MISSING, "Output directory.")
    twr: float | None = documented(None, "Thrust-to-weight ratio (None: the track's).")
    tol: float = documented(0.3, "time-optimal: gate tolerance (m).")
    gate_mode: str = documented("body", "time-optimal: 'body' the judge's rule, the body clear of every frame; 'disc'"
                                        " on the gate plane within tol; 'tolerance' CPC's sphere at the node; "
                                        "'opening' inside the square with margin.")
    margin: float = documented(0.3, "time-optimal 'opening' mode: margin (m).")
    nodes_per_m: float = documented(1 / 0.3, "time-optimal: nodes per metre.")
    max_body_rate: float | None = documented(None, "rad/s bound on each body rate.")
    track_margin: float = documented(0.15, "Fraction of rotor thrust kept for feedback: the tracked reference is "
                                           "planned with thrust_max x (1 - margin) and flown on the full quadrotor "
                                           "(0: fly the plan itself).")
    track_clearance: float = documented(0.1, "time-optimal 'body' mode: distance (m) the tracked reference keeps "
                                             "between the body and frames or ground, room for tracking error (the "
                                             "plan itself keeps none).")
    laps: int = documented(4, "Laps flown closed loop from the start at rest.")
    bounds_margin: float = documented(10.0, "Environment: crash beyond this margin (m) around the gates' box; planned"
                                            " paths swing wider than the gates' box.")
    seed: int = documented(0, "Recorded only: planners and evaluation are deterministic.")


def _plan(method: str, track: Any, params: Any, cfg: Any, like: Any = None) -> Any:
    """Plan with ``cfg``; ``like``: a plan of the same method to re-time (min-snap) for new bounds."""
    if method == "time-optimal":
        return plan_time_optimal(track, params, cfg)
    return plan_min_snap(track, params, cfg, warm=like)


def plan_and_fly(args: PlanRequest) -> dict[str, Any]:
    """Plan, re-simulate open loop, fly closed loop in the environment, write the result files into
    ``args.out``.

    trajectory.csv / .png: the plan; tracked_trajectory.csv / .png: the closed-loop flight;
    summary.json: planned figures (``lap_time_s`` is the planned lap) and ``tracked_*`` ones.
    """
    track, meta = get_track(args.track)
    twr = args.twr if args.twr is not None else float(meta.get("thrust_to_weight", FILE_TWR))
    check(twr, Rule(float, lo=1, lo_open=True), "option --twr (the quadrotor must hover)")
    for name in ("tol", "nodes_per_m", "bounds_margin"):
        check(getattr(args, name), positive(), option(name))
    check(args.margin, at_least(0, float), option("margin"))
    check(args.track_clearance, at_least(0, float), option("track_clearance"))
    check(args.laps, at_least(1), option("laps"))
    check(args.seed, SEED, option("seed"))
    if args.max_body_rate is not None:
        check(args.max_body_rate, positive(), option("max_body_rate"))
    check(args.track_margin, Rule(float, lo=0, hi=1 - 1 / twr, hi_open=True), f"{option('track_margin')} (hover)")
    if args.method not in METHODS:
        raise InputError(f"option --method: {args.method!r} is not one of {', '.join(METHODS)}")
    if args.gate_mode not in GATE_MODES:
        raise InputError(f"option --gate-mode: {args.gate_mode!r} is not one of {', '.join(GATE_MODES)}")
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise InputError(f"{args.out}: exists and is not a directory (the output directory)")
    params = paper_quad(twr)
    if args.method == "time-optimal":
        cfg: Any = TimeOptConfig(gate_mode=args.gate_mode, tol=args.tol, margin=args.margin,
                                 nodes_per_m=args.nodes_per_m, max_body_rate=args.max_body_rate)
    else:
        cfg = MinSnapConfig(max_body_rate=args.max_body_rate)
    plan = _plan(args.method, track, params, cfg)
    attach_resim(params, track, plan)
    rest = _plan(args.method, from_rest_track(track), params, cfg) if track.closed else plan
    ref_params = reduce_thrust(params, args.track_margin)
    ref_cfg = dataclasses.replace(cfg, clearance=args.track_clearance) if args.method == "time-optimal" else cfg
    ref_plan = plan if args.track_margin == 0 and ref_cfg == cfg else _plan(args.method, track, ref_params, ref_cfg,
                                                                           like=plan)
    env_cfg = EnvConfig(bounds_margin=args.bounds_margin)
    rollout = fly(ref_plan, track, params, args.laps, env_cfg, reference_params=ref_params)
    name = track_name(args.track, meta)
    config = {"planner": dataclasses.asdict(cfg), "thrust_to_weight": twr, "mass_kg": float(params.mass),
              "track_arg": args.track, "track_margin": args.track_margin, "laps": args.laps,
              "track_clearance": args.track_clearance, "body_radius_m": float(params.radius),
              "frame": {"width_m": track.frame_width, "depth_m": track.frame_depth},
              "env": dataclasses.asdict(env_cfg), "controller": "SE(3) (droneracing.baselines.se3), default gains"}
    summary = {**plan_summary(plan, track, name, config, args.seed, float(params.radius)),
               **tracked_fields(summarize(rollout, args.laps)),
               "from_rest_s": rest.lap_time, "flying_lap_s": plan.lap_time,
               "from_rest_solver_status": rest.solver_status,
               "tracked_reference_lap_time_s": ref_plan.lap_time,
               "tracked_reference_compute_time_s": 0.0 if ref_plan is plan else ref_plan.compute_time_s}
    out = Path(args.out)
    write_trajectory_csv(out / "trajectory.csv", plan.times, plan.states, plan.thrusts)
    write_trajectory_csv(out / "tracked_trajectory.csv", rollout.t, rollout.states, rollout.thrusts)
    write_json(out / "summary.json", summary)
    plot_trajectory(track, plan.states[:, :3], plan.states[:, 7:10], out / "trajectory.png",
                    f"{name} {plan.method}: planned lap {plan.lap_time:.2f} s")
    plot_trajectory(track, rollout.states[:, :3], rollout.states[:, 7:10], out / "tracked_trajectory.png",
                    f"{name} {plan.method}, SE(3) tracking: {lap_text(summary, 'tracked_')}")
    return summary


def lap_text(summary: dict[str, Any], prefix: str = "") -> str:
    if summary[prefix + "crashed"]:
        return f"crashed after {summary[prefix + 'gates_passed']} gates"
    lap = summary[prefix + "lap_time_s"]
    return "no complete lap" if lap is None else f"lap {lap:.3f} s"

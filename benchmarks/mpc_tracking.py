"""The tracking MPC beside the SE(3) tracker on Split-S: the same time-optimal reference, the same judge.

The reference is the time-optimal lap of Split-S planned for the paper's quadrotor (TWR 3.3) with
``thrust_max`` x (1 - margin) and 0.1 m between the body and the frames, preceded by the minimum-time
lead-in from the start at rest (``droneracing.baselines.tracking.lead_in``). Three controllers fly it
from the start at rest for 2 timed laps through ``droneracing.core.env`` (10 m crash box, as
``droneracing plan``): the MPC with IPOPT (its default), the MPC with the SQP solver, both with the
rigid-body model (``MPCConfig(motor_lag=False, drag=False)``), and the SE(3) tracker; each on the
quadrotor it models, on one 20% lighter and one 20% heavier (the controllers keep the nominal mass;
their commands are normalized with the model's rotor bounds), and with the simulator's motor lag and
drag on, which none of them models. In that last world a fourth row flies the MPC (IPOPT) whose model
has the lag and the drag (``MPCConfig(motor_lag=True, drag=True)``, reading the produced rotor thrusts).
Tracking error: the distance from the reference's position at the same time, every control period.

Usage: .venv/bin/python benchmarks/mpc_tracking.py [--margin 0.1] [--laps 2] [--out PATH]
Writes benchmarks/results/mpc_tracking.json (by default).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import jax

from droneracing.baselines.mpc import MPCConfig, fly_mpc, position_error, reference_for_plan, tracking_figures
from droneracing.baselines.se3 import SE3Gains, make_tracking_policy
from droneracing.baselines.timeopt import TimeOptConfig, plan_time_optimal
from droneracing.baselines.tracking import reduce_thrust
from droneracing.core.dynamics import SimConfig, paper_quad
from droneracing.core.env import EnvConfig, make_params
from droneracing.core.files import provenance, write_json
from droneracing.core.track import get_track
from droneracing.evaluation.rollout import evaluate, summarize

RESULTS = Path(__file__).parent / "results"
ENV = EnvConfig(bounds_margin=10.0)  # as `droneracing plan`
UNMODELLED = dataclasses.replace(ENV, sim=SimConfig(motor_lag=True, drag=True))  # what no controller models
CASES = ((1.0, ENV), (0.8, ENV), (1.2, ENV), (1.0, UNMODELLED))  # (flown mass / modelled mass, environment)
RIGID = MPCConfig(motor_lag=False, drag=False)
"""The MPC of the rows "mpc" and "mpc-sqp": the rigid-body model, whatever the simulator."""
MODELLED = MPCConfig(motor_lag=True, drag=True)
"""The MPC of the row "mpc-lagdrag" (in the lag+drag world only): its model has the motor lag and the drag."""


def se3_flight(reference, track, world, model, env: EnvConfig, laps: int, max_time: float) -> dict:
    """The SE(3) tracker (built for ``model``) flying ``reference`` on ``world``: summary and tracking figures."""
    policy = make_tracking_policy(reference, model, SE3Gains())
    t0 = time.perf_counter()
    rollout = evaluate(env, make_params(world, track), policy, laps=laps, max_time=max_time, key=jax.random.PRNGKey(0))
    wall = time.perf_counter() - t0
    return {**tracking_figures(rollout, position_error(rollout, reference)), "summary": summarize(rollout, laps),
            "wall_s": wall}


def mpc_flight(reference, track, world, model, env: EnvConfig, laps: int, mpc: MPCConfig) -> dict:
    """The tracking MPC (model ``model``) flying ``reference`` on ``world``: summary and tracking figures."""
    t0 = time.perf_counter()
    flight = fly_mpc(reference, track, world, model, laps=laps, env_cfg=env, mpc=mpc)
    wall = time.perf_counter() - t0
    return {**flight.figures(), "summary": summarize(flight.rollout, laps), "wall_s": wall}


def main() -> None:
    """Plan Split-S, fly the reference with every controller in every world and write the figures."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--margin", type=float, default=0.1, help="share of thrust_max kept back in the plan")
    ap.add_argument("--laps", type=int, default=2)
    ap.add_argument("--out", type=Path, default=RESULTS / "mpc_tracking.json")
    args = ap.parse_args()
    track, meta = get_track("split_s")
    model = paper_quad(float(meta["thrust_to_weight"]))
    weak = reduce_thrust(model, args.margin)
    plan = plan_time_optimal(track, weak, TimeOptConfig(clearance=0.1))
    reference = reference_for_plan(plan, track, weak)
    lead_in_s = float(reference.loop_start)
    max_time = lead_in_s + (args.laps + 0.5) * plan.lap_time + 2.0
    mpcs = {"mpc": RIGID, "mpc-sqp": dataclasses.replace(RIGID, solver="sqp"), "mpc-lagdrag": MODELLED}
    rows = []
    for factor, env in CASES:
        world = model.replace(mass=model.mass * factor)
        names = ("mpc", "mpc-sqp", "se3") + (("mpc-lagdrag",) if env.sim.motor_lag or env.sim.drag else ())
        for name in names:
            load = os.getloadavg()[0]
            if name == "se3":
                figures = se3_flight(reference, track, world, model, env, args.laps, max_time)
                modelled = {"model_motor_lag": False, "model_drag": False}
            else:
                figures = mpc_flight(reference, track, world, model, env, args.laps, mpcs[name])
                modelled = {"model_motor_lag": mpcs[name].motor_lag, "model_drag": mpcs[name].drag}
            row = {"controller": name, "mass_factor": factor, "motor_lag": env.sim.motor_lag, "drag": env.sim.drag,
                   **modelled, "load_1min": load, **figures}
            rows.append(row)
            print({k: v for k, v in row.items() if k != "summary"}, flush=True)
    write_json(args.out, {
        "track": "split_s", "thrust_to_weight": meta["thrust_to_weight"], "margin": args.margin, "laps": args.laps,
        "planned_lap_s": plan.lap_time, "plan_status": plan.solver_status, "lead_in_s": lead_in_s,
        "mpc": {name: dataclasses.asdict(cfg) for name, cfg in mpcs.items()}, "se3": dataclasses.asdict(SE3Gains()),
        "env": {"bounds_margin": ENV.bounds_margin}, "rows": rows, "cpus": os.cpu_count(),
        **provenance(config={**vars(args), "out": str(args.out)})})


if __name__ == "__main__":
    main()

"""Evaluate a run directory's best policy: summary.json, trajectory.csv and the plots."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import numpy as np

from droneracing.core.env import make_params
from droneracing.core.files import provenance, write_csv_rows, write_json
from droneracing.core.randomization import episode_world
from droneracing.core.track import load_track, stack_tracks, track_length, unpad_track
from droneracing.core.validation import InputError, at_least, check, unit
from droneracing.evaluation import races as mt
from droneracing.evaluation.plots import plot_perturbed, plot_track_grid
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config_file import config_to_dict
from droneracing.learning.report import DeterministicPolicy, plot_learning_curve, track_evaluator, write_results
from droneracing.runs.run import POLICIES, Run


def evaluate_run(run_dir: str | Path, laps: int = 4, policy: str = "best") -> dict:
    """Fly the run's ``policy`` (best or last) for ``laps``; write summary.json, trajectory.csv and the
    plots, into the run directory for the best policy and into its ``eval_last/`` for the last."""
    run_dir = Path(run_dir)
    run = Run.load(run_dir, policy)
    out = run_dir if policy == "best" else run_dir / "eval_last"
    out.mkdir(exist_ok=True)
    params = make_params(run.quad, run.track)
    rollout, summary = track_evaluator(run.config, run.env_config, params, run.model, laps)(run.net_params, run.stats)
    meta = ckpt.load_meta(run_dir) if (run_dir / ckpt.CHECKPOINT).exists() else {}
    extra = {"policy_file": run.policy_file, "train_steps": meta.get("steps"), "train_wall_s": meta.get("wall_s"),
             "best_found_at_steps": meta.get("best_steps"), "best_found_at_wall_s": meta.get("best_wall_s")}
    full = write_results(out, run.config, run.track, rollout, summary, seed=run.seed, extra=extra)
    plot_learning_curve(run_dir, run_dir / "learning_curve.png")
    return full


GRID = 12
"""Races drawn in the grid of ``evaluate --tracks / --random-tracks``."""


def load_track_dir(path: str | Path) -> list[tuple[str, object, dict]]:
    """(file name, Track, metadata) of every track file (.yaml, .yml) in a directory, sorted by name;
    an InputError naming the directory if it has none, a TrackError naming a file that is invalid."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"option --tracks: {path} is not a directory")
    files = sorted(p for p in path.iterdir() if p.suffix in (".yaml", ".yml") and p.is_file())
    if not files:
        raise InputError(f"option --tracks: {path} holds no track files (.yaml, .yml)")
    return [(p.name, *load_track(p)) for p in files]


def many_tracks_options(tracks_dir=None, random_tracks=None, randomize_gates=None, level: float = 1.0,
                        samples: int = 1000, laps: int = 4) -> dict:
    """What a many-track summary.json records of its tracks under ``config`` (the options that matter
    for the kind of tracks raced; the others None)."""
    return {"tracks_dir": None if tracks_dir is None else str(tracks_dir), "random_tracks": random_tracks,
            "randomize_gates": randomize_gates, "level": level if random_tracks is not None else None,
            "samples": samples if randomize_gates is not None else None, "laps": laps}


def evaluate_many(run_dir: str | Path, *, tracks_dir: str | Path | None = None, random_tracks: int | None = None,
                  randomize_gates: float | None = None, samples: int = 1000, seed: int = 1, laps: int = 4,
                  out: str | Path | None = None, record: int = 100, level: float = 1.0,
                  policy: str = "best") -> dict:
    """Race the run's ``policy`` (best or last) on many tracks, each from its start at rest (open courses once,
    circuits for ``laps`` laps), with the quadrotor it was trained for: every track file of
    ``tracks_dir``, ``random_tracks`` random courses of complexity ``level``, or ``samples``
    perturbations of the run's track at level ``randomize_gates``. Writes summary.json (the aggregate
    and every race), tracks.csv and a plot to ``out`` (default: a directory in the run); returns the summary."""
    given = [x is not None for x in (tracks_dir, random_tracks, randomize_gates)]
    if sum(given) != 1:
        raise InputError("give one of --tracks DIR, --random-tracks N, --randomize-gates LEVEL")
    # Options first, then the track files, then the run: a mistake is named before anything slow runs.
    if random_tracks is not None:
        check(random_tracks, at_least(1), "option --random-tracks")
        check(level, unit(), "option --level")
    if randomize_gates is not None:
        check(randomize_gates, unit(), "option --randomize-gates")
        check(samples, at_least(1), "option --samples")
    check(laps, at_least(1), "option --laps")
    if policy not in POLICIES:
        raise InputError(f"option --policy: {policy!r} is not one of {', '.join(POLICIES)}")
    loaded = load_track_dir(tracks_dir) if tracks_dir is not None else None
    run = Run.load(run_dir, policy)  # a race needs the policy, the quadrotor and the track: nothing to train
    cfg, quad, source = run.config, run.quad, run.policy_file
    env_cfg, params, racer = run.env_config, make_params(run.quad, run.track), DeterministicPolicy(run.model)
    twr = float(4 * quad.thrust_max / (quad.mass * quad.gravity))
    groups, kind = [], ""  # (names, batched tracks, extra columns)
    if tracks_dir is not None:
        kind = f"tracks_{Path(tracks_dir).resolve().name}"
        for closed in (False, True):
            part = [(n, t, m) for n, t, m in loaded if t.closed == closed]
            if part:
                flag = [None if "thrust_to_weight" not in m or abs(m["thrust_to_weight"] - twr) < 1e-3
                        else m["thrust_to_weight"] for _, _, m in part]
                groups.append(([n for n, _, _ in part], stack_tracks([t for _, t, _ in part]),
                               {"file_twr_differs": flag}))
    elif random_tracks is not None:
        kind = f"random_{random_tracks}_seed{seed}" + ("" if level == 1.0 else f"_level{level:g}")
        size = float(cfg.gate_size or 1.6)
        batch = mt.random_tracks(jax.random.PRNGKey(seed), random_tracks, cfg.random_gates, level, size)
        groups.append(([f"random_{i:04d}" for i in range(random_tracks)], batch, {}))
    else:
        if cfg.track_sampler == "random":
            raise InputError("option --randomize-gates: the run was trained on random tracks; it has no track to "
                             "perturb (use --random-tracks N or --tracks DIR)")
        kind = f"gates_{randomize_gates:g}_{samples}_seed{seed}"
        batch = mt.perturbed_tracks(jax.random.PRNGKey(seed), samples, run.track, randomize_gates,
                                    cfg.perturb_bounds)
        groups.append(([f"perturbed_{i:04d}" for i in range(samples)], batch, {}))
    kind += "" if policy == "best" else f"_{policy}"
    out = Path(out) if out is not None else Path(run_dir) / f"eval_{kind}"
    out.mkdir(parents=True, exist_ok=True)
    if randomize_gates is None:
        record = min(record, GRID)  # only the grid's races are drawn
    all_rows, results, shown = [], [], []
    for names, tracks, extra in groups:
        steps = mt.race_steps(tracks, laps, cfg.eval_max_lap_s, env_cfg.sim.ctrl_dt)
        args = (run.net_params, run.stats)
        recorded = None
        if len(shown) < record:  # the races drawn, recorded (when they are all, their results are the group's)
            part = jax.tree.map(lambda x: x[:record - len(shown)], tracks)
            rec = mt.batched_race(env_cfg, params, steps, laps, racer, record=True)
            recorded, (pos, speed, live) = jax.device_get(rec(args, part))
            shown += [(unpad_track(jax.tree.map(lambda x, i=i: x[i], part)), (pos[i], speed[i], live[i]), names[i],
                       bool(recorded.success[i])) for i in range(part.pos.shape[0])]
        if recorded is not None and len(recorded.success) == len(names):
            result = jax.tree.map(np.asarray, recorded)
        else:
            fn = mt.batched_race(env_cfg, params, steps, laps, racer)
            result = mt.race_many(fn, args, tracks)
        results.append(result)
        lengths = [round(track_length(unpad_track(jax.tree.map(lambda x: x[i], tracks))), 2) for i in range(len(names))]
        count = tracks.pos.shape[-2] if tracks.count is None else tracks.count  # batched: num_gates is not per track
        gates = [int(n) for n in np.broadcast_to(np.asarray(count), (len(names),))]
        all_rows += mt.rows(result, names, {"gates": gates, "length_m": lengths,
                                            "closed": [bool(tracks.closed)] * len(names), **extra})
    merged = jax.tree.map(lambda *x: np.concatenate(x), *results)
    meta = ckpt.load_meta(run_dir) if (Path(run_dir) / ckpt.CHECKPOINT).exists() else {}
    summary = {"run": str(run_dir), "policy_file": source, "train_steps": meta.get("steps"), "evaluation": kind,
               "laps_on_circuits": laps, "thrust_to_weight": round(twr, 4), **mt.aggregate(merged),
               **mt.crash_places(merged, np.asarray([r["gates"] for r in all_rows])),
               **provenance(seed, {**many_tracks_options(tracks_dir, random_tracks, randomize_gates, level, samples,
                                                         laps),
                                   "perturb_bounds": list(cfg.perturb_bounds), "train_config": config_to_dict(cfg)}),
               "races": all_rows}
    write_json(out / "summary.json", summary)
    write_csv_rows(out / "tracks.csv", all_rows)
    agg = f"{summary['success_rate'] * 100:.1f}% success, {summary['crashes_per_1000']:.0f} crashes/1000"
    if randomize_gates is not None:
        plot_perturbed(unpad_track(run.track), [t for t, *_ in shown], [tr for _, tr, *_ in shown],
                       out / "races.png", title=f"{len(shown)} races, gate randomization {randomize_gates:g}: {agg}")
    else:
        grid = shown[:GRID]
        plot_track_grid([t for t, *_ in grid], [tr for _, tr, *_ in grid],
                        [f"{n}{'' if ok else ' (x)'}" for _, _, n, ok in grid], out / "races.png",
                        title=f"{kind}: {agg}")
    return summary


def evaluate_mismatch(run_dir: str | Path, level: float, samples: int = 100, seed: int = 1, laps: int = 4,
                      out: str | Path | None = None, policy: str = "best") -> dict:
    """Race the run's ``policy`` on its track from the start at rest, ``samples`` times, each on a
    quadrotor drawn off the run's by up to ``level`` (mass, inertia, thrust, drag, motor lag, latency:
    :func:`droneracing.core.randomization.mismatch`; motor lag and drag always simulated). Writes
    summary.json (success rate, mean lap, closest crossing, every race with its quadrotor) and
    races.csv to ``out`` (default: a directory in the run); returns the summary."""
    check(level, unit(hi_open=True), "option --mismatch")
    check(samples, at_least(1), "option --samples")
    check(laps, at_least(1), "option --laps")
    if policy not in POLICIES:
        raise InputError(f"option --policy: {policy!r} is not one of {', '.join(POLICIES)}")
    run = Run.load(run_dir, policy)
    cfg, env_cfg = run.config, run.env_config
    if cfg.track_sampler == "random":
        raise InputError("option --mismatch: the run was trained on random tracks; it has no track to race")
    params = make_params(run.quad, run.track)
    steps = mt.race_steps(run.track, laps, cfg.eval_max_lap_s, env_cfg.sim.ctrl_dt)
    keys = jax.random.split(jax.random.PRNGKey(seed), samples)
    racer = DeterministicPolicy(run.model)(run.net_params, run.stats)
    result = jax.tree.map(np.asarray, mt.mismatch_races(env_cfg, params, steps, laps, racer, level, keys))
    world = mt.race_config(env_cfg, steps, level).randomize
    quads, latency = jax.device_get(jax.vmap(lambda k: episode_world(world, k, run.quad))(keys))
    nominal = {"mass": float(run.quad.mass), "thrust_max": float(run.quad.thrust_max)}
    extra = {"mass_factor": [round(float(m) / nominal["mass"], 5) for m in quads.mass],
             "thrust_factor": [round(float(f) / nominal["thrust_max"], 5) for f in quads.thrust_max],
             "inertia_kg_m2": [[round(float(v), 7) for v in j] for j in quads.inertia],
             "drag_1_s": [[round(float(v), 5) for v in d] for d in quads.drag],
             "motor_tau_s": [round(float(t), 5) for t in quads.motor_tau],
             "latency_periods": [int(env_cfg.latency + k) for k in latency]}
    races = mt.rows(result, [f"quad_{i:04d}" for i in range(samples)], extra)
    kind = f"mismatch_{level:g}_{samples}_seed{seed}" + ("" if policy == "best" else f"_{policy}")
    out = Path(out) if out is not None else Path(run_dir) / f"eval_{kind}"
    out.mkdir(parents=True, exist_ok=True)
    meta = ckpt.load_meta(run_dir) if (Path(run_dir) / ckpt.CHECKPOINT).exists() else {}
    summary = {"run": str(run_dir), "policy_file": run.policy_file, "train_steps": meta.get("steps"),
               "evaluation": kind, "mismatch": level, "laps_on_circuits": laps,
               "world": {**dataclasses.asdict(world), "motor_lag": True, "drag": True},
               **mt.aggregate(result),
               **provenance(seed, {"mismatch": level, "samples": samples, "laps": laps,
                                   "train_config": config_to_dict(cfg)}),
               "races": races}
    write_json(out / "summary.json", summary)
    write_csv_rows(out / "races.csv", [{k: (";".join(map(str, v)) if isinstance(v, list) else v)
                                        for k, v in row.items()} for row in races])
    return summary

"""argparse sub-commands: ``train``, ``evaluate`` and ``demo`` (options generated from PPOConfig)."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path

from droneracing.core.validation import SEED, at_least, check
from droneracing.interfaces.train_options import add_config_options, request_of
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig, shown
from droneracing.learning.request import check_request, late_schedules, preset_applied, train
from droneracing.runs.evaluation import evaluate_many, evaluate_mismatch, evaluate_run


def cmd_train(args: argparse.Namespace) -> int:
    """Train (or resume) a run and evaluate its best policy."""
    req = request_of(args)
    cfg = check_request(req)
    resumed = req.resume and (req.out / ckpt.CONFIG).exists()
    applied = {} if resumed else preset_applied(req)
    if applied and not req.quiet:
        whose = ("--random-tracks" if cfg.track_sampler == "random" else
                 f"{cfg.track}: from the track's data and --randomize-gates,"
                 if cfg.track_sampler == "perturbed" else f"{cfg.track}: from the track's data,")
        print(f"{whose} training settings {', '.join(f'{k}={shown(v)}' for k, v in applied.items())} "
              "(options override them)")
    late = late_schedules(cfg, applied)
    if late and cfg.schedule_clock == "steps":
        print(f"note: the schedules {', '.join(late)} change beyond this run's total_steps {cfg.total_steps} "
              "(their step counts are absolute, not shares of the run)", file=sys.stderr)
    argv = getattr(args, "argv", None)
    cfg, meta = train(req, command=shlex.join(["droneracing", *argv]) if argv is not None else None, cfg=cfg)
    best = meta.get("best_lap_time_s")
    if cfg.track_sampler != "fixed":
        v = meta.get("best_validation") or {}
        print(f"trained {args.out}: best validation crash ratio {v.get('crash_ratio')} on {cfg.validation_tracks} "
              f"{cfg.track_sampler} tracks (mean lap {v.get('mean_lap_time_s')} s)")
    else:
        print(f"trained {args.out}: best nominal lap {best:.3f} s" if best else f"trained {args.out}: no "
              f"crash-free {cfg.eval_laps}-lap evaluation yet")
    if not args.no_evaluate:
        return _evaluate(Path(args.out), cfg.eval_laps)
    return 0


def _evaluate(run_dir: Path, laps: int, policy: str = "best") -> int:
    if (run_dir / ckpt.CONFIG).is_file() and ckpt.load_config(run_dir)[0].track_sampler == "random":
        # its track is a placeholder: race unseen courses instead
        return _evaluate_many(run_dir, argparse.Namespace(tracks=None, random_tracks=1000, randomize_gates=None,
                                                          samples=1000, seed=1, laps=laps, out=None, level=1.0,
                                                          policy=policy))
    summary = evaluate_run(run_dir, laps, policy)
    lap = f"{summary['lap_time_s']:.3f} s" if summary["lap_time_s"] else "no complete lap"
    print(f"{summary['track']}: lap time {lap}, laps {summary['lap_times_s']}, crashed {summary['crashed']}, "
          f"gates passed {summary['gates_passed']}")
    out = run_dir if policy == "best" else run_dir / "eval_last"
    print(f"wrote {out / 'summary.json'}, {out / 'trajectory.csv'}, {out / 'trajectory.png'}, "
          f"{run_dir / 'learning_curve.png'}")
    return 0


def _evaluate_many(run_dir: Path, args: argparse.Namespace) -> int:
    s = evaluate_many(run_dir, tracks_dir=args.tracks, random_tracks=args.random_tracks,
                      randomize_gates=args.randomize_gates, samples=args.samples, seed=args.seed, laps=args.laps,
                      out=args.out, level=args.level, policy=args.policy)
    lap = f"{s['mean_lap_time_s']:.3f} s" if s["mean_lap_time_s"] else "none"
    print(f"{s['evaluation']}: {s['tracks']} tracks, success {100 * s['success_rate']:.1f}%, "
          f"{s['crashes_per_1000']:.1f} crashes per 1000, mean lap of successful races {lap}")
    if s["crash_kinds"]:
        print("crashes: " + ", ".join(f"{n} {kind}" for kind, n in s["crash_kinds"].items()))
        print("heading for gate: " + ", ".join(f"{g}: {n}" for g, n in s["crash_gates"].items())
              + f"; {s['first_lap_crashes']} before the first gate's second pass")
    flagged = [r["name"] for r in s["races"] if r.get("file_twr_differs")]
    if flagged:
        print(f"flown at thrust-to-weight {s['thrust_to_weight']:g}, not their files' own: {', '.join(flagged)}")
    out = Path(args.out) if args.out else run_dir / f"eval_{s['evaluation']}"
    print(f"wrote {out / 'summary.json'}, {out / 'tracks.csv'}, {out / 'races.png'}")
    return 0


def _evaluate_mismatch(run_dir: Path, args: argparse.Namespace) -> int:
    samples = 100 if args.samples is None else args.samples
    s = evaluate_mismatch(run_dir, args.mismatch, samples=samples, seed=args.seed, laps=args.laps, out=args.out,
                          policy=args.policy)
    lap = f"{s['mean_lap_time_s']:.3f} s" if s["mean_lap_time_s"] else "none"
    margin = s["min_margin_m"]
    closest = f"{margin['min']:.3f} m (mean of races {margin['mean']:.3f} m)" if margin else "none"
    print(f"{s['evaluation']}: {s['tracks']} quadrotors, success {100 * s['success_rate']:.1f}%, mean lap of "
          f"successful races {lap}, closest crossing {closest}")
    if s["crash_kinds"]:
        print("crashes: " + ", ".join(f"{n} {kind}" for kind, n in s["crash_kinds"].items()))
    out = Path(args.out) if args.out else run_dir / f"eval_{s['evaluation']}"
    print(f"wrote {out / 'summary.json'}, {out / 'races.csv'}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate a run's best (or last) policy: K laps of its track, races on many tracks, or on many
    mismatched quadrotors."""
    check(args.laps, at_least(1), "option --laps")
    if args.mismatch is not None:
        check(args.seed, SEED, "option --seed")
        return _evaluate_mismatch(Path(args.run_dir), args)
    if args.samples is None:
        args.samples = 1000
    if args.tracks is not None or args.random_tracks is not None or args.randomize_gates is not None:
        check(args.seed, SEED, "option --seed")
        return _evaluate_many(Path(args.run_dir), args)
    return _evaluate(Path(args.run_dir), args.laps, args.policy)


def cmd_demo(args: argparse.Namespace) -> int:
    """Train on Split-S with the built-in defaults for a few minutes, then evaluate."""
    args.track, args.steps, args.resume, args.no_evaluate = "split_s", None, False, False
    if (Path(args.out) / ckpt.CHECKPOINT).exists():
        args.resume = True  # a second demo continues the first rather than refusing its directory
    for f in dataclasses.fields(PPOConfig):
        setattr(args, f.name, None)
    return cmd_train(args)


def add_train_parser(subparsers) -> argparse.ArgumentParser:
    """``train --track NAME --out DIR [--minutes M | --steps N] [--seed S] [--resume] [config options]``."""
    p = subparsers.add_parser("train", help="train a PPO racing policy")
    p.add_argument("--track", default=None, help="built-in track (split_s, alphapilot, airsim) or YAML path "
                                                 "[split_s, or the run's own on --resume]")
    p.add_argument("--out", required=True, help="run directory for checkpoints, logs and results")
    p.add_argument("--minutes", type=float, default=None,
                   help="wall-clock training budget (default: none; with no budget, train for --total-steps)")
    p.add_argument("--steps", type=int, default=None,
                   help="environment-step budget (default: none); a new run also takes it as its total_steps "
                        "(the constant learning rate's anneal) unless --total-steps or the file gives one; "
                        "the step counts of schedules stay as they are")
    p.add_argument("--seed", type=int, default=0, help="seed of the run [0]")
    p.add_argument("--resume", action="store_true", help="continue from the run directory's checkpoint")
    p.add_argument("--snapshots", default=None, metavar="STEPS[,STEPS...]",
                   help="also keep the run directory as its checkpoint at these step counts left it, in "
                        "OUT/snapshots/STEPS: a copy of one resumes from there with other settings (a branch)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-evaluate", action="store_true", help="skip the final evaluation")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="YAML or JSON file of config fields (a run's config.json too); options override it")
    p.add_argument("--random-tracks", action="store_true",
                   help="train a universal policy: a new random course per episode (= --track-sampler random; "
                        "the paper's quadrotor at thrust-to-weight 6.4, 1.6 m gates unless --twr / --gate-size)")
    p.add_argument("--randomize-gates", type=float, default=None, metavar="LEVEL",
                   help="displace the track's gates per episode, at LEVEL in [0, 1] of --perturb-bounds "
                        "(= --track-sampler perturbed --track-level LEVEL, with track replay and the lr and crash "
                        "penalty on the curriculum's clock)")
    add_config_options(p)
    p.set_defaults(func=cmd_train)
    return p


def add_evaluate_parser(subparsers) -> argparse.ArgumentParser:
    """``evaluate RUN_DIR [--laps K]``."""
    p = subparsers.add_parser("evaluate", help="evaluate a trained PPO run")
    p.add_argument("run_dir", help="a directory written by `train`")
    p.add_argument("--laps", type=int, default=4, help="laps flown from the start at rest (on circuits) [4]")
    p.add_argument("--policy", default="best", choices=("best", "last"),
                   help="best (the run's best evaluation in training) or last [best]")
    many = p.add_mutually_exclusive_group()
    many.add_argument("--tracks", default=None, metavar="DIR", help="race every track file of a directory")
    many.add_argument("--random-tracks", type=int, default=None, metavar="N",
                      help="race N random courses of complexity --level (from --seed)")
    many.add_argument("--randomize-gates", type=float, default=None, metavar="LEVEL",
                      help="race --samples perturbations of the run's track at LEVEL in [0, 1]")
    many.add_argument("--mismatch", type=float, default=None, metavar="LEVEL",
                      help="race the run's track on --samples quadrotors off the trained one by up to LEVEL in "
                           "[0, 1) (mass, inertia, thrust, drag, motor lag, latency)")
    p.add_argument("--level", type=float, default=1.0,
                   help="complexity in [0, 1] of the --random-tracks courses [1: full, the test of Table III]")
    p.add_argument("--samples", type=int, default=None,
                   help="perturbed tracks for --randomize-gates [1000], quadrotors for --mismatch [100]")
    p.add_argument("--seed", type=int, default=1, help="seed of the random or perturbed tracks or the quadrotors [1]")
    p.add_argument("--out", default=None, help="directory for the results of a many-track evaluation "
                                               "[RUN_DIR/eval_<what>]")
    p.set_defaults(func=cmd_evaluate)
    return p


def add_demo_parser(subparsers) -> argparse.ArgumentParser:
    """``demo [--minutes M] [--out DIR]``."""
    p = subparsers.add_parser("demo", help="train on Split-S for a few minutes and evaluate")
    p.add_argument("--minutes", type=float, default=8.0,
                   help="training budget in minutes [8]")
    p.add_argument("--out", default="runs/demo", help="run directory [runs/demo]; a second demo there resumes it")
    p.add_argument("--seed", type=int, default=0, help="seed of the run [0]")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_demo)
    return p

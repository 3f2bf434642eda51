"""argparse sub-commands: ``train``, ``evaluate`` and ``demo`` (options generated from PPOConfig)."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from pathlib import Path
from typing import Callable

from droneracing.ppo.config import SCHEDULE_FIELDS, SECTIONS, PPOConfig, Schedule, check_config
from droneracing.ppo.recipe import (
    RANDOM_TRACKS_SETTINGS,
    constant_lr_unless_annealed,
    preset,
    randomized_gates_settings,
    track_config,
)
from droneracing.validation import SEED, InputError, at_least, check, one_line, option, positive, steps, unit

_SKIP = {"track"}


def _parse_bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected integers separated by commas (64,64), got {text!r}") from None


def _float_list(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas (1,1,0.5,0.3), got {text!r}") from None


def _schedule(text: str) -> Schedule:
    try:
        return Schedule.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _shown(default) -> str:
    if isinstance(default, Schedule):
        return str(default.start) if default.constant else ",".join(
            str(v) for v in (default.start, default.end, default.start_steps, default.end_steps))
    return ",".join(map(str, default)) if isinstance(default, tuple) else str(default)


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    """One --option per PPOConfig field, its help taken from the field's docstring, grouped by section."""
    docs = _field_docs()
    fields = {f.name: f for f in dataclasses.fields(PPOConfig)}
    for section, names in SECTIONS.items():
        group = parser.add_argument_group(f"config section '{section}' (defaults in brackets)")
        for name in names:
            if name in _SKIP:
                continue
            default = fields[name].default
            tuple_kind = _float_list if isinstance(default, tuple) and isinstance(default[0], float) else _int_list
            kind = {bool: _parse_bool, tuple: tuple_kind, Schedule: _schedule}.get(type(default), type(default))
            flag = {"nargs": "?", "const": True} if isinstance(default, bool) else {}  # a bare --curriculum means true
            group.add_argument(f"--{name.replace('_', '-')}", dest=name, type=kind, default=None, **flag,
                               metavar=type(default).__name__.upper(), help=f"{docs.get(name, '')} [{_shown(default)}]")


def _field_docs() -> dict[str, str]:
    """Field docstrings of PPOConfig, read from its source."""
    import ast
    import inspect

    from droneracing.ppo import config
    tree = ast.parse(inspect.getsource(config))
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "PPOConfig")
    docs, last = {}, None
    for node in cls.body:
        if isinstance(node, ast.AnnAssign):
            last = node.target.id
        elif isinstance(node, ast.Expr) and isinstance(getattr(node, "value", None), ast.Constant) and last:
            docs[last], last = str(node.value.value).replace("%", "%%"), None
    return docs


def settings_markdown() -> str:
    """The table of every config field by section (docs/training.md), from the fields' docstrings."""
    docs = _field_docs()
    fields = {f.name: f for f in dataclasses.fields(PPOConfig)}
    lines = []
    for section, names in SECTIONS.items():
        lines += [f"**Section `{section}`**", "", "| option | default | what it does |", "|---|---|---|"]
        for name in names:
            text = " ".join(docs.get(name, "").replace("%%", "%").split()).replace("|", "\\|")
            lines.append(f"| `--{name.replace('_', '-')}` | {_shown(fields[name].default)} | {text} |")
        lines.append("")
    return "\n".join(lines)


def _overrides(args: argparse.Namespace) -> dict:
    """The config fields given as options (the shortcuts --random-tracks and --randomize-gates included;
    InputError where a shortcut contradicts the option it stands for)."""
    out = {f.name: getattr(args, f.name) for f in dataclasses.fields(PPOConfig)
           if f.name not in _SKIP and getattr(args, f.name, None) is not None}
    shortcuts = {"random_tracks": {"track_sampler": "random"} if getattr(args, "random_tracks", False) else {},
                 "randomize_gates": {} if getattr(args, "randomize_gates", None) is None else
                 {"track_sampler": "perturbed", "track_level": args.randomize_gates}}
    for name, fields in shortcuts.items():
        for field, value in fields.items():
            if field in out and out[field] != value:
                raise InputError(f"{option(name)} sets {field} {value}, but {option(field)} gives "
                                 f"{out[field]}: give one of them")
        out.update(fields)
    return out


def _file_config(args: argparse.Namespace) -> dict:
    """The fields of the --config file (YAML or JSON, in sections or flat), checked by name and value; {}
    without one."""
    if not getattr(args, "config", None):
        return {}
    if getattr(args, "_config_fields", None) is not None:  # read and checked once per command
        return args._config_fields
    import yaml

    from droneracing.ppo.checkpoint import run_config_fields
    from droneracing.ppo.config import config_from_dict, flat_fields
    path = Path(args.config)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise InputError(f"option --config: no such file: {path}") from None
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not valid YAML or JSON: {one_line(str(err))}") from None
    data = run_config_fields(data)  # a run's config.json works too
    cfg = config_from_dict(data, str(path))
    args._config_fields = {k: getattr(cfg, k) for k in flat_fields(data, str(path))}
    return args._config_fields


def _given(args: argparse.Namespace, new: bool = True) -> dict:
    """The config fields the --config file and the options set (the options over the file); for a new
    run, ``total_steps`` from --steps where neither sets it."""
    given = {**_file_config(args), **_overrides(args)}
    if new and getattr(args, "steps", None) and "total_steps" not in given:
        given["total_steps"] = args.steps
    return given


def _config(args: argparse.Namespace, base: PPOConfig | None = None) -> PPOConfig:
    """The options given on top of the --config file, on top of ``base`` (a resumed run's config) or,
    for a new run, of :func:`~droneracing.ppo.recipe.track_config` (the defaults and the run's preset)."""
    overrides = _given(args, new=base is None)
    track = args.track or overrides.pop("track", None)
    if base is not None:
        overrides = {**constant_lr_unless_annealed({"lr": base.lr}, overrides), **overrides}
        return dataclasses.replace(base, **({"track": track} if track else {}), **overrides)
    return track_config(track or PPOConfig.track, **overrides)


def _track_settings_applied(args: argparse.Namespace) -> dict:
    """The settings of the track (or of --random-tracks) a new run takes because neither the --config
    file nor an option gives them."""
    given = _given(args)
    return {k: v for k, v in _preset(args).items() if k not in given}


def _preset(args: argparse.Namespace) -> dict:
    """:func:`~droneracing.ppo.recipe.preset` of a new run: RANDOM_TRACKS_SETTINGS on random tracks, else
    the settings of the track (its own data), with those of :func:`randomized_gates_settings` on top of
    them on perturbed tracks."""
    given = _given(args)
    return preset(args.track or given.get("track", PPOConfig.track), given)


def _where(args: argparse.Namespace, base_file: Path | None) -> Callable[[str], str]:
    """Names a config field in messages: as the option given (--steps for the total_steps it sets), else
    as a field of the --config file, else of the resumed run's config.json, else as a setting of
    --random-tracks, --randomize-gates or the track."""
    given, in_file = _overrides(args), set(_file_config(args))
    resolved = _given(args, new=base_file is None)
    from_steps = "total_steps" in resolved and "total_steps" not in {*given, *in_file}  # set by --steps
    sampler = resolved.get("track_sampler", PPOConfig.track_sampler)
    settings = {} if base_file else _preset(args)
    randomized = set(RANDOM_TRACKS_SETTINGS) if sampler == "random" else set(
        randomized_gates_settings({})) if sampler == "perturbed" else set()
    shortcut = "--random-tracks" if sampler == "random" else "--randomize-gates"

    def where(name: str) -> str:
        if name == "total_steps" and from_steps:
            return "option --steps"
        if name in given:
            return option(name)
        if name in in_file:
            return f"{args.config}: field '{name}'"
        if base_file:
            return f"{base_file}: field '{name}'"
        if name in settings:
            return f"the setting '{name}' of {shortcut}" if name in randomized else f"the track's setting '{name}'"
        return f"the default of {option(name)}"
    return where


def check_train_args(args: argparse.Namespace) -> PPOConfig:
    """The resolved config of ``train``, once every option, the resumed config and the track are valid;
    InputError (or TrackError) otherwise. Nothing is written before this passes."""
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.train import track_and_quad
    for name, rule in (("minutes", positive()), ("steps", steps(1)), ("seed", SEED), ("randomize_gates", unit())):
        if getattr(args, name, None) is not None:
            check(getattr(args, name), rule, option(name))
    if getattr(args, "random_tracks", False) and getattr(args, "randomize_gates", None) is not None:
        raise InputError("options --random-tracks and --randomize-gates exclude each other")
    out = Path(args.out)
    base_file = out / ckpt.CONFIG if args.resume and (out / ckpt.CONFIG).exists() else None
    base = ckpt.load_config(out)[0] if base_file else None
    cfg = _config(args, base)
    where = _where(args, base_file)
    check_config(cfg, where)
    track, quad = track_and_quad(cfg)  # the track: TrackError naming the file and field
    if cfg.init_policy and base is None:  # a resumed run's weights come from its checkpoint
        import jax

        from droneracing.ppo.train import make_train
        shapes = jax.eval_shape(make_train(cfg, track, quad).init, jax.random.PRNGKey(0))
        ckpt.check_init_policy(cfg.init_policy, shapes, where("init_policy"), cfg.tanh_mean)
    return cfg


def cmd_train(args: argparse.Namespace) -> int:
    """Train (or resume) a run and evaluate its best policy."""
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.loop import run_training
    cfg = check_train_args(args)
    resumed = args.resume and (Path(args.out) / ckpt.CONFIG).exists()
    applied = {} if resumed else _track_settings_applied(args)
    if applied and not args.quiet:
        whose = ("--random-tracks" if cfg.track_sampler == "random" else
                 f"{cfg.track}: from the track's data and --randomize-gates,"
                 if cfg.track_sampler == "perturbed" else f"{cfg.track}: from the track's data,")
        print(f"{whose} training settings {', '.join(f'{k}={_shown(v)}' for k, v in applied.items())} "
              "(options override them)")
    late = [f"{k}={_shown(v)}" for k, v in applied.items()
            if k in SCHEDULE_FIELDS and not v.constant and v.end_steps > cfg.total_steps]
    if late and cfg.schedule_clock == "steps":
        print(f"note: the schedules {', '.join(late)} change beyond this run's total_steps {cfg.total_steps} "
              "(their step counts are absolute, not shares of the run)", file=sys.stderr)
    argv = getattr(args, "argv", None)
    meta = run_training(cfg, args.out, seed=args.seed, minutes=args.minutes, steps=args.steps,
                        resume=args.resume, quiet=args.quiet,
                        command=shlex.join(["droneracing", *argv]) if argv is not None else None)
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
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.evaluation import evaluate_run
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
    from droneracing.ppo.evaluation import evaluate_many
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


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate a run's best (or last) policy: K laps of its track, or races on many tracks."""
    check(args.laps, at_least(1), "option --laps")
    if args.tracks is not None or args.random_tracks is not None or args.randomize_gates is not None:
        check(args.seed, SEED, "option --seed")
        return _evaluate_many(Path(args.run_dir), args)
    return _evaluate(Path(args.run_dir), args.laps, args.policy)


def cmd_demo(args: argparse.Namespace) -> int:
    """Train on Split-S with the built-in defaults for a few minutes, then evaluate."""
    args.track, args.steps, args.resume, args.no_evaluate = "split_s", None, False, False
    from droneracing.ppo import checkpoint as ckpt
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
    _add_config_options(p)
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
    p.add_argument("--level", type=float, default=1.0,
                   help="complexity in [0, 1] of the --random-tracks courses [1: full, the test of Table III]")
    p.add_argument("--samples", type=int, default=1000, help="perturbed tracks for --randomize-gates [1000]")
    p.add_argument("--seed", type=int, default=1, help="seed of the random or perturbed tracks [1]")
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


def main(argv: list[str] | None = None) -> int:
    """``python -m droneracing.ppo.commands``: the ``droneracing`` command."""
    from droneracing.cli import main as cli_main
    return cli_main(argv)


if __name__ == "__main__":
    sys.exit(main())

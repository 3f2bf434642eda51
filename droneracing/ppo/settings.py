"""The settings of a ``train`` command: one option per PPOConfig field, and how a run's config is resolved
from its track's preset, the --config file, the options and, on --resume, the run's own config."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Callable

from droneracing.ppo.config import SECTIONS, PPOConfig, Schedule, check_config
from droneracing.ppo.recipe import (
    RANDOM_TRACKS_SETTINGS,
    constant_lr_unless_annealed,
    preset,
    randomized_gates_settings,
    track_config,
)
from droneracing.validation import SEED, InputError, check, flag, one_line, option, positive, short, steps, unit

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


def shown(default) -> str:
    if isinstance(default, Schedule):
        return default.text()
    return ",".join(map(str, default)) if isinstance(default, tuple) else str(default)


def add_config_options(parser: argparse.ArgumentParser) -> None:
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
            bare = {"nargs": "?", "const": True} if isinstance(default, bool) else {}  # a bare --curriculum means true
            group.add_argument(flag(name), dest=name, type=kind, default=None, **bare,
                               metavar=type(default).__name__.upper(), help=f"{docs.get(name, '')} [{shown(default)}]")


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
            lines.append(f"| `{flag(name)}` | {shown(fields[name].default)} | {text} |")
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
    from droneracing.ppo.config_file import config_from_dict, flat_fields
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


def given_fields(args: argparse.Namespace, new: bool = True) -> dict:
    """The config fields the --config file and the options set (the options over the file); for a new
    run, ``total_steps`` from --steps where neither sets it."""
    given = {**_file_config(args), **_overrides(args)}
    if new and getattr(args, "steps", None) and "total_steps" not in given:
        given["total_steps"] = args.steps
    return given


def resolve(args: argparse.Namespace, base: PPOConfig | None = None) -> PPOConfig:
    """The options given on top of the --config file, on top of ``base`` (a resumed run's config) or,
    for a new run, of :func:`~droneracing.ppo.recipe.track_config` (the defaults and the run's preset)."""
    overrides = given_fields(args, new=base is None)
    track = args.track or overrides.pop("track", None)
    if base is not None:
        overrides = {**constant_lr_unless_annealed({"lr": base.lr}, overrides), **overrides}
        return dataclasses.replace(base, **({"track": track} if track else {}), **overrides)
    return track_config(track or PPOConfig.track, **overrides)


def preset_applied(args: argparse.Namespace) -> dict:
    """The settings of the track (or of --random-tracks) a new run takes because neither the --config
    file nor an option gives them."""
    given = given_fields(args)
    return {k: v for k, v in _preset(args).items() if k not in given}


def _preset(args: argparse.Namespace) -> dict:
    """:func:`~droneracing.ppo.recipe.preset` of a new run: RANDOM_TRACKS_SETTINGS on random tracks, else
    the settings of the track (its own data), with those of :func:`randomized_gates_settings` on top of
    them on perturbed tracks."""
    given = given_fields(args)
    return preset(args.track or given.get("track", PPOConfig.track), given)


def field_namer(args: argparse.Namespace, base_file: Path | None) -> Callable[[str], str]:
    """Names a config field in messages: as the option given (--steps for the total_steps it sets), else
    as a field of the --config file, else of the resumed run's config.json, else as a setting of
    --random-tracks, --randomize-gates or the track."""
    given, in_file = _overrides(args), set(_file_config(args))
    resolved = given_fields(args, new=base_file is None)
    from_steps = "total_steps" in resolved and "total_steps" not in {*given, *in_file}  # set by --steps
    sampler = resolved.get("track_sampler", PPOConfig.track_sampler)
    settings = {} if base_file else _preset(args)
    randomized = set(RANDOM_TRACKS_SETTINGS) if sampler == "random" else set(
        randomized_gates_settings({})) if sampler == "perturbed" else set()
    shortcut = ("--random-tracks" if getattr(args, "random_tracks", False) else "--randomize-gates"
                if getattr(args, "randomize_gates", None) is not None else f"track_sampler '{sampler}'")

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


def snapshot_steps(text: str | None) -> tuple[int, ...]:
    """The step counts of option --snapshots ("310640640" or "100000000,200000000"), sorted."""
    if not text:
        return ()
    try:
        counts = tuple(sorted({int(part) for part in text.split(",")}))
    except ValueError:
        raise InputError(f"option --snapshots must be step counts separated by commas (e.g. 100000000,200000000), "
                         f"got {short(text)}") from None
    for n in counts:
        check(n, steps(1), option("snapshots"))
    return counts


def check_train_args(args: argparse.Namespace) -> PPOConfig:
    """The resolved config of ``train``, once every option, the resumed config and the track are valid;
    InputError (or TrackError) otherwise. Nothing is written before this passes."""
    from droneracing.ppo import checkpoint as ckpt
    from droneracing.ppo.train import track_and_quad
    for name, rule in (("minutes", positive()), ("steps", steps(1)), ("seed", SEED), ("randomize_gates", unit())):
        if getattr(args, name, None) is not None:
            check(getattr(args, name), rule, option(name))
    args.snapshot_steps = snapshot_steps(getattr(args, "snapshots", None))
    if getattr(args, "random_tracks", False) and getattr(args, "randomize_gates", None) is not None:
        raise InputError("options --random-tracks and --randomize-gates exclude each other")
    out = Path(args.out)
    base_file = out / ckpt.CONFIG if args.resume and (out / ckpt.CONFIG).exists() else None
    base = ckpt.load_config(out)[0] if base_file else None
    cfg = resolve(args, base)
    where = field_namer(args, base_file)
    check_config(cfg, where)
    track, quad = track_and_quad(cfg)  # the track: TrackError naming the file and field
    if cfg.init_policy and base is None:  # a resumed run's weights come from its checkpoint
        import jax

        from droneracing.ppo.train import make_train
        shapes = jax.eval_shape(make_train(cfg, track, quad).init, jax.random.PRNGKey(0))
        ckpt.check_init_policy(cfg.init_policy, shapes, where("init_policy"), cfg.tanh_mean)
    return cfg

"""A training request and how it resolves into a run's config: the track's preset, the config file,
the fields given and, on resume, the run's own config; :func:`train` carries it out.

The ``train`` command builds a :class:`TrainRequest` from its options and the tables build theirs
directly; both resolve and train the same way, and :func:`request_command` writes any request as the
``droneracing train`` command that makes it.
"""

from __future__ import annotations

import dataclasses
import shlex
from pathlib import Path
from typing import Any, Callable, Mapping

import jax

from droneracing.core.build import track_and_quad
from droneracing.core.files import read_config_file
from droneracing.core.validation import SEED, InputError, check, flag, option, positive, steps, unit
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config import PPOConfig, Schedule, check_config, shown
from droneracing.learning.config_file import config_from_dict, flat_fields
from droneracing.learning.loop import run_training
from droneracing.learning.recipe import (
    RANDOM_TRACKS_SETTINGS,
    constant_lr_unless_annealed,
    preset,
    randomized_gates_settings,
    track_config,
)
from droneracing.learning.train import make_train

_SKIP = {"track"}


@dataclasses.dataclass(frozen=True)
class TrainRequest:
    """What a training asks for (the options of ``droneracing train``): the run directory ``out``, the
    ``track`` (None: PPOConfig's, or the resumed run's own), the budget (``minutes`` of wall-clock time
    and/or ``steps``; a new run also takes ``steps`` as its total_steps unless a field sets it), the
    ``seed``, whether to ``resume`` the run's checkpoint, the step counts of ``snapshots`` to keep, a
    ``config`` file (YAML or JSON; a run's config.json too), the config ``fields`` given on top of it,
    and the shortcuts ``random_tracks`` (a universal policy: track_sampler random) and
    ``randomize_gates`` (a level: track_sampler perturbed)."""

    out: Path
    track: str | None = None
    fields: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    config: str | None = None
    minutes: float | None = None
    steps: int | None = None
    seed: int = 0
    resume: bool = False
    snapshots: tuple[int, ...] = ()
    quiet: bool = False
    random_tracks: bool = False
    randomize_gates: float | None = None


_FILES: dict[tuple[str, int], dict] = {}


def _file_config(req: TrainRequest) -> dict:
    """The fields of the request's config file (sections or flat), checked by name and value; {}
    without one. Read once per file version."""
    if not req.config:
        return {}
    path = Path(req.config)
    try:
        key = (str(path.resolve()), path.stat().st_mtime_ns)
    except FileNotFoundError:
        raise InputError(f"option --config: no such file: {path}") from None
    if key not in _FILES:
        data = ckpt.run_config_fields(read_config_file(path))  # a run's config.json works too
        cfg = config_from_dict(data, str(path))
        _FILES[key] = {k: getattr(cfg, k) for k in flat_fields(data, str(path))}
    return _FILES[key]


def _overrides(req: TrainRequest) -> dict:
    """The config fields given (the shortcuts random_tracks and randomize_gates included; InputError
    where a shortcut contradicts the field it stands for)."""
    names = {f.name for f in dataclasses.fields(PPOConfig)} - _SKIP
    unknown = sorted(set(req.fields) - names)
    if unknown:
        raise InputError(f"unknown config field(s) {', '.join(unknown)} (the fields are the config options of "
                         "`droneracing train --help`)")
    out = {k: v for k, v in req.fields.items() if v is not None}
    shortcuts = {"random_tracks": {"track_sampler": "random"} if req.random_tracks else {},
                 "randomize_gates": {} if req.randomize_gates is None else
                 {"track_sampler": "perturbed", "track_level": req.randomize_gates}}
    for name, fields in shortcuts.items():
        for field, value in fields.items():
            if field in out and out[field] != value:
                raise InputError(f"{option(name)} sets {field} {value}, but {option(field)} gives "
                                 f"{out[field]}: give one of them")
        out.update(fields)
    return out


def given_fields(req: TrainRequest, new: bool = True) -> dict:
    """The config fields the config file and the request set (the request's over the file's); for a
    new run, ``total_steps`` from ``steps`` where neither sets it."""
    given = {**_file_config(req), **_overrides(req)}
    if new and req.steps and "total_steps" not in given:
        given["total_steps"] = req.steps
    return given


def resolve(req: TrainRequest, base: PPOConfig | None = None) -> PPOConfig:
    """The fields given on top of the config file, on top of ``base`` (a resumed run's config) or, for
    a new run, of :func:`~droneracing.learning.recipe.track_config` (the defaults and the run's preset)."""
    overrides = given_fields(req, new=base is None)
    track = req.track or overrides.pop("track", None)
    if base is not None:
        overrides = {**constant_lr_unless_annealed({"lr": base.lr}, overrides), **overrides}
        return dataclasses.replace(base, **({"track": track} if track else {}), **overrides)
    return track_config(track or PPOConfig.track, **overrides)


def _preset(req: TrainRequest) -> dict:
    """:func:`~droneracing.learning.recipe.preset` of a new run: RANDOM_TRACKS_SETTINGS on random tracks,
    else the settings of the track (its own data), with those of :func:`randomized_gates_settings` on
    top of them on perturbed tracks."""
    given = given_fields(req)
    return preset(req.track or given.get("track", PPOConfig.track), given)


def preset_applied(req: TrainRequest) -> dict:
    """The settings of the track (or of random_tracks) a new run takes because neither the config file
    nor the request gives them."""
    given = given_fields(req)
    return {k: v for k, v in _preset(req).items() if k not in given}


def field_namer(req: TrainRequest, base_file: Path | None) -> Callable[[str], str]:
    """Names a config field in messages: as the option given (--steps for the total_steps it sets), else
    as a field of the config file, else of the resumed run's config.json, else as a setting of
    --random-tracks, --randomize-gates or the track."""
    given, in_file = _overrides(req), set(_file_config(req))
    resolved = given_fields(req, new=base_file is None)
    from_steps = "total_steps" in resolved and "total_steps" not in {*given, *in_file}  # set by --steps
    sampler = resolved.get("track_sampler", PPOConfig.track_sampler)
    settings = {} if base_file else _preset(req)
    randomized = set(RANDOM_TRACKS_SETTINGS) if sampler == "random" else set(
        randomized_gates_settings({})) if sampler == "perturbed" else set()
    shortcut = ("--random-tracks" if req.random_tracks else "--randomize-gates"
                if req.randomize_gates is not None else f"track_sampler '{sampler}'")

    def where(name: str) -> str:
        if name == "total_steps" and from_steps:
            return "option --steps"
        if name in given:
            return option(name)
        if name in in_file:
            return f"{req.config}: field '{name}'"
        if base_file:
            return f"{base_file}: field '{name}'"
        if name in settings:
            return f"the setting '{name}' of {shortcut}" if name in randomized else f"the track's setting '{name}'"
        return f"the default of {option(name)}"
    return where


def check_request(req: TrainRequest) -> PPOConfig:
    """The resolved config of a request, once its budget, the resumed config and the track are valid;
    InputError (or TrackError) otherwise. Nothing is written before this passes."""
    for name, rule in (("minutes", positive()), ("steps", steps(1)), ("seed", SEED), ("randomize_gates", unit())):
        if getattr(req, name) is not None:
            check(getattr(req, name), rule, option(name))
    for n in req.snapshots:
        check(n, steps(1), option("snapshots"))
    if req.random_tracks and req.randomize_gates is not None:
        raise InputError("options --random-tracks and --randomize-gates exclude each other")
    out = Path(req.out)
    base_file = out / ckpt.CONFIG if req.resume and (out / ckpt.CONFIG).exists() else None
    base = ckpt.load_config(out)[0] if base_file else None
    cfg = resolve(req, base)
    where = field_namer(req, base_file)
    check_config(cfg, where)
    track, quad = track_and_quad(cfg)  # the track: TrackError naming the file and field
    if cfg.init_policy and base is None:  # a resumed run's weights come from its checkpoint
        shapes = jax.eval_shape(make_train(cfg, track, quad).init, jax.random.PRNGKey(0))
        ckpt.check_init_policy(cfg.init_policy, shapes, where("init_policy"), cfg.tanh_mean)
    return cfg


def late_schedules(cfg: PPOConfig, applied: dict) -> list[str]:
    """The preset's schedules (``applied``) that change beyond the run's total_steps, as field=value."""
    return [f"{k}={shown(v)}" for k, v in applied.items()
            if isinstance(v, Schedule) and not v.constant and v.end_steps > cfg.total_steps]


def request_command(req: TrainRequest) -> str:
    """The ``droneracing train`` command line of a request."""
    words = ["droneracing", "train", "--out", str(req.out)]
    words += ["--track", req.track] if req.track else []
    words += ["--minutes", f"{req.minutes:g}"] if req.minutes is not None else []
    words += ["--steps", str(req.steps)] if req.steps is not None else []
    words += ["--seed", str(req.seed)]
    words += ["--resume"] if req.resume else []
    words += ["--snapshots", ",".join(map(str, req.snapshots))] if req.snapshots else []
    words += ["--config", req.config] if req.config else []
    words += ["--random-tracks"] if req.random_tracks else []
    words += ["--randomize-gates", f"{req.randomize_gates:g}"] if req.randomize_gates is not None else []
    for name, value in req.fields.items():
        if value is not None:
            text = shown(value)
            words += [f"{flag(name)}={text}"] if text.startswith("-") else [flag(name), text]
    return shlex.join(words)


def train(req: TrainRequest, command: str | None = None, cfg: PPOConfig | None = None,
          **training) -> tuple[PPOConfig, dict]:
    """Check, resolve and carry out a request (:func:`~droneracing.learning.loop.run_training`; ``training``:
    its other arguments, e.g. a user's reward terms); ``command``: the command line recorded in the
    run's config.json (default :func:`request_command`); ``cfg``: the request's config where the caller
    has checked it already (:func:`check_request`). Returns the config and the best evaluation."""
    cfg = cfg or check_request(req)
    meta = run_training(cfg, req.out, seed=req.seed, minutes=req.minutes, steps=req.steps, resume=req.resume,
                        quiet=req.quiet, snapshots=req.snapshots, command=command or request_command(req), **training)
    return cfg, meta

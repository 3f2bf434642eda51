"""The options of ``droneracing train``: one per PPOConfig field (type, default and help from the field
itself), and the :class:`~droneracing.learning.request.TrainRequest` a parsed command stands for."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from droneracing.core.validation import InputError, check, field_help, flag, short, steps
from droneracing.learning.config import SECTIONS, PPOConfig, Schedule, shown
from droneracing.learning.request import TrainRequest

_SKIP = {"track"}
_NAMES = {int: "integers", float: "numbers"}


def _parse_bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _numbers(kind: type, example: str):
    def parse(text: str) -> tuple:
        try:
            return tuple(kind(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {_NAMES[kind]} separated by commas ({example}), "
                                             f"got {text!r}") from None
    return parse


def _schedule(text: str) -> Schedule:
    try:
        return Schedule.parse(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_config_options(parser: argparse.ArgumentParser) -> None:
    """One --option per PPOConfig field, grouped by section: its type from the field's default, its
    help from the field's metadata."""
    fields = {f.name: f for f in dataclasses.fields(PPOConfig)}
    for section, names in SECTIONS.items():
        group = parser.add_argument_group(f"config section '{section}' (defaults in brackets)")
        for name in names:
            if name in _SKIP:
                continue
            default = fields[name].default
            tuple_kind = (_numbers(float, "1,1,0.5,0.3") if isinstance(default, tuple) and isinstance(default[0], float)
                          else _numbers(int, "64,64"))
            kind = {bool: _parse_bool, tuple: tuple_kind, Schedule: _schedule}.get(type(default), type(default))
            bare = {"nargs": "?", "const": True} if isinstance(default, bool) else {}  # a bare --curriculum means true
            help_text = field_help(PPOConfig, name).replace("%", "%%")
            group.add_argument(flag(name), dest=name, type=kind, default=None, **bare,
                               metavar=type(default).__name__.upper(), help=f"{help_text} [{shown(default)}]")


def settings_markdown() -> str:
    """The table of every config field by section (docs/training.md), from the fields' help."""
    fields = {f.name: f for f in dataclasses.fields(PPOConfig)}
    lines = []
    for section, names in SECTIONS.items():
        lines += [f"**Section `{section}`**", "", "| option | default | what it does |", "|---|---|---|"]
        for name in names:
            text = field_help(PPOConfig, name).replace("|", "\\|")
            lines.append(f"| `{flag(name)}` | {shown(fields[name].default)} | {text} |")
        lines.append("")
    return "\n".join(lines)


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
        check(n, steps(1), "option --snapshots")
    return counts


def request_of(args: argparse.Namespace) -> TrainRequest:
    """The training request of a parsed ``train`` command (config fields: the options given)."""
    fields = {f.name: getattr(args, f.name) for f in dataclasses.fields(PPOConfig)
              if f.name not in _SKIP and getattr(args, f.name, None) is not None}
    return TrainRequest(out=Path(args.out), track=getattr(args, "track", None), fields=fields,
                        config=getattr(args, "config", None), minutes=getattr(args, "minutes", None),
                        steps=getattr(args, "steps", None), seed=getattr(args, "seed", 0),
                        resume=bool(getattr(args, "resume", False)),
                        snapshots=snapshot_steps(getattr(args, "snapshots", None)),
                        quiet=bool(getattr(args, "quiet", False)),
                        random_tracks=bool(getattr(args, "random_tracks", False)),
                        randomize_gates=getattr(args, "randomize_gates", None))

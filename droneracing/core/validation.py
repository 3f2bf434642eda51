"""Checks of user input (config values, options, budgets) that name the source, field, value and what is allowed.

Every value a user can type or edit goes through :func:`check` before anything is created on disk;
a failure is an :class:`InputError`, which the ``droneracing`` command prints as one line with exit
status 2.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Callable

import numpy as np


class InputError(ValueError):
    """Bad user input; the message names the file or option, the field, the value and what is allowed."""


@dataclasses.dataclass(frozen=True)
class Rule:
    """What a value may be: its kind, an interval and/or a set of choices."""

    kind: type  # int, float, bool, str, tuple (a tuple of ints >= 1) or list (numbers, each within lo/hi)
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False  # lo itself is not allowed
    hi_open: bool = False
    choices: tuple = ()

    def allowed(self) -> str:
        """What is allowed, in words: 'an integer >= 1', 'a number in (0, 1)', ..."""
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        noun = {int: "an integer", float: "a number", bool: "true or false", str: "a string",
                tuple: "a list of integers >= 1", list: "a list of numbers, each"}[self.kind]
        lo, hi = (None if v is None else f"{v:d}" if isinstance(v, int) else f"{v:g}" for v in (self.lo, self.hi))
        if lo is not None and hi is not None:
            return f"{noun} in {'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"
        if lo is not None:
            return f"{noun} {'>' if self.lo_open else '>='} {lo}"
        if hi is not None:
            return f"{noun} {'<' if self.hi_open else '<='} {hi}"
        return noun

    def accepts(self, value: Any) -> bool:
        """Whether ``value`` (as parsed from JSON, YAML or an option) satisfies the rule."""
        if self.choices:
            return isinstance(value, type(self.choices[0])) and value in self.choices
        if self.kind is bool or self.kind is str:
            return isinstance(value, self.kind)
        if self.kind is tuple:
            return (isinstance(value, (list, tuple)) and len(value) > 0
                    and all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value))
        if self.kind is list:
            return (isinstance(value, (list, tuple)) and len(value) > 0
                    and all(Rule(float, self.lo, self.hi, self.lo_open, self.hi_open).accepts(v) for v in value))
        kinds = numbers.Integral if self.kind is int else numbers.Real  # numpy scalars too
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, kinds) or not math.isfinite(value):
            return False
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        return not (self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)))


MAX_STEPS = 2**31 - 1
"""Largest environment-step count: the trainer counts steps in int32."""


def positive(kind: type = float) -> Rule:
    return Rule(kind, lo=0, lo_open=True)


def at_least(lo: float, kind: type = int) -> Rule:
    return Rule(kind, lo=lo)


def steps(lo: int = 0) -> Rule:
    """A number of environment steps (int32, as the trainer counts them)."""
    return Rule(int, lo=lo, hi=MAX_STEPS)


def unit(lo_open: bool = False, hi_open: bool = False) -> Rule:
    """A number in [0, 1] (ends excluded as asked)."""
    return Rule(float, lo=0, hi=1, lo_open=lo_open, hi_open=hi_open)


SEED = Rule(int, lo=0, hi=2**32 - 1)
"""A seed: JAX PRNG keys take 32-bit unsigned integers."""


def check(value: Any, rule: Rule, where: str) -> Any:
    """``value`` if ``rule`` accepts it, else an InputError '<where> must be <allowed>, got <value>'."""
    if not rule.accepts(value):
        raise InputError(f"{where} must be {rule.allowed()}, got {short(value)}")
    return value


def check_fields(values: dict[str, Any], rules: dict[str, Rule], where: Callable[[str], str]) -> None:
    """Check every entry of ``values`` that has a rule; ``where(name)`` names the field in messages."""
    for name, value in values.items():
        if name in rules:
            check(value, rules[name], where(name))


def short(value: Any, limit: int = 60) -> str:
    """repr of a value on one line, cut to ``limit`` characters."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def one_line(err: BaseException) -> str:
    """An error's message on one line."""
    return " ".join(str(err).split()) or type(err).__name__


def flag(name: str) -> str:
    """The command-line flag of a config field: num_envs -> --num-envs."""
    return f"--{name.replace('_', '-')}"


def option(name: str) -> str:
    """The command-line option of a config field, as messages name it: num_envs -> option --num-envs."""
    return f"option {flag(name)}"


def documented(default: Any = dataclasses.MISSING, help: str = "") -> Any:
    """A dataclass field with its help text in the field's metadata (read by :func:`field_help`, so
    that options and documentation come from the class itself, not from its source)."""
    return dataclasses.field(default=default, metadata={"help": " ".join(help.split())})


def field_help(cls: Any, name: str) -> str:
    """The help text of a dataclass field given by :func:`documented` ("" without one)."""
    return next((f.metadata.get("help", "") for f in dataclasses.fields(cls) if f.name == name), "")

"""Settings that change during training: a value that moves linearly between two step counts."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp

from droneracing.core.validation import InputError, Rule, check, short, steps


@dataclasses.dataclass(frozen=True)
class Schedule:
    """A setting that may change during training: ``start`` until ``start_steps`` environment steps,
    then linearly to ``end`` at ``end_steps`` (a switch where the two are equal), ``end`` after.
    ``end`` None: ``start`` throughout.

    Written as a number (constant) or ``START,END,START_STEPS,END_STEPS`` on the command line, and
    as a number or ``{start, end, start_steps, end_steps}`` in a config file."""

    start: float
    end: float | None = None
    start_steps: int = 0
    end_steps: int = 0

    @property
    def constant(self) -> bool:
        return self.end is None

    @property
    def lowest(self) -> float:
        """The least value it takes."""
        return self.start if self.end is None else min(self.start, self.end)

    @property
    def highest(self) -> float:
        """The greatest value it takes."""
        return self.start if self.end is None else max(self.start, self.end)

    def text(self) -> str:
        """As an option writes it: ``0.98`` or ``0.98,0.99,20000000,60000000``."""
        return str(self.start) if self.end is None else ",".join(
            str(v) for v in (self.start, self.end, self.start_steps, self.end_steps))

    def at(self, steps):
        """The value after ``steps`` environment steps (a float32 JAX scalar; ``steps`` may be traced)."""
        if self.end is None:
            return jnp.float32(self.start)
        s = jnp.asarray(steps).astype(jnp.float32)
        if self.end_steps == self.start_steps:
            return jnp.where(s >= self.end_steps, self.end, self.start).astype(jnp.float32)
        ramp = jnp.clip((s - self.start_steps) / (self.end_steps - self.start_steps), 0.0, 1.0)
        return (self.start + (self.end - self.start) * ramp).astype(jnp.float32)

    def to_data(self) -> float | dict:
        """The value as a config file holds it: a number, or the four fields."""
        return self.start if self.end is None else dataclasses.asdict(self)

    @staticmethod
    def parse(text: str) -> Schedule:
        """From an option: ``0.98`` or ``0.98,0.99,20000000,60000000``."""
        parts = text.split(",")
        try:
            if len(parts) == 1:
                return Schedule(float(parts[0]))
            if len(parts) == 4:
                return Schedule(float(parts[0]), float(parts[1]), int(float(parts[2])), int(float(parts[3])))
        except ValueError:
            pass
        raise ValueError(f"expected a number or START,END,START_STEPS,END_STEPS (0.98,0.99,20000000,60000000), "
                         f"got {text!r}")


def as_schedule(value: Any) -> Any:
    """A schedule's mapping or four-item list as a Schedule (numbers become one in PPOConfig); the
    values are checked by check_config, which names their source."""
    if isinstance(value, dict) and "start" in value and set(value) <= {"start", "end", "start_steps", "end_steps"}:
        return Schedule(**value)
    if isinstance(value, (list, tuple)) and len(value) == 4:
        return Schedule(*value)
    return value


def schedule_from_data(value: Any, rule: Rule, where: str) -> Schedule:
    """A Schedule from a config file's number, mapping or four-item list, each value checked by
    ``rule`` (the steps as step counts, end_steps >= start_steps)."""
    if isinstance(value, Schedule):
        data = dataclasses.asdict(value)
    elif isinstance(value, dict):
        data = value
    elif isinstance(value, (list, tuple)) and len(value) == 4:
        data = dict(zip(("start", "end", "start_steps", "end_steps"), value))
    else:
        data = {"start": value}
    unknown = sorted(str(k) for k in data if k not in ("start", "end", "start_steps", "end_steps"))
    if unknown or "start" not in data:
        raise InputError(f"{where} must be a number or a schedule {{start, end, start_steps, end_steps}}, "
                         f"got {short(value)}")
    check(data["start"], rule, where)
    if data.get("end") is not None:
        check(data["end"], rule, f"{where} (end)")
    for name in ("start_steps", "end_steps"):
        check(data.get(name, 0), steps(), f"{where} ({name})")
    if data.get("end_steps", 0) < data.get("start_steps", 0):
        raise InputError(f"{where}: end_steps ({data.get('end_steps', 0)}) must be >= start_steps "
                         f"({data['start_steps']})")
    end = data.get("end")
    return Schedule(float(data["start"]), None if end is None else float(end), int(data.get("start_steps", 0)),
                    int(data.get("end_steps", 0)))

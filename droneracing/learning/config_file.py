"""PPOConfig as files hold it: the sectioned mapping of config.json and ``--config`` files, and the
fields of older, flat or pre-schedule files read as what they meant."""

from __future__ import annotations

import dataclasses
from typing import Any

from droneracing.core.validation import InputError, short
from droneracing.learning.config import SECTIONS, PPOConfig, check_config, check_values
from droneracing.learning.schedule import Schedule


def config_to_dict(cfg: PPOConfig) -> dict[str, dict[str, Any]]:
    """The config as a file holds it: one mapping per section (:data:`SECTIONS`), tuples as lists,
    constant schedules as numbers."""
    def plain(v):
        return v.to_data() if isinstance(v, Schedule) else list(v) if isinstance(v, tuple) else v
    return {section: {name: plain(getattr(cfg, name)) for name in names} for section, names in SECTIONS.items()}


_LEGACY = {"gamma": ("gamma_final", "gamma_start_steps", "gamma_end_steps", lambda final: final > 0),
           "crash_penalty": ("crash_penalty_final", "crash_penalty_start_steps", "crash_penalty_end_steps",
                             lambda final: final >= 0)}


def _from_legacy(data: dict) -> dict:
    """Fields of configs written before the schedules (gamma_final, crash_penalty_final, body_rate_steps,
    gate_scale_start, ...) as the schedules they meant."""
    data = dict(data)
    for name, (final, start, end, on) in _LEGACY.items():
        if final in data or start in data or end in data:
            f, a, b = data.pop(final, -1.0), data.pop(start, 0), data.pop(end, 0)
            if isinstance(f, (int, float)) and on(f) and isinstance(data.get(name), (int, float)):
                data[name] = {"start": data[name], "end": f, "start_steps": a, "end_steps": b}
    if "body_rate_steps" in data:
        n = data.pop("body_rate_steps")
        if isinstance(data.get("body_rate", 0.001), (int, float)):
            data["body_rate"] = {"start": data.get("body_rate", 0.001), "end": 0.0, "start_steps": n, "end_steps": n}
    if "gate_scale_start" in data or "gate_scale_steps" in data:
        g, n = data.pop("gate_scale_start", 1.0), data.pop("gate_scale_steps", 40_000_000)
        data["gate_scale"] = g if g == 1.0 else {"start": g, "end": 1.0, "start_steps": 0, "end_steps": n}
    return data


def flat_fields(data: Any, source: str = "config") -> dict[str, Any]:
    """The fields of a config file's mapping: sections (:data:`SECTIONS`) or, as older files, one flat
    mapping; unknown sections or fields are InputErrors naming ``source``."""
    if not isinstance(data, dict):
        raise InputError(f"{source} must be a mapping of config sections ({', '.join(SECTIONS)}), got {short(data)}")
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if key in SECTIONS and (isinstance(value, dict) or key not in SECTIONS[key]):  # 'curriculum' is both
            if not isinstance(value, dict):
                raise InputError(f"{source}: section '{key}' must be a mapping of its fields, got {short(value)}")
            stray = sorted(str(k) for k in value if k not in SECTIONS[key])
            if stray:
                home = {n: s for s, names in SECTIONS.items() for n in names}
                hint = "; ".join(f"'{k}' is in section '{home[k]}'" for k in stray if k in home)
                raise InputError(f"{source}: section '{key}' has no field(s) {short(', '.join(stray))}"
                                 + (f" ({hint})" if hint else ""))
            flat.update(value)
        else:
            flat[key] = value
    flat = _from_legacy(flat)
    names = [f.name for f in dataclasses.fields(PPOConfig)]
    unknown = sorted(str(k) for k in flat if k not in names)
    if unknown:
        raise InputError(f"{source}: unknown config field(s) {short(', '.join(unknown))} (the sections are "
                         f"{', '.join(SECTIONS)}; the fields are the config options of `droneracing train --help`)")
    return flat


def config_from_dict(data: Any, source: str = "config") -> PPOConfig:
    """PPOConfig from a JSON- or YAML-loaded mapping (:func:`flat_fields`: sections or flat; lists become
    tuples, schedules Schedule objects), checked by :func:`check_config`; unknown fields, wrong types
    and values out of range are InputErrors naming ``source`` and the field."""
    def where(name):
        return f"{source}: field '{name}'"
    values = check_values(flat_fields(data, source), where)
    cfg = PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})
    return check_config(cfg, where)


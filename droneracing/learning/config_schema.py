"""The config file as a typed model (pydantic), built from PPOConfig's fields: one mapping per section
(:data:`~droneracing.learning.config.SECTIONS`), each field with its help, its default and the range
of :data:`~droneracing.learning.config.RULES`; a schedule field takes a number or the four fields of
a :class:`~droneracing.learning.schedule.Schedule`. Its JSON Schema is published in docs/schema/."""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from droneracing.core.schema import rule_type, section_model
from droneracing.core.validation import MAX_STEPS, field_help
from droneracing.learning.config import RULES, SCHEDULE_FIELDS, SECTIONS, PPOConfig
from droneracing.learning.schedule import Schedule


def _schedule_model(name: str, value_type: Any) -> type[BaseModel]:
    steps = (int, Field(0, ge=0, le=MAX_STEPS))
    return create_model(f"{name}_schedule", __config__=ConfigDict(extra="forbid", strict=True),
                        start=(value_type, ...), end=(Optional[value_type], None), start_steps=steps, end_steps=steps)


def _field(name: str, default: Any) -> tuple[Any, Any]:
    text = field_help(PPOConfig, name)
    plain = default.to_data() if isinstance(default, Schedule) else list(default) if isinstance(default, tuple) \
        else default
    kind, info = rule_type(RULES[name], text, plain)
    if name in SCHEDULE_FIELDS:
        return Union[kind, _schedule_model(name, kind)], info
    return kind, info


def config_file_model() -> type[BaseModel]:
    """The model of a config file (and of config.json's ``config``): its sections, each optional."""
    defaults = {f.name: f.default for f in dataclasses.fields(PPOConfig)}
    sections = {section: section_model(f"{section}_section", {n: _field(n, defaults[n]) for n in names})
                for section, names in SECTIONS.items()}
    return create_model("droneracing_config_file", __config__=ConfigDict(extra="forbid", strict=True,
                                                                         title="droneracing config file"),
                        **{s: (Optional[m], None) for s, m in sections.items()})

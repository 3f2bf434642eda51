"""The file formats as typed models (pydantic) and their JSON Schemas: the track file here, the config
file in :mod:`droneracing.learning.config_schema`.

The models state what a file may hold, field by field, with the same ranges the loaders enforce
(:class:`~droneracing.core.validation.Rule` becomes a pydantic constraint); ``json_schema`` publishes
them (docs/schema/). The loaders keep their own messages: one line naming the file, the field, the
value and what is allowed.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, ConfigDict, Field, create_model

from droneracing.core.track import DEFAULT_GATE_SIZE, MAX_GATE_SIZE
from droneracing.core.validation import Rule

Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Quaternion = Annotated[list[float], Field(min_length=4, max_length=4, description="[w, x, y, z], non-zero")]


def rule_type(rule: Rule, help_text: str = "", default: Any = ...) -> tuple[Any, Any]:
    """A (type, FieldInfo) pair for pydantic of a value under ``rule``."""
    bounds: dict[str, float] = {}
    if rule.lo is not None:
        bounds["gt" if rule.lo_open else "ge"] = rule.lo
    if rule.hi is not None:
        bounds["lt" if rule.hi_open else "le"] = rule.hi
    if rule.choices:
        kind: Any = Literal[tuple(rule.choices)]
        bounds = {}
    elif rule.kind is tuple:
        kind = list[Annotated[int, Field(ge=1)]]
        bounds = {"min_length": 1}
    elif rule.kind is list:
        kind = list[Annotated[float, Field(**bounds)]]
        bounds = {"min_length": 1}
    else:
        kind = {int: int, float: float, bool: bool, str: str}[rule.kind]
    if rule.kind is float and not rule.choices:
        kind = Union[int, float] if not bounds else Annotated[float, Field(**bounds)]
        bounds = {}
    return kind, Field(default, description=help_text or None, **bounds)


class Gate(BaseModel):
    """One gate: its centre and orientation (one of yaw_deg, quaternion, rotation_matrix)."""

    model_config = ConfigDict(extra="allow", strict=True)
    name: Optional[str] = Field(None, description="Shown in messages about the gate.")
    position: Vector3 = Field(description="Centre of the opening, m (x, y, z; z up).")
    yaw_deg: Optional[float] = Field(None, description="Heading of the traversal direction, degrees; the gate "
                                                        "stands upright.")
    quaternion: Optional[Quaternion] = Field(None, description="Orientation of the gate frame (x: traversal).")
    rotation_matrix: Optional[Annotated[list[Vector3], Field(min_length=3, max_length=3)]] = Field(
        None, description="The gate frame's axes as columns of three rows; orthonormal, determinant 1 (exact, as "
                          "runs write their track).")
    size: Optional[Annotated[float, Field(gt=0, le=MAX_GATE_SIZE)]] = Field(
        None, description="Side of the square opening, m (default: the file's gate_size).")


class Start(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)
    position: Optional[Vector3] = Field(None, description="Start position at rest, m (default: behind gate 1).")
    yaw_deg: Optional[float] = Field(None, description="Start heading, degrees (default: towards gate 1).")


class TrackFile(BaseModel):
    """A track file of this package's format (YAML or JSON). Other top-level fields are kept as the
    track's metadata. Flightmare's format (``start_pos`` and ``Gate1``... entries) loads too."""

    model_config = ConfigDict(extra="allow", strict=True, title="droneracing track file")
    name: Optional[str] = Field(None, description="The name results key the track by (default: the file's stem).")
    title: Optional[str] = Field(None, description="Shown in plots and tables.")
    thrust_to_weight: Optional[Annotated[float, Field(gt=1)]] = Field(
        None, description="The quadrotor's thrust-to-weight ratio on this track (default 3.3).")
    gate_size: Annotated[float, Field(gt=0, le=MAX_GATE_SIZE)] = Field(
        DEFAULT_GATE_SIZE, description="Side of every gate's square opening, m, unless a gate gives its own.")
    frame_width: Optional[Annotated[float, Field(gt=0)]] = Field(
        None, description="Width of the gates' frame bars, m (default 0.3): the body must clear them.")
    frame_depth: Optional[Annotated[float, Field(gt=0)]] = Field(
        None, description="Depth of the frame along the traversal direction, m (default 0.1).")
    closed: bool = Field(True, description="A circuit (laps) or an open course from the start to the last gate.")
    start: Optional[Start] = None
    gates: Annotated[list[Gate], Field(min_length=2)] = Field(description="In racing order.")


def section_model(name: str, fields: dict[str, tuple[Any, Any]]) -> type[BaseModel]:
    """A model of one mapping of fields, no others allowed."""
    return create_model(name, __config__=ConfigDict(extra="forbid", strict=True), **fields)


def json_schema(model: type[BaseModel]) -> dict:
    """The JSON Schema of a model (draft 2020-12, as pydantic writes it)."""
    return model.model_json_schema()

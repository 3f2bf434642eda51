"""The JSON Schemas of the config and track files (docs/schema/): published as the code makes them, and
in agreement with the loaders on what a file may hold."""

import importlib.util
import json
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from droneracing.core.schema import TrackFile
from droneracing.core.track import TRACK_DIR, TrackError, parse_track
from droneracing.core.validation import InputError
from droneracing.learning.config import RULES, SECTIONS
from droneracing.learning.config_file import config_from_dict, config_to_dict
from droneracing.learning.config_schema import config_file_model
from droneracing.learning.recipe import track_config

ROOT = Path(__file__).resolve().parents[1]
MODEL = config_file_model()


def test_the_published_schemas_are_the_codes():
    spec = importlib.util.spec_from_file_location("settings_doc", ROOT / "scripts" / "settings_doc.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    for name, text in script.schemas().items():
        assert (ROOT / "docs" / "schema" / name).read_text() == text, "run python scripts/settings_doc.py"
    schema = json.loads(script.schemas()["config.schema.json"])
    assert sorted(schema["properties"]) == sorted(SECTIONS)


def test_every_built_in_track_and_recipe_config_is_valid_under_the_schemas():
    for path in sorted(TRACK_DIR.glob("*.yaml")):
        TrackFile.model_validate(yaml.safe_load(path.read_text()))
    for cfg in [track_config(t) for t in ("split_s", "alphapilot", "airsim")] + [
            track_config("split_s", track_sampler="random"), track_config("alphapilot", track_sampler="perturbed")]:
        MODEL.model_validate(json.loads(json.dumps(config_to_dict(cfg))))


TRACK = {"gates": [{"position": [0, 0, 2], "yaw_deg": 0}, {"position": [5, 0, 2], "yaw_deg": 10}]}


@pytest.mark.parametrize("bad", [
    {"gates": TRACK["gates"][:1]},  # one gate
    {**TRACK, "thrust_to_weight": 1.0},  # cannot hover
    {**TRACK, "gate_size": 0},
    {**TRACK, "closed": "no"},
    {**TRACK, "frame_width": -0.1},
    {"gates": [{"position": [0, 0], "yaw_deg": 0}, TRACK["gates"][1]]},
], ids=["one_gate", "twr", "gate_size", "closed", "frame_width", "position"])
def test_the_track_schema_and_loader_refuse_the_same_files(bad):
    with pytest.raises(ValidationError):
        TrackFile.model_validate(bad)
    with pytest.raises(TrackError):
        parse_track(bad, "t.yaml")
    TrackFile.model_validate(TRACK)
    parse_track(TRACK, "t.yaml")


def _boundary_cases():
    """Per ranged field, its bound and a value just past it: what the rule allows there."""
    for section, names in SECTIONS.items():
        for name in names:
            rule = RULES[name]
            if rule.kind not in (int, float) or rule.choices:
                continue
            for bound, is_open, step in ((rule.lo, rule.lo_open, -1), (rule.hi, rule.hi_open, 1)):
                if bound is None:
                    continue
                past = bound + step * (1 if rule.kind is int else 1e-3)
                yield section, name, rule.kind(bound), not is_open
                yield section, name, rule.kind(past), False


@pytest.mark.parametrize("section,name,value,allowed", list(_boundary_cases()))
def test_the_config_schema_and_loader_agree_at_every_bound(section, name, value, allowed):
    try:
        MODEL.model_validate({section: {name: value}})
        schema = True
    except ValidationError:
        schema = False
    try:
        config_from_dict({section: {name: value}}, "c.yaml")
        loader = True
    except InputError as err:
        loader = RULES[name].allowed() not in str(err)  # refused by another check (a combination), not its range
    assert schema == loader == allowed


@pytest.mark.parametrize("bad", [{"ppo": {"num_envs": 0}}, {"ppo": {"hidden": [0]}}, {"env": {"init": "x"}},
                                 {"env": {"unknown": 1}}, {"reward": {"gate_scale": {"start": 0.5, "by": 1}}},
                                 {"envs": {}}], ids=["num_envs", "hidden", "init", "unknown", "schedule", "section"])
def test_the_config_schema_and_loader_refuse_the_same_files(bad):
    with pytest.raises(ValidationError):
        MODEL.model_validate(bad)
    with pytest.raises(InputError):
        config_from_dict(bad, "c.yaml")

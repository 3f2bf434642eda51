"""Malformed track files and configs: one clear line naming the source and field, never a traceback."""

import copy
import math

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from droneracing.core.track import TRACK_DIR, TrackError, parse_track
from droneracing.core.validation import InputError
from droneracing.learning.config import PPOConfig
from droneracing.learning.config_file import config_from_dict, config_to_dict

SPLIT_S = yaml.safe_load((TRACK_DIR / "split_s.yaml").read_text())
FLIGHTMARE = {"start_pos": [0.0, 0.0, 1.0], "gates": {
    f"Gate{i}": {"position": [5.0 * i, (-1.0) ** i, 2.0], "rotation": [0.7071, 0.0, 0.0, 0.7071], "scale": [1, 1, 1]}
    for i in (1, 2, 3)}}
SECTIONED = config_to_dict(PPOConfig())  # as config.json holds it
CONFIG = {k: v for section in SECTIONED.values() for k, v in section.items()}  # the flat form older files have

# Values as YAML and JSON documents hold them.
scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**30, 10**30), st.floats(allow_nan=True),
                    st.text(max_size=12), st.sampled_from(["no", "yes", "1e400", "-inf", "nan", ""]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=5),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def _paths(doc, prefix=()):
    """Every (path, value) in a nested document of dicts and lists."""
    yield prefix, doc
    items = doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else ()
    for k, v in items:
        yield from _paths(v, prefix + (k,))


@st.composite
def mutated(draw, base):
    """``base`` with one to three of its entries (at any depth) replaced by arbitrary values, or deleted."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p, _ in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        if draw(st.booleans()) or isinstance(parent, list):
            parent[path[-1]] = draw(values)
        else:
            del parent[path[-1]]
    return doc


def _one_clear_line(err: Exception, source: str) -> None:
    text = str(err)
    assert "\n" not in text and source in text and len(text) < 400, text


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.one_of(mutated(SPLIT_S), mutated(FLIGHTMARE), values, st.dictionaries(st.sampled_from(
    ["gates", "start", "closed", "gate_size", "thrust_to_weight", "start_pos"]), values, max_size=4)))
def test_track_loader_accepts_or_names_the_problem(doc):
    try:
        track, meta = parse_track(doc, "bad.yaml")
    except TrackError as err:
        _one_clear_line(err, "bad.yaml")
        return
    assert track.num_gates >= 2 and math.isfinite(float(track.pos.sum()))
    assert "thrust_to_weight" not in meta or meta["thrust_to_weight"] > 1


@settings(max_examples=400, deadline=None)
@given(doc=st.one_of(mutated(CONFIG), values, st.dictionaries(st.sampled_from(sorted(CONFIG)), values, max_size=4),
                     st.fixed_dictionaries({"reward": mutated(SECTIONED["reward"])}),
                     st.fixed_dictionaries({"ppo": mutated(SECTIONED["ppo"]), "env": mutated(SECTIONED["env"])})))
def test_config_loader_accepts_or_names_the_problem(doc):
    try:
        cfg = config_from_dict(doc, "config.json")
    except InputError as err:
        _one_clear_line(err, "config.json")
        return
    assert cfg.num_envs >= 1 and cfg.num_minibatches <= cfg.batch_size and 0 < cfg.gamma.start < 1
    assert cfg.crash_penalty.end is None or cfg.crash_penalty.end >= 0


@pytest.mark.parametrize("change, needle", [
    ({"closed": "no"}, "field 'closed' must be true or false, got 'no'"),
    ({"gates": 5}, "field 'gates' must be a list"),
    ({"start": 5}, "field 'start' must be a mapping"),
    ({"thrust_to_weight": "abc"}, "field 'thrust_to_weight' must be a number, got 'abc'"),
    ({"thrust_to_weight": -2}, "field 'thrust_to_weight' must be a number > 1"),
])
def test_reported_track_defects(change, needle):
    with pytest.raises(TrackError, match=needle.replace("(", r"\(")):
        parse_track({**SPLIT_S, **change}, "t.yaml")


def test_zero_quaternion_is_named_without_a_warning(recwarn):
    doc = copy.deepcopy(SPLIT_S)
    doc["gates"][2] = {"position": [0, 0, 2], "quaternion": [0, 0, 0, 0]}
    with pytest.raises(TrackError, match="gate 3: field 'quaternion' must be a non-zero quaternion"):
        parse_track(doc, "t.yaml")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]

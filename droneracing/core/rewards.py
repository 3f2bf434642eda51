"""Reward terms of the paper (section III-B); each term is unweighted, weights live in params.

A user's own term is one function and one weight: ``fn(params, state, new_state, action) -> ()``
(pure, for one drone, in :class:`droneracing.core.env.EnvConfig.extra_terms`) and its weight in
``RewardParams.extra`` under the same name; it enters the reward as weight * fn(...).
"""

from __future__ import annotations

from typing import Callable

import jax.numpy as jnp
from flax import struct
from jax import Array

BUILTIN_TERMS = ("progress", "approach", "safety", "body_rate", "crash", "crash_penalty", "crash_speed", "gate_bonus")
"""Names of the built-in weighted terms (logged as reward/<name>); extra terms may not reuse them."""


@struct.dataclass
class RewardParams:
    """Weights of the reward terms and the safety-reward threshold; arrays, so they can change
    during training (the body-rate penalty is used only in an initial stage) without recompiling."""

    progress: Array  # () weight of the path-progress reward (the paper's projection onto the segment)
    approach: Array  # () weight of the gate-approach reward (decrease of the distance to the gate centre)
    safety: Array  # () a, weight of the safety reward
    body_rate: Array  # () b, weight of the body-rate penalty |omega|^2
    crash: Array  # () weight of the terminal crash reward
    crash_penalty: Array  # () constant paid on every crash (not in the paper)
    crash_speed: Array  # () s, times the speed at a crash: paid on every crash (not in the paper)
    gate_bonus: Array  # () constant earned on every gate passed (not in the paper)
    d_max: Array  # () m, distance to the gate plane below which the safety reward acts
    funnel: Array  # () k, factor on the squared off-axis distance in the approach reward (1: Euclidean)
    extra: dict[str, Array] = struct.field(default_factory=dict)  # name -> () weight of a user's term


def reward_params(progress=1.0, safety=0.0, body_rate=0.0, crash=1.0, d_max=2.5, approach=0.0, crash_penalty=0.0,
                  gate_bonus=0.0, crash_speed=0.0, funnel=1.0, extra: dict[str, float] | None = None) -> RewardParams:
    """RewardParams from plain numbers (the defaults are the paper's reward without its optional terms);
    ``extra``: the weights of user terms by name."""
    def f(v):
        return jnp.asarray(v, jnp.float32)
    return RewardParams(progress=f(progress), approach=f(approach), safety=f(safety), body_rate=f(body_rate),
                        crash=f(crash), crash_penalty=f(crash_penalty), crash_speed=f(crash_speed),
                        gate_bonus=f(gate_bonus), d_max=f(d_max), funnel=f(funnel),
                        extra={k: f(v) for k, v in (extra or {}).items()})


ExtraTerm = Callable[..., Array]
"""fn(params: EnvParams, state: EnvState, new_state: EnvState, action: (4,) Array) -> () Array."""


def check_extra_names(names: tuple[str, ...]) -> None:
    """ValueError unless the user terms' names are distinct and none is a built-in term's (or 'total')."""
    clash = sorted(set(names) & set(BUILTIN_TERMS + ("total",)))
    if clash:
        raise ValueError(f"extra reward term name(s) {', '.join(clash)} are taken by built-in terms")
    if len(set(names)) != len(names):
        raise ValueError(f"extra reward term names must be distinct, got {list(names)}")


def extra_values(extra_terms: tuple[tuple[str, ExtraTerm], ...], *args) -> dict[str, Array]:
    """{name: fn(*args)} for the user's terms, as float32 scalars (another shape is a ValueError)."""
    out = {}
    for name, fn in extra_terms:
        value = jnp.asarray(fn(*args), jnp.float32)
        if value.shape != ():
            raise ValueError(f"extra reward term {name!r} must return a scalar (one drone), got shape {value.shape}")
        out[name] = value
    return out


def split_extra_terms(extra_terms: dict[str, tuple[ExtraTerm, float]] | None
                      ) -> tuple[tuple[tuple[str, ExtraTerm], ...], dict[str, Array]]:
    """{name: (fn, weight)} -> (((name, fn), ...) for EnvConfig.extra_terms, {name: weight} for
    RewardParams.extra); a name that is a built-in term's (or 'total') is a ValueError."""
    items = dict(extra_terms or {})
    check_extra_names(tuple(items))
    for name, entry in items.items():
        if not (isinstance(entry, tuple) and len(entry) == 2 and callable(entry[0])):
            raise ValueError(f"extra reward term {name!r}: expected (fn, weight), got {entry!r}")
    return (tuple((k, fn) for k, (fn, _) in items.items()),
            {k: jnp.asarray(w, jnp.float32) for k, (_, w) in items.items()})


@struct.dataclass
class RewardTerms:
    """Unweighted per-step reward terms, reported separately as reward/<term>."""

    progress: Array
    approach: Array
    safety: Array
    body_rate: Array
    crash: Array
    collision: Array  # -1 on a crash, else 0
    impact: Array  # -|v| (m/s) on a crash, else 0
    gate: Array  # 1 when the target gate was passed, else 0
    extra: dict[str, Array] = struct.field(default_factory=dict)  # name -> () value of a user's term


def path_progress(p: Array, g1: Array, g2: Array) -> Array:
    """s(p) = (p - g1) . (g2 - g1) / |g2 - g1|: progress along the segment from g1 to g2."""
    d = g2 - g1
    return jnp.dot(p - g1, d) / jnp.sqrt(jnp.dot(d, d) + 1e-12)


def progress_reward(p_prev: Array, p: Array, g1: Array, g2: Array) -> Array:
    """r_p = s(p_t) - s(p_{t-1})."""
    return path_progress(p, g1, g2) - path_progress(p_prev, g1, g2)


def funnel_distance(p: Array, centre: Array, normal: Array, funnel: Array) -> Array:
    """sqrt(a^2 + k o^2): the distance to the gate centre with the off-axis part o (from the gate's
    normal axis; a along it) weighted by k = ``funnel``; k = 1 is the Euclidean distance |p - g|."""
    rel = p - centre
    r2 = jnp.dot(rel, rel)
    off2 = jnp.maximum(r2 - jnp.dot(rel, normal) ** 2, 0.0)
    # k = 1 takes the Euclidean norm itself, so that the default reward is exactly |p - g|.
    return jnp.where(funnel == 1.0, jnp.linalg.norm(rel), jnp.sqrt(jnp.maximum(r2 + (funnel - 1.0) * off2, 0.0)))


def approach_reward(p_prev: Array, p: Array, centre: Array, normal: Array | None = None,
                    funnel: Array | float = 1.0) -> Array:
    """r_a = D(p_{t-1}) - D(p_t): how much closer to the next gate's centre the step came, in the
    distance D = sqrt(a^2 + k o^2) (:func:`funnel_distance`; k = ``funnel``, 1 by default: |p - g|).

    Not in the paper: a potential-based alternative to the projection progress. Both telescope to
    the same total per segment, but the projection's gradient points along the segment whatever
    the drone's offset, while this one points at the gate centre, so aiming is rewarded at every
    step instead of only by the pass-or-crash outcome at the gate plane. With k > 1 the level sets
    of D are ellipsoids drawn out along the gate's normal (a funnel): closing the offset from the
    gate's axis pays sqrt(k) times more per metre than closing along it, so the steepest way in
    lines up with the axis first (paths o ~ a^k) and arrives along the normal instead of obliquely.
    """
    if normal is None:
        return jnp.linalg.norm(p_prev - centre) - jnp.linalg.norm(p - centre)
    return funnel_distance(p_prev, centre, normal, funnel) - funnel_distance(p, centre, normal, funnel)


def safety_reward(d_p: Array, d_n: Array, d_max: Array, gate_size: Array) -> Array:
    """r_s = -f^2 (1 - exp(-0.5 d_n^2 / v)), f = max(1 - d_p / d_max, 0), v = max((1 - f) w_g / 6, 0.05).

    d_p is the distance to the gate plane and d_n the distance from the gate's normal axis: the
    term acts within d_max of the plane and penalizes flying off-centre, most sharply near the
    plane. (The paper's sentence defining them reads the other way round; taken literally it would
    penalize flying along the gate axis and reward passing beside it. ``d_max = 0`` switches the
    term off, as in the paper's Table V.)
    """
    f = jnp.where(d_max > 0.0, jnp.maximum(1.0 - d_p / jnp.maximum(d_max, 1e-9), 0.0), 0.0)
    v = jnp.maximum((1.0 - f) * gate_size / 6.0, 0.05)
    return -f ** 2 * (1.0 - jnp.exp(-0.5 * d_n ** 2 / v))


def gate_distances(p: Array, centre: Array, normal: Array) -> tuple[Array, Array]:
    """(distance to the gate plane, distance from the gate's normal axis) of position p."""
    rel = p - centre
    along = jnp.dot(rel, normal)
    off_axis = rel - along * normal
    return jnp.abs(along), jnp.sqrt(jnp.dot(off_axis, off_axis) + 1e-12)


def body_rate_penalty(ang_vel: Array) -> Array:
    """|omega|^2; enters the reward with weight -b."""
    return jnp.dot(ang_vel, ang_vel)


def crash_reward(p: Array, centre: Array, gate_size: Array) -> Array:
    """r_T = -min((d_g / w_g)^2, 20), d_g the distance of the crash position to the gate centre."""
    d_g = jnp.sqrt(jnp.sum((p - centre) ** 2))
    return -jnp.minimum((d_g / gate_size) ** 2, 20.0)


def weighted_terms(w: RewardParams, terms: RewardTerms) -> dict[str, Array]:
    """Each term times its weight (and sign), keyed by the weight's name, the user's terms last;
    they sum to the reward. A user term without a weight (or a weight without a term) is a ValueError."""
    if set(w.extra) != set(terms.extra):
        raise ValueError(f"extra reward terms {sorted(terms.extra)} do not match their weights in "
                         f"RewardParams.extra {sorted(w.extra)}")
    return {"progress": w.progress * terms.progress, "approach": w.approach * terms.approach,
            "safety": w.safety * terms.safety, "body_rate": -w.body_rate * terms.body_rate,
            "crash": w.crash * terms.crash, "crash_penalty": w.crash_penalty * terms.collision,
            "crash_speed": w.crash_speed * terms.impact,
            "gate_bonus": w.gate_bonus * terms.gate,
            **{name: w.extra[name] * value for name, value in terms.extra.items()}}


def total_reward(w: RewardParams, terms: RewardTerms) -> Array:
    """r = w_p r_p + w_a r_a + a r_s - b |omega|^2 + w_c r_T + c (-1 on a crash) + c_v (-|v| on a crash)
    + g (1 on a pass) + the sum of w_k r_k over the user's terms."""
    return sum(weighted_terms(w, terms).values())

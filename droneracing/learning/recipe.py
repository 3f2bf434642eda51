"""What a track trains with: the rule that derives a fixed track's settings from its own data,
the same for the built-in tracks and a user's file, and the settings of the universal policy."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from droneracing.core.build import FILE_TWR
from droneracing.core.track import get_track, track_length
from droneracing.core.validation import flag
from droneracing.learning.config import SCHEDULE_FIELDS, PPOConfig, shown
from droneracing.learning.schedule import Schedule, as_schedule

LONG_COURSE_M = 100.0
"""Courses (a lap, or start to finish) longer than this train with a 2 s horizon (discount 0.99)."""
FAST_LEG_MPS = 40.0
"""Tracks whose longest leg can be flown faster than this start with a doubled crash penalty and a
crash cost that grows with the speed at impact (FAST_LEG_CRASH_SPEED)."""
FAST_LEG_CRASH_SPEED = Schedule(0.3, 0.0, 50_000_000, 70_000_000)
"""The speed-scaled crash cost of the fast-leg rule (``crash_speed``, s): 0.3 s of flight times the
speed, so that a crash at 40 m/s costs 12 more than one at rest and diving past a fast gate is
never cheaper than braking for it, falling to 0 over 50-70 M steps, once the gates are passed, so
that speed is learned without it."""
TRACK_LOG_STD = -1.5
"""The policy's initial log standard deviation and its floor on every fixed track without a long leg
(those take LONG_LEG_LOG_STD) (``init_log_std`` and ``min_log_std``; PPOConfig's are -2.0 and -3):
std 0.22 at thrust-to-weight 3.3 (PPOConfig's 0.14 and 0.05), the same newtons on other quadrotors.
The policy's noise never falls below where it starts, so that it keeps exploring the full-thrust
lines of a lap near the limit (and a cost that grows with the speed at a crash, which makes every
exploratory deviation at speed expensive, cannot push it down)."""
LONG_ANNEAL_M = 200.0
"""Courses longer than this without a long leg (LONG_LEG_S, whose rule sets its own phases) anneal the
learning rate over 300 M steps instead of 200 M."""
LONG_LEG_S = 2.0
"""Tracks whose longest leg takes longer than this at full thrust train with the horizon of
LONG_LEG_GAMMA, the approach funnel k = 4, the state pool of LONG_LEG_POOL, the noise of
LONG_LEG_LOG_STD (its floor falling to LONG_LEG_LATE_LOG_STD in the late phase) and the learning rate
of LONG_LEG_LR over LONG_LEG_STEPS + LONG_LEG_LATE_STEPS."""
LONG_LEG_STEPS = 310_640_640
"""The long-leg rule's main phase (steps): the learning rate of LONG_LEG_LR falls over it, the
discount of LONG_LEG_GAMMA switches at its end."""
LONG_LEG_LATE_STEPS = 60_000_000
"""The long-leg rule's late phase (steps) after LONG_LEG_STEPS, at the shorter horizon and the least
learning rate; the rule's ``total_steps`` is the sum of the two."""
LONG_LEG_GAMMA = Schedule(0.995, 0.99, LONG_LEG_STEPS, LONG_LEG_STEPS)
"""The discount of the long-leg rule: 0.995 (a 4 s horizon, where the long-course rule's 0.99 is 2 s),
so that the reward at a long leg's end is in sight from its start, until LONG_LEG_STEPS, then 0.99:
once the laps are flown, the shorter horizon pays more for every second saved."""
LONG_LEG_LR = Schedule(PPOConfig.lr.start, 0.1 * PPOConfig.lr.start, 0, LONG_LEG_STEPS)
"""The learning rate of the long-leg rule: PPOConfig's, falling linearly to 10% of it over LONG_LEG_STEPS
(the anneal a constant rate gets over total_steps, here ended before the late phase) and held there."""
LONG_LEG_FUNNEL = 4.0
"""The approach funnel of the long-leg rule (``approach_funnel``; 1 is the Euclidean distance)."""
LONG_LEG_POOL = {"pool_success_threshold": 0.8, "pool_hysteresis": 0.2}
"""The state pool of the long-leg rule: on once 80% of the gate encounters of hover starts are
passes (or their crash ratio is below 0.5), and kept on until that crash ratio exceeds 0.7."""
LONG_LEG_LOG_STD = -1.0
"""The initial noise and its floor of the long-leg rule until LONG_LEG_STEPS, in place of TRACK_LOG_STD:
std 0.37 at thrust-to-weight 3.3 (TRACK_LOG_STD's 0.22), a wider exploration of the legs flown at full
thrust for seconds."""
LONG_LEG_LATE_LOG_STD = -2.0
"""The noise floor of the long-leg rule in its late phase, from LONG_LEG_STEPS on: the floor of
LONG_LEG_LOG_STD holds the policy's noise all the main phase, and lowered once the laps are flown it
lets the policy narrow its noise onto the fastest lines it has found."""
LONG_LEG_FLOOR = Schedule(LONG_LEG_LOG_STD, LONG_LEG_LATE_LOG_STD, LONG_LEG_STEPS, LONG_LEG_STEPS)
"""The noise floor of the long-leg rule (``min_log_std``): LONG_LEG_LOG_STD, then LONG_LEG_LATE_LOG_STD."""


def track_facts(track, thrust_to_weight: float) -> dict[str, float]:
    """What the rule of :func:`track_settings` reads off a track: its length (m; a lap, or start to
    finish), its longest leg l (m; gate to gate, and start to the first gate on open courses), the
    top speed of that leg (m/s), sqrt(a l) with a = g sqrt(TWR^2 - 1), the speed reached at half
    the leg by full-thrust acceleration, braking over the other half, and the leg's flight time
    that way (s), 2 sqrt(l / a) (infinite where the quadrotor cannot accelerate sideways)."""

    pos = np.asarray(track.pos)
    pts = np.concatenate([pos, pos[:1]]) if track.closed else np.concatenate([np.asarray(track.start_pos)[None], pos])
    leg = float(np.max(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    accel = 9.81 * math.sqrt(max(thrust_to_weight ** 2 - 1.0, 0.0))
    return {"length_m": track_length(track), "longest_leg_m": leg, "leg_top_speed_mps": math.sqrt(accel * leg),
            "leg_time_s": 2.0 * math.sqrt(leg / accel) if accel > 0 else math.inf}


def track_settings(track, thrust_to_weight: float) -> dict[str, Any]:
    """The settings a fixed (or perturbed) track trains with where they differ from PPOConfig's
    defaults, from the track's own data by one rule, the same for built-in tracks and track files:

    - a course longer than LONG_COURSE_M: discount 0.99 (a 2 s horizon, default 0.98);
    - a longest leg whose flight time exceeds LONG_LEG_S: the discount LONG_LEG_GAMMA instead (0.995,
      a 4 s horizon, so that the reward at the leg's end is in sight from its start, then 0.99 from
      LONG_LEG_STEPS on, so that the laps flown get faster), the approach funnel
      LONG_LEG_FUNNEL (line up with the gate's axis on the way in), the state pool of
      LONG_LEG_POOL (on sooner, and kept on while the crash ratio hovers at its threshold), the
      noise LONG_LEG_LOG_STD with the floor LONG_LEG_FLOOR (falling to LONG_LEG_LATE_LOG_STD from
      LONG_LEG_STEPS on), and the learning rate LONG_LEG_LR over LONG_LEG_STEPS followed by
      LONG_LEG_LATE_STEPS at its least (``total_steps`` 370.6 M);
    - a crash box of a fifth of the longest leg beyond the gates' box, rounded up to a metre,
      where that exceeds the default 5 m (room to swing wide out of fast legs);
    - a top speed of the longest leg above FAST_LEG_MPS: crash penalty 10, falling to 5 between
      60 M and 100 M steps (so that passing fast gates is learned before speed is), the
      speed-scaled crash cost FAST_LEG_CRASH_SPEED (a dive past a gate costs more the faster it
      is flown), falling to 0 over 50-70 M steps;
    - a course longer than LONG_ANNEAL_M without a long leg: the learning rate annealed over 300 M steps;
    - every other track: the initial noise and its floor TRACK_LOG_STD (on every track the floor is
      lowered to a run's own initial noise where that is lower: :func:`floor_at_init`).

    On the paper's tracks: Split-S (68 m, 14 m leg, 21 m/s, 1.3 s) takes the defaults and the noise;
    AlphaPilot (235 m, 38.5 m leg, 49 m/s, 1.6 s) the discount 0.99, crash box 8 m, penalty
    schedule, speed-scaled crash cost, noise and 300 M anneal; AirSim (426 m, 97 m leg, 77 m/s, 2.5 s)
    the long-leg discount, funnel, pool, noise and learning rate with the fast-leg and crash-box settings
    (crash box 20 m)."""
    facts = track_facts(track, thrust_to_weight)
    out: dict[str, Any] = {"init_log_std": TRACK_LOG_STD, "min_log_std": TRACK_LOG_STD}
    if facts["leg_time_s"] > LONG_LEG_S:
        out["gamma"] = LONG_LEG_GAMMA
        out["approach_funnel"] = LONG_LEG_FUNNEL
        out.update(LONG_LEG_POOL)
        out["init_log_std"] = LONG_LEG_LOG_STD
        out["min_log_std"] = LONG_LEG_FLOOR
        out["lr"] = LONG_LEG_LR
        out["total_steps"] = LONG_LEG_STEPS + LONG_LEG_LATE_STEPS
    else:
        if facts["length_m"] > LONG_COURSE_M:
            out["gamma"] = Schedule(0.99)
        if facts["length_m"] > LONG_ANNEAL_M:
            out["total_steps"] = 300_000_000
    margin = float(math.ceil(facts["longest_leg_m"] / 5.0))
    if margin > PPOConfig.bounds_margin:
        out["bounds_margin"] = margin
    if facts["leg_top_speed_mps"] > FAST_LEG_MPS:
        out["crash_penalty"] = Schedule(10.0, 5.0, 60_000_000, 100_000_000)
        out["crash_speed"] = FAST_LEG_CRASH_SPEED
    return out


def floor_at_init(settings: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """``settings`` (a track's or a preset's) with the noise floor ``min_log_std`` they set, or PPOConfig's
    where they set none, lowered to the initial noise ``init_log_std`` that ``given`` (the options or
    the file of a run) sets, where that is lower and ``given`` sets no floor of its own: a run that
    starts with less noise than the floor keeps the rule's intent (the noise never falls below where
    it starts) instead of failing the check that the floor is at most the initial noise (a floor that
    changes during training is lowered where it is above that noise, start and end alike)."""
    if "min_log_std" in given or "init_log_std" not in given:
        return settings
    init = float(given["init_log_std"])
    floor = settings.get("min_log_std", PPOConfig.min_log_std)
    floor = floor if isinstance(floor, Schedule) else Schedule(float(floor))
    if floor.highest <= init:
        return settings
    lowered = init if floor.constant else dataclasses.replace(floor, start=min(floor.start, init),
                                                              end=min(floor.end, init))
    return {**settings, "min_log_std": lowered}


def constant_lr_unless_annealed(settings: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """``settings`` with their learning-rate schedule replaced by its start as a constant where ``given``
    turns ``anneal_lr`` off without a learning rate of its own, so that ``--anneal-lr false`` means a
    constant rate on every track and preset (and on a resumed run)."""
    lr = settings.get("lr")
    if given.get("anneal_lr") is False and "lr" not in given and isinstance(lr, Schedule) and not lr.constant:
        return {**settings, "lr": Schedule(lr.start)}
    return settings


def fit_to_given(settings: dict[str, Any], given: dict[str, Any]) -> dict[str, Any]:
    """``settings`` (a track's or a preset's) as a run that ``given`` (its options or file) configures
    takes them: :func:`floor_at_init`, then :func:`constant_lr_unless_annealed`."""
    return constant_lr_unless_annealed(floor_at_init(settings, given), given)


def settings_of_track(name: str, twr: float = 0.0) -> dict[str, Any]:
    """:func:`track_settings` of a built-in track or track file, at thrust-to-weight ``twr`` (0: the
    file's, else 3.3); TrackError naming the file if it is invalid."""
    track, meta = get_track(name)
    return track_settings(track, twr or meta.get("thrust_to_weight", FILE_TWR))


def settings_options(settings: dict[str, Any]) -> str:
    """``settings`` (config fields) as the ``droneracing train`` options that set them, in their order
    (``--gamma 0.99 --min-log-std=-1.5``: ``=`` before a value that starts with a minus)."""
    words = []
    for name, value in settings.items():
        text = shown(value)
        words.append(f"{flag(name)}={text}" if text.startswith("-") else f"{flag(name)} {text}")
    return " ".join(words)


def rule_markdown(names: list[str], twr: float = 0.0) -> str:
    """A Markdown table of what the rule of :func:`track_settings` reads off the tracks ``names``
    (built-in names or track files, at thrust-to-weight ``twr``; 0: each file's, else 3.3) and the
    settings it gives them: the course length L, the longest leg l, that leg's top speed v and flight
    time t (:func:`track_facts`), and the settings as the options of :func:`settings_options`."""
    rows = ["| track | L | l | v | t | settings |", "|---|---|---|---|---|---|"]
    for name, (track, meta) in [(name, get_track(name)) for name in names]:  # a bad file fails before any row
        ratio = twr or meta.get("thrust_to_weight", FILE_TWR)
        facts = track_facts(track, ratio)
        rows.append(f"| `{name}` (TWR {ratio:g}) | {facts['length_m']:.1f} m | {facts['longest_leg_m']:.1f} m | "
                    f"{facts['leg_top_speed_mps']:.1f} m/s | {facts['leg_time_s']:.2f} s | "
                    f"`{settings_options(track_settings(track, ratio))}` |")
    return "\n".join(rows)


RANDOM_TRACKS_SETTINGS: dict[str, Any] = {"hidden": (128, 128), "gamma": Schedule(0.99), "max_episode_steps": 1000,
                                          "pool_success_threshold": 0.8, "crash_speed": Schedule(0.3),
                                          "gate_scale": Schedule(0.8), "validation_tracks": 200, "eval_every": 40,
                                          "lr": Schedule(1e-3, 1e-4, 50_000_000, 55_000_000),
                                          "crash_penalty": Schedule(5.0, 40.0, 40_000_000, 55_000_000),
                                          "track_replay": 0.25, "total_steps": 100_000_000}
"""What ``droneracing train --random-tracks`` (the universal policy) sets beyond PPOConfig's defaults
unless a --config file or an option says otherwise: 128x128 networks; discount 0.99 (a 2 s
horizon) and 20 s episodes for 110-150 m courses; the state pool on once 80% of the gate
encounters of hover starts are passes; a crash cost that grows with the speed at impact; training
gates 0.8 times their size; 200 validation tracks every 40 updates; a learning rate of 1e-3 that
falls to 1e-4 between 50 M and 55 M steps, while the crash penalty rises from 5 to 40 between
40 M and 55 M, so that the settling policy buys safety rather than speed; a quarter of the track
bank replaying the courses environments crashed on in the last rollout; 100 M steps unless a
budget says otherwise."""


RANDOMIZED_GATES_PENALTY_RISE = 4.0
"""With --randomize-gates the crash penalty rises from its start to this multiple of it."""

RANDOMIZED_GATES_SETTINGS: dict[str, Any] = {"track_replay": 0.25, "schedule_clock": "full_level",
                                             "race_start_prob": 0.25,
                                             "lr": Schedule(1e-3, 1e-4, 20_000_000, 25_000_000),
                                             "policy_average": 0.995, "train_bounds_scale": 1.25,
                                             "total_steps": 350_000_000}
"""What ``droneracing train --randomize-gates LEVEL`` sets for a new run on top of the track's own
settings unless a --config file or an option says otherwise: a quarter of the track bank replaying
the courses environments crashed on; a quarter of the resets at the race start, at rest (the start
and the first approaches are where the displaced gates are met least often otherwise); the
learning-rate and crash-penalty schedules on the curriculum's clock (counted from the update at
which the level first reaches LEVEL), the learning rate falling from 1e-3 to 1e-4 20-25 M steps
after that; the crash penalty of :func:`randomized_gates_settings`; the policy evaluated and saved
being the moving average of its weights over about the last 200 updates; the training tracks'
gates displaced within 1.25 times the bounds that the validation and the tests use (so that the
test's largest displacements lie inside the training distribution); and 350 M steps unless a
budget says otherwise (the track's own total_steps, which plans a constant learning rate's anneal, is not
read by these schedules)."""


def randomized_gates_settings(own: dict[str, Any]) -> dict[str, Any]:
    """RANDOMIZED_GATES_SETTINGS with the crash penalty starting where the track's own penalty starts
    (``own``: :func:`track_settings`; PPOConfig's 5 where it sets none) and rising to
    RANDOMIZED_GATES_PENALTY_RISE times that 7-22 M steps after the level first reaches LEVEL, so
    that the policy settles on safety while its learning rate falls. (A track's schedule that lowers
    the penalty once passing fast gates is learned would, on that clock, lower it while the policy
    learns the perturbed gates.) The crash cost is that penalty alone, with no speed-scaled part,
    whatever the track's rule sets for nominal training (on that clock it would hold until 50 M steps
    past the full level), and the noise is PPOConfig's initial noise and floor."""
    penalty = own.get("crash_penalty", PPOConfig.crash_penalty).start
    rise = Schedule(penalty, RANDOMIZED_GATES_PENALTY_RISE * penalty, 7_000_000, 22_000_000)
    return {**RANDOMIZED_GATES_SETTINGS, "crash_penalty": rise, "crash_speed": Schedule(0.0),
            "init_log_std": PPOConfig.init_log_std, "min_log_std": PPOConfig.min_log_std}


def preset(track: str, given: dict[str, Any]) -> dict[str, Any]:
    """The settings a new run takes beyond PPOConfig's defaults where ``given`` (the fields its options
    and file set) does not set them, chosen by the run's ``track_sampler``: RANDOM_TRACKS_SETTINGS on
    random tracks; else the track's own (:func:`settings_of_track` at the given ``twr``), with
    :func:`randomized_gates_settings` on top of them on perturbed tracks; fitted to ``given`` by
    :func:`fit_to_given`."""
    sampler = given.get("track_sampler", PPOConfig.track_sampler)
    if sampler == "random":
        settings = RANDOM_TRACKS_SETTINGS
    else:
        own = settings_of_track(track, given.get("twr", 0.0))
        settings = {**own, **randomized_gates_settings(own)} if sampler == "perturbed" else own
    return fit_to_given(settings, given)


def track_config(track: str, **overrides) -> PPOConfig:
    """PPOConfig for a new run on a track, as ``droneracing train`` resolves it: the defaults, then
    :func:`preset` (the track's own settings; those of --random-tracks with ``track_sampler="random"``;
    the track's and --randomize-gates' with ``"perturbed"``), then ``overrides`` (a number given for a
    schedule field means a constant)."""
    fields = {"track": track, **preset(track, overrides), **overrides}
    return PPOConfig(**{k: as_schedule(v) if k in SCHEDULE_FIELDS else v for k, v in fields.items()})

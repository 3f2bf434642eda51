"""Static settings of PPO training: one frozen dataclass, one docstring per field."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from droneracing.validation import MAX_STEPS, InputError, Rule, at_least, check_fields, positive, short, steps, unit


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Everything that decides the trainer's shapes and schedule; hashable, so it can key a jit cache."""

    track: str = "split_s"
    """Built-in track name or path to a track YAML file."""
    num_envs: int = 512
    """Parallel environments (vmapped)."""
    num_devices: int = 0
    """Devices the environments are split over (data-parallel PPO: each device steps num_envs /
    num_devices of them and the gradients are averaged over devices); 0: every local device, at
    most as many as divide num_envs. The ``droneracing`` command makes one CPU device per core.
    Results depend on the number (each device draws its own noise), so a run records it."""
    num_steps: int = 64
    """Control steps per environment in one rollout (batch = num_envs * num_steps)."""
    num_epochs: int = 5
    """Passes over each batch."""
    num_minibatches: int = 8
    """Minibatches per epoch."""
    gamma: float = 0.98
    """Discount factor (0.98: a horizon of ~50 control steps = 1 s, about one gate at racing speed)."""
    gamma_final: float = 0.0
    """If above 0, the discount moves linearly from gamma to this value between gamma_start_steps and
    gamma_end_steps environment steps (a short horizon learns the gates fast, a longer one then
    stops trading the lap for speed right now)."""
    gamma_start_steps: int = 0
    """Environment steps at which the discount starts to move towards gamma_final."""
    gamma_end_steps: int = 0
    """Environment steps at which the discount reaches gamma_final."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_eps: float = 0.2
    """PPO ratio clip."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    lr: float = 1e-3
    """Adam learning rate (linearly annealed to 10% over total_steps when anneal_lr)."""
    anneal_lr: bool = True
    """Linearly anneal the learning rate over total_steps."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer widths of both actor and critic MLPs."""
    init_log_std: float = -2.0
    """Initial log standard deviation of the Gaussian policy (actions in [-1, 1]; -2: std 0.14,
    about 0.4 N at thrust-to-weight 3.3). Both stds are for thrust-to-weight 3.3 and scaled by
    3.3 / TWR on other quadrotors (the same noise in newtons)."""
    rotor_modes_noise: bool = True
    """Draw exploration noise independently in the collective, roll, pitch and yaw modes of the
    rotor thrusts (one std each) instead of per rotor; the actions are rotor thrusts either way."""
    min_log_std: float = -3.0
    """Floor of the policy's log standard deviation (-3: std >= 0.05; -20: none), so that exploration
    never collapses."""
    reward_scale: float = 0.1
    """Multiplier on the reward before GAE."""
    total_steps: int = 200_000_000
    """Environment steps the schedule (learning rate, stages) is planned for."""
    max_episode_steps: int = 500
    """Episode length in control steps before truncation (500 = 10 s at 50 Hz)."""
    gate_frame_obs: bool = True
    """Add the drone's position and velocity in the next gate's frame to the paper's observation."""
    num_gates_observed: int = 2
    """Future gates in the observation (the paper's default is two)."""
    init: str = "distributed"
    """Initial states: 'distributed' (segment centres, then the state pool) or 'start'."""
    bounds_margin: float = 5.0
    """Margin (m) around the box of the gates and the start beyond which the drone has crashed."""
    progress: float = 0.0
    """Weight of the paper's path-progress reward (projection onto the segment between gates)."""
    approach: float = 1.0
    """Weight of the gate-approach reward (decrease of the distance to the next gate's centre)."""
    body_rate: float = 0.001
    """Weight b of the body-rate penalty |omega|^2 in the initial stage."""
    body_rate_steps: int = 10_000_000
    """Environment steps of the initial stage with the body-rate penalty; zero weight after."""
    gate_scale_start: float = 1.0
    """Gate-size curriculum (not in the paper): training gates start this many times their side
    length and shrink linearly to their true size over gate_scale_steps; 1 switches it off.
    Evaluations always use the true gates."""
    gate_scale_steps: int = 40_000_000
    """Environment steps over which the training gates shrink to their true size."""
    safety: float = 0.0
    """Weight a of the safety reward."""
    d_max: float = 2.5
    """Safety-reward threshold d_max (m)."""
    crash: float = 0.0
    """Weight of the paper's terminal crash reward -min((d_g / w_g)^2, 20) (off by default: a crash
    already costs the episode's future reward)."""
    crash_penalty: float = 5.0
    """Constant paid on every crash (not in the paper). Without it, crashing costs only the reward
    still to come, and where that is negative (right after a gate followed by a sharp turn, where
    the distance to the next gate grows first) clipping the frame scores better than passing."""
    crash_penalty_final: float = -1.0
    """If 0 or above, the crash penalty moves linearly from crash_penalty to this value between
    crash_penalty_start_steps and crash_penalty_end_steps environment steps (a large penalty gets
    the policy through gates it would rather dive under, a smaller one then lets it take risks
    for speed); below 0: constant."""
    crash_penalty_start_steps: int = 0
    """Environment steps at which the crash penalty starts to move towards crash_penalty_final."""
    crash_penalty_end_steps: int = 0
    """Environment steps at which the crash penalty reaches crash_penalty_final."""
    crash_speed: float = 0.0
    """Seconds of flight paid on every crash, times the speed at the crash (not in the paper):
    a crash at v m/s costs crash_speed * v, about what the approach reward can lose while turning
    away from the next gate at that speed for crash_speed seconds."""
    gate_bonus: float = 0.0
    """Constant earned on every gate passed (not in the paper)."""
    init_trajectory: str = ""
    """Trajectory whose states also start episodes (not in the paper): 'time-optimal' plans the
    track's time-optimal lap when training starts (its planning time counts in the wall-clock
    budget), a path names a trajectory.csv (as ``droneracing plan`` or ``evaluate`` write it), ''
    means none. The run directory keeps the states used as init_trajectory.csv."""
    init_trajectory_prob: float = 0.25
    """Share of resets that start from a state of init_trajectory (the rest as without it), while
    the state pool is on: until then a run is the same as without init_trajectory."""
    pool_prob: float = 0.5
    """Probability that a reset draws from the pool of states of earlier rollouts, once enabled."""
    pool_crash_threshold: float = 0.5
    """The pool is enabled while the running fraction of episodes ending in a crash is below this."""
    pool_success_threshold: float = 1.0
    """... or while the fraction of gate encounters that are passes (passes / (passes + crashes))
    is above this (1: never). With hover starts nearly every episode ends in a crash, so the crash
    criterion alone may never switch the pool on."""
    track_sampler: str = "fixed"
    """What each environment flies: 'fixed' (the track), 'perturbed' (the track with every gate
    displaced uniformly within track_level x perturb_bounds: the paper's gate randomization) or
    'random' (random courses, droneracing.generate.random_track, of complexity track_level: the
    paper's universal policy); each episode draws one from a bank of track_bank redrawn every update."""
    track_level: float = 1.0
    """Level in [0, 1] of the perturbed or random tracks (the curriculum's ceiling when it is on)."""
    perturb_bounds: tuple[float, ...] = (1.0, 1.0, 0.5, 0.3)
    """Largest gate displacement [dx, dy, dz (m), dyaw (rad)] of perturbed tracks, at level 1."""
    random_gates: int = 12
    """Gates of a random course (110-150 m long, droneracing.generate.PrimitiveBounds)."""
    twr: float = 0.0
    """Thrust-to-weight ratio of the paper's quadrotor; 0: the track file's, 3.3 if it has none
    (6.4 on random tracks)."""
    gate_size: float = 0.0
    """Side (m) of every gate; 0: the track file's sizes (1.6 m on random tracks)."""
    track_bank: int = 128
    """Perturbed or random tracks drawn at every update; resets draw from them."""
    curriculum: bool = False
    """Random-track curriculum (paper III-C-3): the level starts at curriculum_start and moves by
    curriculum_step per update, up while the running crash ratio is below curriculum_raise_below,
    down while it is above curriculum_lower_above, within [0, track_level]."""
    curriculum_start: float = 0.0
    """Level of the perturbed or random tracks when the curriculum starts."""
    curriculum_step: float = 0.01
    """Change of the level per update."""
    curriculum_raise_below: float = 0.2
    """Running crash ratio below which the level rises."""
    curriculum_lower_above: float = 0.4
    """Running crash ratio above which the level falls."""
    validation_tracks: int = 100
    """Unseen perturbed or random tracks (a fixed set) that every evaluation in training flies; the
    policy with the lowest crash ratio on them is kept (then the fastest)."""
    eval_every: int = 20
    """Updates between deterministic evaluations (and checkpoints) in the training loop."""
    eval_laps: int = 4
    """Laps flown by each evaluation from the start at rest."""
    eval_max_lap_s: float = 20.0
    """Time limit (s) per lap of an evaluation rollout."""

    @property
    def batch_size(self) -> int:
        """Transitions per update."""
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        """Updates needed for total_steps."""
        return max(1, self.total_steps // self.batch_size)


TRACK_SETTINGS: dict[str, dict] = {
    "alphapilot": {"gamma": 0.99, "bounds_margin": 8.0, "crash_penalty": 10.0, "crash_penalty_final": 5.0,
                   "crash_penalty_start_steps": 60_000_000, "crash_penalty_end_steps": 100_000_000,
                   "total_steps": 300_000_000},
    "airsim": {"gamma": 0.99},
}
"""Settings of the built-in tracks that differ from PPOConfig's defaults (the measurements behind
them are in docs/experiments.md)."""


def track_config(track: str, **overrides) -> PPOConfig:
    """PPOConfig for a track: the defaults, then the track's TRACK_SETTINGS, then ``overrides``."""
    return PPOConfig(**{"track": track, **TRACK_SETTINGS.get(track, {}), **overrides})


_STEPS, _WEIGHT = steps(), at_least(0, float)
RULES: dict[str, Rule] = {
    "track": Rule(str), "num_envs": at_least(1), "num_devices": at_least(0), "num_steps": at_least(1),
    "num_epochs": at_least(1), "num_minibatches": at_least(1), "gamma": unit(lo_open=True, hi_open=True),
    "gamma_final": unit(hi_open=True), "gamma_start_steps": _STEPS, "gamma_end_steps": _STEPS,
    "gae_lambda": unit(), "clip_eps": positive(), "vf_coef": _WEIGHT, "ent_coef": _WEIGHT, "lr": positive(),
    "anneal_lr": Rule(bool), "max_grad_norm": positive(), "hidden": Rule(tuple), "init_log_std": Rule(float),
    "rotor_modes_noise": Rule(bool), "min_log_std": Rule(float), "reward_scale": positive(),
    "total_steps": steps(1), "max_episode_steps": steps(1), "gate_frame_obs": Rule(bool),
    "num_gates_observed": at_least(1), "init": Rule(str, choices=("distributed", "start")),
    "bounds_margin": positive(), "progress": _WEIGHT, "approach": _WEIGHT, "body_rate": _WEIGHT,
    "body_rate_steps": _STEPS, "gate_scale_start": positive(), "gate_scale_steps": _STEPS, "safety": _WEIGHT,
    "d_max": _WEIGHT, "crash": _WEIGHT, "crash_penalty": _WEIGHT, "crash_penalty_final": Rule(float),
    "crash_penalty_start_steps": _STEPS, "crash_penalty_end_steps": _STEPS, "crash_speed": _WEIGHT,
    "gate_bonus": _WEIGHT, "init_trajectory": Rule(str), "init_trajectory_prob": unit(), "pool_prob": unit(),
    "pool_crash_threshold": Rule(float), "pool_success_threshold": Rule(float), "eval_every": at_least(1),
    "eval_laps": at_least(1), "eval_max_lap_s": positive(),
    "track_sampler": Rule(str, choices=("fixed", "perturbed", "random")), "track_level": unit(),
    "perturb_bounds": Rule(list, lo=0, hi=100), "random_gates": at_least(2), "twr": at_least(0, float),
    "gate_size": at_least(0, float), "track_bank": at_least(1), "curriculum": Rule(bool),
    "curriculum_start": unit(), "curriculum_step": unit(), "curriculum_raise_below": unit(),
    "curriculum_lower_above": unit(), "validation_tracks": at_least(1),
}
"""What each PPOConfig field may hold (every field has a rule)."""


def check_config(cfg: PPOConfig, where: Callable[[str], str] = lambda name: f"config field '{name}'") -> PPOConfig:
    """``cfg`` if every field and every relation between fields is valid, else an InputError naming
    the field (``where(name)``: as an option, or a file's field), its value and what is allowed."""
    check_fields(dataclasses.asdict(cfg), RULES, where)
    named = lambda name: f"{where(name)} ({getattr(cfg, name)})"  # noqa: E731
    for a, b, on in (("gamma_start_steps", "gamma_end_steps", cfg.gamma_final > 0),
                     ("crash_penalty_start_steps", "crash_penalty_end_steps", cfg.crash_penalty_final >= 0)):
        if on and getattr(cfg, b) < getattr(cfg, a):
            raise InputError(f"{named(b)} must be >= {named(a)}")
    if len(cfg.perturb_bounds) != 4:
        raise InputError(f"{named('perturb_bounds')} must be four numbers: dx, dy, dz (m), dyaw (rad)")
    if cfg.twr and cfg.twr <= 1.0:
        raise InputError(f"{named('twr')} must be 0 (the track's) or above 1 (the quadrotor must be able to hover)")
    if cfg.gate_size > 100.0:
        raise InputError(f"{named('gate_size')} must be 0 (the track's) or in (0, 100] m")
    if cfg.curriculum and cfg.track_sampler == "fixed":
        raise InputError(f"{named('curriculum')} needs perturbed or random tracks (option --track-sampler)")
    if cfg.init_trajectory and cfg.track_sampler != "fixed":
        raise InputError(f"{named('init_trajectory')} needs a fixed track (its states belong to one track)")
    if cfg.curriculum_lower_above < cfg.curriculum_raise_below:
        raise InputError(f"{named('curriculum_lower_above')} must be >= {named('curriculum_raise_below')}")
    if cfg.min_log_std > cfg.init_log_std:
        raise InputError(f"{named('min_log_std')} must be <= {named('init_log_std')}")
    if cfg.num_minibatches > cfg.batch_size:
        raise InputError(f"{named('num_minibatches')} must be at most the batch, num_envs x num_steps = "
                         f"{cfg.batch_size}")
    if cfg.total_steps + cfg.batch_size * max(cfg.eval_every, 1) > MAX_STEPS:
        raise InputError(f"{named('total_steps')} must leave room for one more chunk of updates below "
                         f"{MAX_STEPS} (the trainer counts steps in int32)")
    return cfg


def config_from_dict(data: Any, source: str = "config") -> PPOConfig:
    """PPOConfig from a JSON- or YAML-loaded mapping (lists become tuples), checked by
    :func:`check_config`; unknown fields, wrong types and values out of range are InputErrors naming
    ``source`` and the field."""
    if not isinstance(data, dict):
        raise InputError(f"{source} must be a mapping of PPO config fields, got {short(data)}")
    names = [f.name for f in dataclasses.fields(PPOConfig)]
    unknown = sorted(str(k) for k in data if k not in names)
    if unknown:
        raise InputError(f"{source}: unknown PPO config field(s) {short(', '.join(unknown))} (the fields "
                         "are the config options of `droneracing train --help`)")
    def where(name):
        return f"{source}: field '{name}'"
    check_fields(data, RULES, where)
    cfg = PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
    return check_config(cfg, where)

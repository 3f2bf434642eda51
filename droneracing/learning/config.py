"""Static settings of PPO training: one frozen dataclass, each field with its help (``documented``); the
environment's fields take their defaults from :class:`~droneracing.core.env.EnvConfig`."""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

from droneracing.core.dynamics import ACTIONS, SimConfig
from droneracing.core.env import EnvConfig
from droneracing.core.randomization import RELATIVE, Randomization
from droneracing.core.validation import (
    MAX_STEPS,
    InputError,
    Rule,
    at_least,
    check_fields,
    documented,
    positive,
    steps,
    unit,
)
from droneracing.learning.schedule import Schedule, schedule_from_data


def shown(default) -> str:
    """A field's value as an option takes it: a schedule's text, a tuple comma-separated."""
    if isinstance(default, Schedule):
        return default.text()
    if isinstance(default, bool):
        return str(default).lower()
    return ",".join(map(str, default)) if isinstance(default, tuple) else str(default)

SCHEDULE_FIELDS = ("gamma", "lr", "body_rate", "gate_scale", "crash_penalty", "crash_speed", "min_log_std")
"""The PPOConfig fields that are schedules (a number, or a value that moves during training)."""


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Everything that decides the trainer's shapes and schedule; hashable, so it can key a jit cache."""

    track: str = documented("split_s", "Built-in track name or path to a track YAML file.")
    num_envs: int = documented(512, "Parallel environments (vmapped).")
    num_devices: int = documented(0,
        "Devices the environments are split over (data-parallel PPO: each device steps num_envs / num_devices of them "
        "and the gradients are averaged over devices); 0: every local device, at most as many as divide num_envs. The "
        "``droneracing`` command makes one CPU device per core. Results depend on the number (each device draws its "
        "own noise), so a run records it.")
    num_steps: int = documented(64, "Control steps per environment in one rollout (batch = num_envs * num_steps).")
    num_epochs: int = documented(5, "Passes over each batch.")
    num_minibatches: int = documented(8, "Minibatches per epoch.")
    gamma: Schedule = documented(Schedule(0.98),
        "Discount factor (0.98: a horizon of ~50 control steps = 1 s, about one gate at racing speed); a schedule may "
        "move it (a short horizon learns the gates fast, a longer one then stops trading the lap for speed right now).")
    gae_lambda: float = documented(0.95, "GAE lambda.")
    clip_eps: float = documented(0.2, "PPO ratio clip.")
    vf_coef: float = documented(0.5, "Weight of the value loss.")
    ent_coef: float = documented(0.0, "Weight of the entropy bonus.")
    lr: Schedule = documented(Schedule(1e-3),
        "Adam learning rate: a constant is linearly annealed to 10% of itself over total_steps when anneal_lr; a "
        "schedule (``START,END,START_STEPS,END_STEPS``) is followed as it is.")
    anneal_lr: bool = documented(True,
        "Linearly anneal a constant learning rate over total_steps, on the optimizer's count of minibatch steps (a run"
        " resumed with another num_envs, num_steps, num_minibatches, num_epochs or total_steps moves the rate at once;"
        " a schedule follows the environment steps instead); false given without a learning rate also turns a track's "
        "or preset's learning-rate schedule into its start value.")
    max_grad_norm: float = documented(0.5, "Global gradient-norm clip.")
    hidden: tuple[int, ...] = documented((64, 64), "Hidden layer widths of both actor and critic MLPs.")
    tanh_mean: bool = documented(True,
        "The policy's mean action ends in tanh (the paper, III-C), or (false) is linear and clipped to [-1, 1] where "
        "it acts, so that the deterministic policy can command a rotor's full or least thrust (tanh approaches its "
        "bounds only as the gradient through it vanishes). A policy trained one way does not fly the other: an "
        "init_policy must have been trained with the same value.")
    init_log_std: float = documented(-2.0,
        "Initial log standard deviation of the Gaussian policy (actions in [-1, 1]; -2: std 0.14, about 0.4 N at "
        "thrust-to-weight 3.3). Both stds are for thrust-to-weight 3.3 and scaled by 3.3 / TWR on other quadrotors "
        "(the same noise in newtons).")
    rotor_modes_noise: bool = documented(True,
        "Draw exploration noise independently in the collective, roll, pitch and yaw modes of the rotor thrusts (one "
        "std each) instead of per rotor; the actions are rotor thrusts either way.")
    min_log_std: Schedule = documented(Schedule(-3.0),
        "Floor of the policy's log standard deviation (-3: std >= 0.05; -20: none), so that exploration never "
        "collapses; a schedule on the steps clock (like gamma) lowers or raises it during training "
        "(``--min-log-std=-1,-2,300000000,300000000``, with ``=`` as it starts with a minus: -1 until 300 M steps, -2 "
        "after); a run's saved policy samples with the schedule's lowest value as its floor.")
    reward_scale: float = documented(0.1, "Multiplier on the reward before GAE.")
    total_steps: int = documented(200_000_000, "Environment steps the schedule (learning rate, stages) is planned for.")
    init_policy: str = documented("",
        "Policy whose weights and observation statistics a new run starts from instead of random weights (not in the "
        "paper): a policy file (a run's best.msgpack or last.msgpack) or a run directory (its best.msgpack); '' means "
        "random weights. Its networks and observation must have this config's sizes. The optimizer, schedules and step"
        " count start afresh; the run directory keeps the file as init_policy.msgpack.")
    max_episode_steps: int = documented(EnvConfig.max_steps,
        "Episode length in control steps before truncation (500 = 10 s at 50 Hz).")
    gate_frame_obs: bool = documented(EnvConfig.gate_frame_obs,
        "Add the drone's position and velocity in the next gate's frame to the paper's observation.")
    num_gates_observed: int = documented(EnvConfig.num_gates_observed,
        "Future gates in the observation (the paper's default is two).")
    init: str = documented(EnvConfig.init,
        "Initial states: 'distributed' (segment centres, then the state pool) or 'start'.")
    bounds_margin: float = documented(EnvConfig.bounds_margin,
        "Margin (m) around the box of the gates and the start beyond which the drone has crashed.")
    action: str = documented(SimConfig.action,
        "What the policy commands: 'rotor', the four rotor thrusts (the paper's); 'rate', collective thrust and body "
        "rates, which the simulator's rate controller turns into rotor thrusts at every physics step (the command of a"
        " flight controller: droneracing.core.dynamics.SimConfig).")
    motor_lag: bool = documented(SimConfig.motor_lag,
        "Simulate the first-order motor lag (time constant 33 ms, the quadrotor's motor_tau).")
    drag: bool = documented(SimConfig.drag, "Simulate linear aerodynamic drag (the quadrotor's drag coefficients).")
    latency: int = documented(EnvConfig.latency,
        "Command latency in whole control periods: an action acts this many steps after it was taken.")
    randomize_mass: float = documented(0.0,
        "Dynamics randomization (not in the paper): every episode flies a quadrotor whose mass is the nominal one "
        "times U(1 - r, 1 + r), drawn at its reset; 0: the nominal mass.")
    randomize_inertia: float = documented(0.0, "... each diagonal entry of the inertia times U(1 - r, 1 + r).")
    randomize_thrust: float = documented(0.0,
        "... the rotors' thrust coefficient (their thrust at a command) times U(1 - r, 1 + r).")
    randomize_arm_length: float = documented(0.0, "... the arm length times U(1 - r, 1 + r).")
    randomize_drag: float = documented(0.0, "... each drag coefficient times U(1 - r, 1 + r) (needs drag).")
    randomize_motor_tau: float = documented(0.0, "... the motor time constant times U(1 - r, 1 + r) (needs motor_lag).")
    randomize_latency: int = documented(0,
        "... a latency of 0 to this many control periods more than the fixed latency, drawn per episode.")
    observed_actions: int = documented(EnvConfig.observed_actions,
        "Also observe the last K actions taken (not in the paper): with a command latency, the commands still in the"
        " delay line, which a flight controller knows and the state does not show.")
    obs_noise: tuple[float, ...] = documented(EnvConfig.obs_noise,
        "Standard deviations of the noise on the state the policy observes in training (the estimator's error): "
        "position (m), velocity (m/s), attitude (rad), body rates (rad/s). Evaluations observe without noise.")
    progress: float = documented(0.0,
        "Weight of the paper's path-progress reward (projection onto the segment between gates).")
    approach: float = documented(1.0,
        "Weight of the gate-approach reward (decrease of the distance to the next gate's centre).")
    approach_funnel: float = documented(1.0,
        "Factor k on the squared distance from the gate's axis in the approach reward's distance sqrt(along^2 + k "
        "off-axis^2) (not in the paper): 1 is the Euclidean distance; k > 1 pays more for lining up with the gate's "
        "axis than for closing in along it, so that gates are entered along their normal rather than obliquely.")
    body_rate: Schedule = documented(Schedule(0.001, 0.0, 10_000_000, 10_000_000),
        "Weight b of the body-rate penalty |omega|^2: the paper's, only in an initial stage (0.001 for the first 10 M "
        "environment steps, 0 after).")
    gate_scale: Schedule = documented(Schedule(1.0),
        "Factor on the training gates' side length (not in the paper): e.g. 2,1,0,40000000 starts with gates twice "
        "their size and shrinks them linearly to their true size over 40 M steps. Evaluations always use the true "
        "gates.")
    safety: float = documented(0.0, "Weight a of the safety reward.")
    d_max: float = documented(2.5, "Safety-reward threshold d_max (m).")
    crash: float = documented(0.0,
        "Weight of the paper's terminal crash reward -min((d_g / w_g)^2, 20) (off by default: a crash already costs "
        "the episode's future reward).")
    crash_penalty: Schedule = documented(Schedule(5.0),
        "Constant paid on every crash (not in the paper). Without it, crashing costs only the reward still to come, "
        "and where that is negative (right after a gate followed by a sharp turn, where the distance to the next gate "
        "grows first) clipping the frame scores better than passing. A schedule may lower it: a large penalty gets the"
        " policy through gates it would rather dive under, a smaller one then lets it take risks for speed.")
    crash_speed: Schedule = documented(Schedule(0.0),
        "Seconds of flight paid on every crash, times the speed at the crash (not in the paper): a crash at v m/s "
        "costs crash_speed * v, about what the approach reward can lose while turning away from the next gate at that "
        "speed for crash_speed seconds. A schedule may lower it, as the crash penalty, once the fast gates are passed.")
    gate_bonus: float = documented(0.0, "Constant earned on every gate passed (not in the paper).")
    init_trajectory: str = documented("",
        "Trajectory whose states also start episodes (not in the paper): 'time-optimal' plans the track's time-optimal"
        " lap when training starts (its planning time counts in the wall-clock budget), a path names a trajectory.csv "
        "(as ``droneracing plan`` or ``evaluate`` write it), '' means none. The run directory keeps the states used as"
        " init_trajectory.csv.")
    init_trajectory_prob: float = documented(0.25,
        "Share of resets that start from a state of init_trajectory (the rest as without it), while the state pool is "
        "on: until then a run is the same as without init_trajectory.")
    race_start_prob: float = documented(EnvConfig.race_start_prob,
        "Share of resets at the race start at rest, heading at gate 1 (not in the paper), drawn before the trajectory "
        "and pool starts, which share the rest in their proportions. Distributed hover starts put one in num_gates + 1"
        " there; once the pool is on, few episodes start where every evaluation does.")
    pool_prob: float = documented(0.5,
        "Probability that a reset draws from the pool of states of earlier rollouts, once enabled.")
    pool_crash_threshold: float = documented(0.5,
        "The pool is enabled while the running fraction of episodes ending in a crash is below this (episodes started "
        "hovering: pooled and trajectory starts do not count).")
    pool_hysteresis: float = documented(0.0,
        "Once on, the pool stays on until that fraction exceeds pool_crash_threshold plus this (not in the paper): a "
        "crash ratio hovering at the threshold no longer switches the pool (and the trajectory starts) on and off from"
        " one update to the next. 0: on and off at the threshold.")
    pool_success_threshold: float = documented(1.0,
        "... or while the fraction of gate encounters that are passes (passes / (passes + crashes), in episodes "
        "started hovering) is above this (1: never). With hover starts nearly every episode ends in a crash, so the "
        "crash criterion alone may never switch the pool on.")
    pool_per_gate: bool = documented(False,
        "Balance the pool over the gates (not in the paper; fixed tracks): an equal share of its states for each gate "
        "as the next one, drawn from the rollout's states before that gate; a gate the rollout did not reach keeps its"
        " earlier states. Otherwise the pool is drawn from all the rollout's states alike, so the segments flown most "
        "start the most episodes.")
    track_sampler: str = documented("fixed",
        "What each environment flies: 'fixed' (the track), 'perturbed' (the track with every gate displaced uniformly "
        "within track_level x perturb_bounds: the paper's gate randomization) or 'random' (random courses, "
        "droneracing.core.generate.random_track, of complexity track_level: the paper's universal policy); each "
        "episode draws one from a bank of track_bank redrawn every update.")
    track_level: float = documented(1.0,
        "Level in [0, 1] of the perturbed or random tracks (the curriculum's ceiling when it is on).")
    perturb_bounds: tuple[float, ...] = documented((1.0, 1.0, 0.5, 0.3),
        "Largest gate displacement [dx, dy, dz (m), dyaw (rad)] of perturbed tracks, at level 1.")
    train_bounds_scale: float = documented(1.0,
        "Factor on perturb_bounds for the tracks training draws (the bank of every update and its replayed courses), "
        "not for the validation tracks nor evaluations, which keep perturb_bounds: above 1, the test's largest "
        "displacements lie inside the training distribution, not on its boundary.")
    random_gates: int = documented(12,
        "Gates of a random course (110-150 m long, droneracing.core.generate.PrimitiveBounds).")
    twr: float = documented(0.0,
        "Thrust-to-weight ratio of the paper's quadrotor; 0: the track file's, 3.3 if it has none (6.4 on random "
        "tracks).")
    gate_size: float = documented(0.0, "Side (m) of every gate; 0: the track file's sizes (1.6 m on random tracks).")
    track_bank: int = documented(128, "Perturbed or random tracks drawn at every update; resets draw from them.")
    curriculum: bool = documented(False,
        "Random-track curriculum (paper III-C-3): the level starts at curriculum_start and moves by curriculum_step "
        "per update, up while the last rollout's crash ratio per gate encounter (crashes / (gates passed + crashes)) "
        "is below curriculum_raise_below, down while it is above curriculum_lower_above, within [0, track_level].")
    curriculum_start: float = documented(0.0, "Level of the perturbed or random tracks when the curriculum starts.")
    curriculum_step: float = documented(0.01, "Change of the level per update.")
    curriculum_raise_below: float = documented(0.1, "Crash ratio per gate encounter below which the level rises.")
    curriculum_lower_above: float = documented(0.2, "Crash ratio per gate encounter above which the level falls.")
    track_replay: float = documented(0.0,
        "Share of the track bank (at least one course, never all) whose courses, at every update, are those "
        "environments crashed on in the last rollout: one slot per environment that crashed (its last crash), so a "
        "course that crashed several fills several; slots beyond the crashes get fresh courses. Training so returns to"
        " the courses it fails on. 0: every course is fresh.")
    schedule_clock: str = documented("steps",
        "The step count the lr, crash_penalty, crash_speed and gate_scale schedules follow (not a constant lr's "
        "anneal): 'steps' (environment steps since the start) or 'full_level' (steps since the curriculum's level "
        "first reached track_level; the schedules hold their start values until then), so that a learning-rate drop, "
        "penalty rise or gate shrinking comes when the curriculum has reached full complexity, however long that takes"
        " on a track. Without the curriculum both clocks agree.")
    validation_starts: int = documented(8,
        "Fixed-track runs: held-out start states (near the track's start, droneracing.learning.report. "
        "validation_starts) whose races choose the policy a run keeps; the race from the start is the test.")
    validation_tracks: int = documented(100,
        "Unseen perturbed or random tracks (a fixed set) that every evaluation in training flies; the policy with the "
        "lowest crash ratio on them is kept (then the fastest).")
    eval_every: int = documented(20,
        "Updates between deterministic evaluations (and checkpoints) in the training loop.")
    eval_laps: int = documented(4, "Laps flown by each evaluation from the start at rest.")
    eval_max_lap_s: float = documented(20.0, "Time limit (s) per lap of an evaluation rollout.")
    policy_average: float = documented(0.0,
        "Decay per update of an exponential moving average of the policy's weights (0: none). When on, the evaluations"
        " in training, best.msgpack and last.msgpack are of the averaged weights (a plain mean of the updates so far "
        "until 1 / updates falls below 1 - decay), while the rollouts keep sampling with the latest ones; 0.99 "
        "averages over about the last 100 updates.")

    def __post_init__(self):
        for name in SCHEDULE_FIELDS:  # a number given for a schedule means a constant
            value = getattr(self, name)
            if not isinstance(value, Schedule):
                object.__setattr__(self, name, Schedule(value))

    @property
    def noise_in_rotor_modes(self) -> bool:
        """The policy's noise is drawn in the rotor thrusts' modes: rotor_modes_noise, with the rotor action
        (a 'rate' action's collective and body rates are those modes already)."""
        return self.rotor_modes_noise and self.action == "rotor"

    @property
    def randomization(self) -> Randomization | None:
        """The dynamics randomization of the config's environment; None where every range is 0."""
        ranges = {name: getattr(self, f"randomize_{name}") for name in RELATIVE}
        if not any(ranges.values()) and not self.randomize_latency:
            return None
        return Randomization(**ranges, latency=self.randomize_latency)

    @property
    def batch_size(self) -> int:
        """Transitions per update."""
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        """Updates needed for total_steps."""
        return max(1, self.total_steps // self.batch_size)


SECTIONS: dict[str, tuple[str, ...]] = {
    "ppo": ("num_envs", "num_devices", "num_steps", "num_epochs", "num_minibatches", "gamma", "gae_lambda", "clip_eps",
            "vf_coef", "ent_coef", "lr", "anneal_lr", "max_grad_norm", "hidden", "tanh_mean", "init_log_std",
            "rotor_modes_noise", "min_log_std", "reward_scale", "total_steps", "init_policy"),
    "env": ("track", "twr", "gate_size", "max_episode_steps", "gate_frame_obs", "num_gates_observed", "init",
            "bounds_margin", "init_trajectory", "init_trajectory_prob", "race_start_prob", "pool_prob",
            "pool_crash_threshold", "pool_hysteresis", "pool_success_threshold", "pool_per_gate", "track_sampler",
            "track_level", "perturb_bounds", "train_bounds_scale", "random_gates", "track_bank"),
    "dynamics": ("action", "motor_lag", "drag", "latency", "randomize_mass", "randomize_inertia", "randomize_thrust",
                 "randomize_arm_length", "randomize_drag", "randomize_motor_tau", "randomize_latency",
                 "observed_actions", "obs_noise"),
    "reward": ("progress", "approach", "approach_funnel", "body_rate", "safety", "d_max", "crash", "crash_penalty",
               "crash_speed", "gate_bonus", "gate_scale"),
    "curriculum": ("curriculum", "curriculum_start", "curriculum_step", "curriculum_raise_below",
                   "curriculum_lower_above", "track_replay", "schedule_clock"),
    "evaluation": ("validation_starts", "validation_tracks", "eval_every", "eval_laps", "eval_max_lap_s",
                   "policy_average"),
}
"""The sections of a config file and of a run's config.json, and the fields of each: PPO, the
environment (track, quadrotor, starts, track sampler), the simulated dynamics (command interface, motor
lag, drag, latency, randomization, observation noise), the reward, the curriculum, the evaluation."""

_STEPS, _WEIGHT = steps(), at_least(0, float)
RULES: dict[str, Rule] = {
    "track": Rule(str), "num_envs": at_least(1), "num_devices": at_least(0), "num_steps": at_least(1),
    "num_epochs": at_least(1), "num_minibatches": at_least(1), "gamma": unit(lo_open=True, hi_open=True),
    "gae_lambda": unit(), "clip_eps": positive(), "vf_coef": _WEIGHT, "ent_coef": _WEIGHT, "lr": positive(),
    "anneal_lr": Rule(bool), "max_grad_norm": positive(), "hidden": Rule(tuple), "tanh_mean": Rule(bool),
    "init_log_std": Rule(float), "rotor_modes_noise": Rule(bool), "min_log_std": Rule(float),
    "reward_scale": positive(),
    "total_steps": steps(1), "init_policy": Rule(str), "max_episode_steps": steps(1), "gate_frame_obs": Rule(bool),
    "num_gates_observed": at_least(1), "init": Rule(str, choices=("distributed", "start")),
    "bounds_margin": positive(), "progress": _WEIGHT, "approach": _WEIGHT, "approach_funnel": _WEIGHT,
    "body_rate": _WEIGHT,
    "gate_scale": positive(), "safety": _WEIGHT, "d_max": _WEIGHT, "crash": _WEIGHT, "crash_penalty": _WEIGHT,
    "crash_speed": _WEIGHT, "gate_bonus": _WEIGHT, "init_trajectory": Rule(str), "init_trajectory_prob": unit(),
    "race_start_prob": unit(),
    "pool_prob": unit(), "pool_crash_threshold": Rule(float), "pool_hysteresis": at_least(0, float),
    "pool_success_threshold": Rule(float),
    "pool_per_gate": Rule(bool),
    "eval_every": at_least(1), "eval_laps": at_least(1), "eval_max_lap_s": positive(),
    "policy_average": unit(hi_open=True),
    "track_sampler": Rule(str, choices=("fixed", "perturbed", "random")), "track_level": unit(),
    "perturb_bounds": Rule(list, lo=0, hi=100), "train_bounds_scale": positive(), "random_gates": at_least(2),
    "twr": at_least(0, float),
    "gate_size": at_least(0, float), "track_bank": at_least(1), "curriculum": Rule(bool),
    "curriculum_start": unit(), "curriculum_step": unit(), "curriculum_raise_below": unit(),
    "curriculum_lower_above": unit(), "track_replay": unit(hi_open=True), "validation_tracks": at_least(1),
    "validation_starts": at_least(1),
    "schedule_clock": Rule(str, choices=("steps", "full_level")),
    "action": Rule(str, choices=ACTIONS), "motor_lag": Rule(bool), "drag": Rule(bool), "latency": at_least(0),
    **{f"randomize_{name}": unit(hi_open=True) for name in RELATIVE}, "randomize_latency": at_least(0),
    "observed_actions": at_least(0),
    "obs_noise": Rule(list, lo=0, hi=100),
}
"""What each PPOConfig field may hold (every field has a rule; a schedule's start and end each)."""


def check_values(values: dict[str, Any], where: Callable[[str], str]) -> dict[str, Any]:
    """``values`` with the schedules as Schedule objects, once every value obeys its rule."""
    check_fields({k: v for k, v in values.items() if k not in SCHEDULE_FIELDS}, RULES, where)
    return {k: schedule_from_data(v, RULES[k], where(k)) if k in SCHEDULE_FIELDS else v for k, v in values.items()}


def check_config(cfg: PPOConfig, where: Callable[[str], str] = lambda name: f"config field '{name}'") -> PPOConfig:
    """``cfg`` if every field and every relation between fields is valid, else an InputError naming
    the field (``where(name)``: as an option, or a file's field), its value and what is allowed."""
    check_values({f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}, where)
    named = lambda name: f"{where(name)} ({getattr(cfg, name)})"  # noqa: E731
    if len(cfg.obs_noise) != 4:
        raise InputError(f"{named('obs_noise')} must be four numbers: position (m), velocity (m/s), attitude (rad), "
                         "body rates (rad/s)")
    for name, effect in (("randomize_drag", "drag"), ("randomize_motor_tau", "motor_lag")):
        if getattr(cfg, name) and not getattr(cfg, effect):
            raise InputError(f"{named(name)} needs {where(effect)} on (it randomizes what is not simulated)")
    if len(cfg.perturb_bounds) != 4:
        raise InputError(f"{named('perturb_bounds')} must be four numbers: dx, dy, dz (m), dyaw (rad)")
    if cfg.twr and cfg.twr <= 1.0:
        raise InputError(f"{named('twr')} must be 0 (the track's) or above 1 (the quadrotor must be able to hover)")
    if cfg.gate_size > 100.0:
        raise InputError(f"{named('gate_size')} must be 0 (the track's) or in (0, 100] m")
    if cfg.curriculum and cfg.track_sampler == "fixed":
        raise InputError(f"{named('curriculum')} needs perturbed or random tracks (option --track-sampler)")
    if cfg.pool_per_gate and cfg.track_sampler != "fixed":
        raise InputError(f"{named('pool_per_gate')} needs a fixed track (its gates are not the same on other tracks)")
    if cfg.init_trajectory and cfg.track_sampler != "fixed":
        raise InputError(f"{named('init_trajectory')} needs a fixed track (its states belong to one track)")
    if cfg.train_bounds_scale != 1.0 and cfg.track_sampler != "perturbed":
        raise InputError(f"{named('train_bounds_scale')} needs perturbed tracks (option --randomize-gates)")
    if cfg.track_replay and cfg.track_sampler == "fixed":
        raise InputError(f"{named('track_replay')} needs perturbed or random tracks (option --track-sampler)")
    if cfg.track_replay and cfg.track_bank < 2:
        raise InputError(f"{named('track_replay')} needs a track bank of at least 2 courses ({named('track_bank')})")
    if cfg.curriculum_lower_above < cfg.curriculum_raise_below:
        raise InputError(f"{named('curriculum_lower_above')} must be >= {named('curriculum_raise_below')}")
    if cfg.min_log_std.highest > cfg.init_log_std:
        raise InputError(f"{where('min_log_std')} ({cfg.min_log_std.text()}) must be <= "
                         f"{named('init_log_std')}{'' if cfg.min_log_std.constant else ' from start to end'}")
    if cfg.num_minibatches > cfg.batch_size:
        raise InputError(f"{named('num_minibatches')} must be at most the batch, num_envs x num_steps = "
                         f"{cfg.batch_size}")
    if cfg.total_steps + cfg.batch_size * max(cfg.eval_every, 1) > MAX_STEPS:
        raise InputError(f"{named('total_steps')} must leave room for one more chunk of updates below "
                         f"{MAX_STEPS} (the trainer counts steps in int32)")
    return cfg

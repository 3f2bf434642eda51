"""Static settings of PPO training: one frozen dataclass, one docstring per field."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """Everything that decides the trainer's shapes and schedule; hashable, so it can key a jit cache."""

    track: str = "split_s"
    """Built-in track name or path to a track YAML file."""
    num_envs: int = 512
    """Parallel environments (vmapped). 512 envs x 64 steps with 5 epochs of 8 minibatches learned
    fastest per wall-clock second of the settings tried on a 2-core CPU."""
    num_devices: int = 0
    """Devices the environments are split over (data-parallel PPO: each device steps num_envs /
    num_devices of them and the gradients are averaged over devices); 0: every local device, at
    most as many as divide num_envs. The ``droneracing`` command makes one CPU device per core, so
    on a 2-core CPU 0 means 2 (176,000 instead of 107,000 steps/s). Results depend on the number
    (each device draws its own noise), so a run records the number it used."""
    num_steps: int = 64
    """Control steps per environment in one rollout (batch = num_envs * num_steps)."""
    num_epochs: int = 5
    """Passes over each batch."""
    num_minibatches: int = 8
    """Minibatches per epoch."""
    gamma: float = 0.98
    """Discount factor (horizon ~50 control steps = 1 s, about one gate at racing speed). Best
    Split-S lap after 12 min on one core (128x128 networks): 7.07 s at 0.98, 7.84 s at 0.97,
    8.70 s at 0.99, 10.05 s at 0.995. On the faster AlphaPilot and AirSim (thrust-to-weight 6.4)
    use 0.99: on AlphaPilot 0.98 learned no lap in 30 min, 0.99 a crash-free 10.33 s."""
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
    """Hidden layer widths of both actor and critic MLPs. 64x64 trains 2x faster than 128x128 on a
    CPU (94,000 vs 48,000 steps/s on one core) and flew Split-S in 6.59 s after 12 min on one core,
    where 128x128 reached 7.19 s."""
    init_log_std: float = -2.0
    """Initial log standard deviation of the Gaussian policy (actions in [-1, 1]; -2: std 0.14,
    about 0.4 N at thrust-to-weight 3.3). Larger noise tumbles the drone: at -1 (std 0.37, 1.1 N
    per rotor) every episode crashed within a second and learning stalled. Both stds are for
    thrust-to-weight 3.3 and scaled by 3.3 / TWR on other quadrotors (the same noise in newtons)."""
    rotor_modes_noise: bool = True
    """Draw exploration noise independently in the collective, roll, pitch and yaw modes of the
    rotor thrusts (one std each) instead of per rotor; the actions are rotor thrusts either way."""
    min_log_std: float = -3.0
    """Floor of the policy's log standard deviation (-3: std >= 0.05; -20: none); without one the
    noise collapses within 20 M steps and with it the exploration that finds the harder gates."""
    reward_scale: float = 0.1
    """Multiplier on the reward before GAE."""
    total_steps: int = 200_000_000
    """Environment steps the schedule (learning rate, stages) is planned for (about 35 min on one
    core with the defaults)."""
    max_episode_steps: int = 500
    """Episode length in control steps before truncation (500 = 10 s at 50 Hz)."""
    gate_frame_obs: bool = True
    """Add the drone's position and velocity in the next gate's frame to the paper's observation."""
    num_gates_observed: int = 2
    """Future gates in the observation (the paper's default is two)."""
    init: str = "distributed"
    """Initial states: 'distributed' (segment centres, then the state pool) or 'start'."""
    bounds_margin: float = 5.0
    """Margin (m) around the track's bounding box beyond which the drone has crashed (time-optimal
    paths swing outside the gates' box: 2.2 m on Split-S, 1.9 m on AirSim, 5.4 m on AlphaPilot,
    whose track setting is 8)."""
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
    """Weight of the paper's terminal crash reward -min((d_g / w_g)^2, 20). Off by default: a crash
    already costs the episode's future reward, and the term, large far from the gate, taught
    policies to stay high over low gates rather than risk the ground (at weight 1, 3x slower
    early learning on Split-S)."""
    crash_penalty: float = 5.0
    """Constant paid on every crash (not in the paper). Without it, crashing costs only the reward
    still to come, and where that is negative, right after a gate that is followed by a sharp turn
    (Split-S G2, G4 and G7: the distance to the next gate grows first), clipping the frame scores
    better than passing: every Split-S episode ended in a crash. At 5 the first crash-free 4-lap
    evaluation came after 5 min (one core); at 2 the crash ratio was still 0.7 after 12 min."""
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
    """The pool is enabled while the running fraction of episodes ending in a crash is below this.
    Earlier and more pool starts did not help on average: best Split-S lap after 12 min on one core,
    seeds 0-3, at threshold 0.5 / share 0.5: 6.50 / 8.04 / 7.99 / 8.22 s; at 0.8 / 0.75: 7.67 / 6.91
    / 7.17 / 8.61 s."""
    pool_success_threshold: float = 1.0
    """... or while the fraction of gate encounters that are passes (passes / (passes + crashes))
    is above this (1: never). With hover starts nearly every episode ends in a crash, so the crash
    criterion alone may never switch the pool on."""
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
"""Settings of the built-in tracks that differ from PPOConfig's defaults, measured in the README's
training tables: the fast thrust-to-weight-6.4 tracks learn their laps at a discount of 0.99, and
AlphaPilot's time-optimal lap swings 5.4 m outside its gates' box (a crash at a 5 m margin); its
crash penalty starts at 10 (at 5 policies dive under G2, out of the 36 m/s straight, and seed 1
raced not at all in 20 min) and falls to 5 over 60-100 M steps (a constant 10 keeps them
cautious): 12.75 / 12.04 s after 30 min for seeds 0 / 1 (constant 5: 10.57 s / no race). Its
learning rate is annealed over 300 M steps instead of 200 M (a 30-min run takes 170-230 M steps and
was still improving): seed 0 reached 13.09 s at 120 M steps instead of 14.65, and 9.59 s after
30 min (227 M steps) where the 200 M schedule had stopped at 12.75 s (178 M)."""


def track_config(track: str, **overrides) -> PPOConfig:
    """PPOConfig for a track: the defaults, then the track's TRACK_SETTINGS, then ``overrides``."""
    return PPOConfig(**{"track": track, **TRACK_SETTINGS.get(track, {}), **overrides})


def config_from_dict(data: dict) -> PPOConfig:
    """PPOConfig from a JSON-loaded dict (lists become tuples; unknown keys are an error)."""
    names = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown PPO config fields: {', '.join(sorted(unknown))}")
    return PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

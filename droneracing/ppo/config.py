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
    num_steps: int = 64
    """Control steps per environment in one rollout (batch = num_envs * num_steps)."""
    num_epochs: int = 5
    """Passes over each batch."""
    num_minibatches: int = 8
    """Minibatches per epoch."""
    gamma: float = 0.995
    """Discount factor (horizon ~200 control steps = 4 s: a gate or two ahead)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_eps: float = 0.2
    """PPO ratio clip."""
    vf_coef: float = 0.5
    """Weight of the value loss."""
    ent_coef: float = 0.0
    """Weight of the entropy bonus."""
    lr: float = 3e-4
    """Adam learning rate (linearly annealed to 10% over total_steps when anneal_lr)."""
    anneal_lr: bool = True
    """Linearly anneal the learning rate over total_steps."""
    max_grad_norm: float = 0.5
    """Global gradient-norm clip."""
    hidden: tuple[int, ...] = (128, 128)
    """Hidden layer widths of both actor and critic MLPs."""
    init_log_std: float = -1.0
    """Initial log standard deviation of the Gaussian policy (actions in [-1, 1])."""
    min_log_std: float = -1.6
    """Floor of the policy's log standard deviation (-1.6: std >= 0.2; -20: none); keeps exploration from collapsing."""
    reward_scale: float = 1.0
    """Multiplier on the reward before GAE."""
    total_steps: int = 100_000_000
    """Environment steps the schedule (learning rate, stages) is planned for."""
    max_episode_steps: int = 500
    """Episode length in control steps before truncation (500 = 10 s at 50 Hz)."""
    init: str = "distributed"
    """Initial states: 'distributed' (segment centres, then the state pool) or 'start'."""
    bounds_margin: float = 5.0
    """Margin (m) around the track's bounding box beyond which the drone has crashed (time-optimal
    paths swing several metres outside the gates' box)."""
    body_rate: float = 0.001
    """Weight b of the body-rate penalty |omega|^2 in the initial stage."""
    body_rate_steps: int = 10_000_000
    """Environment steps of the initial stage with the body-rate penalty; zero weight after."""
    safety: float = 0.0
    """Weight a of the safety reward."""
    d_max: float = 2.5
    """Safety-reward threshold d_max (m)."""
    crash: float = 5.0
    """Weight of the terminal crash reward."""
    pool_prob: float = 0.5
    """Probability that a reset draws from the pool of states of earlier rollouts, once enabled."""
    pool_crash_threshold: float = 0.5
    """The pool is enabled while the running fraction of episodes ending in a crash is below this."""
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


def config_from_dict(data: dict) -> PPOConfig:
    """PPOConfig from a JSON-loaded dict (lists become tuples; unknown keys are an error)."""
    names = {f.name for f in dataclasses.fields(PPOConfig)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown PPO config fields: {', '.join(sorted(unknown))}")
    return PPOConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

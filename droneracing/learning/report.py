"""Deterministic evaluation through droneracing.evaluation.rollout, result files and the learning-curve plot."""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from droneracing.core.env import EnvConfig, EnvParams
from droneracing.core.files import provenance, write_json, write_trajectory_csv
from droneracing.core.track import Track, track_name
from droneracing.evaluation.plots import (
    plot_trajectory,  # matplotlib only when a result is written
    pyplot,
    save_figure,
)
from droneracing.evaluation.races import (
    VALIDATION_SEED,
    aggregate,
    batched_race,
    perturbed_tracks,
    race_many,
    race_steps,
    random_tracks,
)
from droneracing.evaluation.rollout import Rollout, evaluate, make_rollout, summarize
from droneracing.learning.config_file import config_to_dict
from droneracing.learning.networks import ActorCritic, make_policy
from droneracing.learning.train import Trainer


def make_evaluator(trainer: Trainer, laps: int) -> Callable:
    """``evaluate_policy(net_params, stats) -> (Rollout, summary)`` on the trainer's nominal track
    (:func:`track_evaluator` of its config, environment, parameters and network)."""
    return track_evaluator(trainer.cfg, trainer.env.cfg, trainer.env_params, trainer.model, laps)


def track_evaluator(cfg, env_cfg: EnvConfig, params: EnvParams, model: ActorCritic, laps: int) -> Callable:
    """``evaluate_policy(net_params, stats) -> (Rollout, summary)``: ``laps`` laps from the start at rest on
    ``params.track`` (also for runs trained on perturbed or random tracks: a bank is left out), within
    cfg.eval_max_lap_s a lap (and one lap more); compiled once."""
    env_cfg = dataclasses.replace(env_cfg, track_bank=False)
    max_time = cfg.eval_max_lap_s * (laps + 1)
    num_steps = int(math.ceil(max_time / env_cfg.sim.ctrl_dt))
    try:
        run = _track_program(env_cfg, model, num_steps)
    except TypeError:  # a setting that cannot be hashed: compiled for this evaluator only
        run = _track_program.__wrapped__(env_cfg, model, num_steps)

    def evaluate_policy(net_params, stats) -> tuple[Rollout, dict]:
        ro = evaluate(env_cfg, params.replace(bank=None), None, laps=laps, max_time=max_time,
                      rollout_fn=lambda p, k: run(net_params, stats, p, k))
        return ro, summarize(ro, laps)

    return evaluate_policy


@functools.lru_cache(maxsize=16)
def _track_program(env_cfg: EnvConfig, model: ActorCritic, num_steps: int) -> Callable:
    """The jitted ``run(net_params, stats, env_params, key)`` of :func:`track_evaluator`: the deterministic
    rollout of ``num_steps`` steps, one program per process for equal settings (the track is an argument)."""

    @jax.jit
    def run(net_params, stats, env_params, key):
        policy = make_policy(model, net_params, stats, deterministic=True)
        return make_rollout(env_cfg, policy, num_steps)(env_params, key)

    return run


def evaluation_tracks(cfg, track: Track, key: Array, n: int, level: float | None = None) -> Track:
    """``n`` tracks of the run's sampler (perturbations of ``track`` or random courses; cfg.track_level
    unless ``level``), batched; the same for the same key."""
    level = cfg.track_level if level is None else level
    if cfg.track_sampler == "random":
        return random_tracks(key, n, cfg.random_gates, level, float(track.size[0]))
    return perturbed_tracks(key, n, track, level, cfg.perturb_bounds)


@dataclasses.dataclass(frozen=True)
class DeterministicPolicy:
    """``policy(net_params, stats)``: the deterministic PPO policy of a network (for
    multitrack.batched_race); equal for equal networks, so that their races share one program."""

    model: ActorCritic

    def __call__(self, net_params, stats):
        return make_policy(self.model, net_params, stats, deterministic=True)


def policy_from(trainer: Trainer) -> Callable:
    """``policy_from(net_params, stats)``: the deterministic PPO policy (for multitrack.batched_race)."""
    return DeterministicPolicy(trainer.model)


def make_validator(trainer: Trainer) -> Callable:
    """``validate(net_params, stats) -> summary``: the races of cfg.validation_tracks unseen tracks of the
    run's sampler (a fixed set, from multitrack.VALIDATION_SEED), compiled once; the summary is
    :func:`droneracing.evaluation.races.aggregate`'s."""
    cfg = trainer.cfg
    tracks = evaluation_tracks(cfg, trainer.env_params.track, jax.random.PRNGKey(VALIDATION_SEED),
                               cfg.validation_tracks)
    num_steps = race_steps(tracks, cfg.eval_laps, cfg.eval_max_lap_s, trainer.env.cfg.sim.ctrl_dt)
    fn = batched_race(trainer.env.cfg, trainer.env_params, num_steps, cfg.eval_laps, policy_from(trainer))

    def validate(net_params, stats) -> dict:
        return aggregate(race_many(fn, (net_params, stats), tracks, batch=cfg.validation_tracks))

    return validate


START_NOISE_M = 0.5
"""Half-width (m) of the box around a track's start where its validation starts are drawn."""
START_NOISE_YAW = 0.3
"""Half-width (rad) of the validation starts' heading noise."""


def validation_starts(track: Track, n: int, key: Array | None = None) -> Track:
    """``n`` copies of ``track`` (batched) whose races start at rest at held-out states near its
    start: the start moved by up to START_NOISE_M along each axis (kept above 0.5 m) and turned by up
    to START_NOISE_YAW. The same for every run and evaluation (a fixed key): the policy a run keeps
    is chosen on them, never on the race from the start itself, which is the test."""
    key = jax.random.PRNGKey(VALIDATION_SEED) if key is None else key
    k_pos, k_yaw = jax.random.split(key)
    pos = track.start_pos + jax.random.uniform(k_pos, (n, 3), minval=-START_NOISE_M, maxval=START_NOISE_M)
    pos = pos.at[:, 2].set(jnp.maximum(pos[:, 2], 0.5))
    yaw = track.start_yaw + jax.random.uniform(k_yaw, (n,), minval=-START_NOISE_YAW, maxval=START_NOISE_YAW)
    copies = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), track)
    return copies.replace(start_pos=pos, start_yaw=yaw)


def make_start_validator(trainer: Trainer) -> Callable:
    """``validate(net_params, stats) -> summary`` of a fixed-track run: races of cfg.eval_laps laps
    from its cfg.validation_starts held-out starts (:func:`validation_starts`), compiled once;
    :func:`droneracing.evaluation.races.aggregate`'s summary."""
    cfg = trainer.cfg
    tracks = validation_starts(trainer.env_params.track, cfg.validation_starts)
    num_steps = race_steps(tracks, cfg.eval_laps, cfg.eval_max_lap_s, trainer.env.cfg.sim.ctrl_dt)
    env_cfg = dataclasses.replace(trainer.env.cfg, track_bank=False)
    fn = batched_race(env_cfg, trainer.env_params.replace(bank=None), num_steps, cfg.eval_laps, policy_from(trainer))

    def validate(net_params, stats) -> dict:
        return aggregate(race_many(fn, (net_params, stats), tracks, batch=cfg.validation_starts))

    return validate


def better_validation(summary: dict, best: dict | None) -> bool:
    """Lower crash ratio, then (equal crash ratio) a faster mean lap."""
    if best is None or best.get("crash_ratio") is None:
        return True
    if summary["crash_ratio"] != best["crash_ratio"]:
        return summary["crash_ratio"] < best["crash_ratio"]
    lap, best_lap = summary["mean_lap_time_s"], best.get("mean_lap_time_s")
    return lap is not None and (best_lap is None or lap < best_lap)


def write_results(out: str | Path, cfg, track: Track, rollout: Rollout, summary: dict, seed: int,
                  extra: dict | None = None) -> dict:
    """trajectory.csv, summary.json and trajectory.png in ``out``; returns the summary written."""
    out = Path(out)
    write_trajectory_csv(out / "trajectory.csv", rollout.t, rollout.states, rollout.thrusts)
    full = {"track": track_name(cfg.track), "track_arg": cfg.track, "method": "ppo", **summary,
            **provenance(seed, config_to_dict(cfg)), "observation_normalization": "running mean/var (training)",
            **(extra or {})}
    write_json(out / "summary.json", full)
    lap = f"{summary['lap_time_s']:.2f} s" if summary["lap_time_s"] else "no lap"
    plot_trajectory(track, rollout.states[:, :3], rollout.states[:, 7:10], out / "trajectory.png",
                    title=f"PPO on {cfg.track}: {lap}{' (crashed)' if summary['crashed'] else ''}")
    return full


def read_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a metrics/evals CSV as float arrays (empty cells become NaN)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return {}
    return {k: np.array([float(r[k]) if r[k] not in ("", "None") else np.nan for r in rows]) for k in rows[0]}


def plot_learning_curve(run_dir: str | Path, out: str | Path) -> None:
    """Evaluation lap time, training crash ratio and gate rate vs wall-clock time and environment steps."""
    plt = pyplot()

    run_dir = Path(run_dir)
    metrics = read_csv(run_dir / "metrics.csv") if (run_dir / "metrics.csv").exists() else {}
    evals = read_csv(run_dir / "evals.csv") if (run_dir / "evals.csv").exists() else {}
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharey="row")
    for col, (x, label, scale) in enumerate([("wall_s", "wall-clock time (min)", 1 / 60),
                                             ("steps", "env steps (M)", 1e-6)]):
        ax = axes[0, col]
        if evals and "crash_ratio" in evals:  # validation on many tracks: mean lap of the successful races
            ax.plot(evals[x] * scale, evals["lap_time_s"], "o-", ms=3, label="validation mean lap")
        elif evals:
            ok = evals["crashed"] < 0.5
            ax.plot(evals[x][ok] * scale, evals["lap_time_s"][ok], "o-", ms=3, label="eval lap (no crash)")
            ax.plot(evals[x][~ok] * scale, np.nan_to_num(evals["lap_time_s"][~ok], nan=0.0), "rx", ms=4,
                    label="eval crashed")
        if metrics:
            ax.plot(metrics[x] * scale, metrics["episode/lap_time"], lw=0.8, alpha=0.6, label="training laps")
        ax.set_ylabel("lap time (s)"), ax.legend(fontsize=8), ax.grid(alpha=0.3)
        ax2 = axes[1, col]
        if metrics:
            ax2.plot(metrics[x] * scale, metrics["episode/crash_ratio"], lw=0.8, label="crash ratio")
            if "episode/gates_per_s" in metrics:
                ax2.plot(metrics[x] * scale, metrics["episode/gates_per_s"], lw=0.8, label="gates / s per env")
        if evals and "crash_ratio" in evals:
            ax2.plot(evals[x] * scale, evals["crash_ratio"], ".-", ms=3, label="validation crash ratio")
            ax2.plot(evals[x] * scale, evals["level"], "--", lw=0.8, label="track level")
        elif evals:
            ax2.plot(evals[x] * scale, evals["gates_passed"] / 10.0, ".", ms=3, label="eval gates passed / 10")
        ax2.set_ylabel("training"), ax2.set_xlabel(label), ax2.grid(alpha=0.3), ax2.legend(fontsize=8)
    fig.suptitle(f"PPO learning curve: {run_dir.name}")
    save_figure(fig, out)

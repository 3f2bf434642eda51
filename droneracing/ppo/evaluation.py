"""Evaluate a run directory's best policy: summary.json, trajectory.csv and the plots."""

from __future__ import annotations

from pathlib import Path

import jax

from droneracing.ppo import checkpoint as ckpt
from droneracing.ppo.report import make_evaluator, plot_learning_curve, write_results
from droneracing.ppo.train import make_train


def load_run_policy(run_dir: str | Path):
    """(trainer, net_params, stats, config.json dict, policy file name) of a run's best policy (the
    fastest crash-free evaluation in training; else the last)."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ValueError(f"{run_dir}: no such run directory")
    cfg, data = ckpt.load_config(run_dir)
    source = ckpt.BEST if (run_dir / ckpt.BEST).exists() else "last.msgpack"
    if not (run_dir / source).exists():
        raise ValueError(f"{run_dir}: no trained policy yet (neither {ckpt.BEST} nor last.msgpack)")
    trainer = make_train(cfg)
    template = jax.eval_shape(trainer.init, jax.random.PRNGKey(0))
    net_params, stats = ckpt.load_policy(run_dir / source, template.net_params, template.stats)
    return trainer, net_params, stats, data, source


def evaluate_run(run_dir: str | Path, laps: int = 4) -> dict:
    """Fly the run's best policy for ``laps``; write summary.json, trajectory.csv and the plots."""
    run_dir = Path(run_dir)
    trainer, net_params, stats, data, source = load_run_policy(run_dir)
    rollout, summary = make_evaluator(trainer, laps)(net_params, stats)
    meta = ckpt.load_meta(run_dir) if (run_dir / ckpt.CHECKPOINT).exists() else {}
    extra = {"policy_file": source, "train_steps": meta.get("steps"), "train_wall_s": meta.get("wall_s"),
             "best_found_at_steps": meta.get("best_steps"), "best_found_at_wall_s": meta.get("best_wall_s")}
    full = write_results(run_dir, trainer, rollout, summary, seed=int(data.get("seed", 0)), extra=extra)
    plot_learning_curve(run_dir, run_dir / "learning_curve.png")
    return full

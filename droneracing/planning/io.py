"""Outputs of a planning run: trajectory.csv, summary.json (atomic writes) and trajectory.png."""

from __future__ import annotations

import json
import os
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from droneracing.planning.trajectory import Plan, gate_margin
from droneracing.track import Track

CSV_COLUMNS = ["t", "px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
               "f1", "f2", "f3", "f4"]


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path`` and rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp) if os.path.exists(tmp) else None
        raise


def write_trajectory_csv(path: Path, plan: Plan) -> None:
    """Rows of t, state (13) and rotor thrusts (held from the row's time to the next)."""
    table = np.concatenate([plan.times[:, None], plan.states, plan.thrusts], axis=1)
    lines = [",".join(CSV_COLUMNS)] + [",".join(f"{v:.6g}" for v in row) for row in table]
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode())


def read_trajectory_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory.csv by name."""
    data = np.genfromtxt(path, delimiter=",", names=True)
    return {name: np.asarray(data[name]) for name in data.dtype.names}


def versions() -> dict[str, str]:
    """Versions of the packages that decide the numbers."""
    out = {}
    for pkg in ("jax", "casadi", "numpy", "scipy", "droneracing"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "unknown"
    return out


def summarize(plan: Plan, track: Track, track_name: str, config: dict[str, Any], seed: int = 0) -> dict[str, Any]:
    """The summary.json record shared with RL runs (method 'ppo')."""
    margin = gate_margin(track, plan.states[:, :3], plan.gate_index)
    return {
        "track": track_name, "method": plan.method, "lap_time_s": plan.lap_time, "lap_times_s": [plan.lap_time],
        "crashed": False, "gates_passed": int(track.num_gates), "safety_margin_m": float(np.min(margin)),
        "compute_time_s": plan.compute_time_s, "solver_status": plan.solver_status, "iterations": plan.iterations,
        "max_gate_error_m": plan.max_gate_error,
        "planned_gate_error_m": [float(v) for v in plan.gate_error],
        "resim_gate_error_m": None if plan.resim_gate_error is None else [float(v) for v in plan.resim_gate_error],
        "closed": plan.closed, "config": config, "versions": versions(), "seed": seed,
    }


def write_summary(path: Path, summary: dict[str, Any]) -> None:
    """summary.json, written atomically."""
    atomic_write_bytes(path, (json.dumps(summary, indent=2, default=float) + "\n").encode())


def plot_trajectory(path: Path, plan: Plan, track: Track, title: str = "") -> None:
    """Top view and 3D view coloured by speed, gates drawn as their openings."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos, speed = plan.states[:, :3], np.linalg.norm(plan.states[:, 7:10], axis=1)
    fig = plt.figure(figsize=(12, 5.5))
    ax2, ax3 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2, projection="3d")
    sc = ax2.scatter(pos[:, 0], pos[:, 1], c=speed, s=2, cmap="viridis")
    ax3.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=speed, s=2, cmap="viridis")
    for c, r, s in zip(np.asarray(track.pos), np.asarray(track.rot), np.asarray(track.size)):
        corners = np.array([c + s / 2 * (a * r[:, 1] + b * r[:, 2]) for a, b in ((1, 1), (-1, 1), (-1, -1), (1, -1), (1, 1))])
        ax2.plot(corners[:, 0], corners[:, 1], "r-", lw=2)
        ax3.plot(corners[:, 0], corners[:, 1], corners[:, 2], "r-", lw=1.5)
    ax2.set_aspect("equal"); ax2.set_xlabel("x (m)"); ax2.set_ylabel("y (m)")
    ax3.set_xlabel("x"); ax3.set_ylabel("y"); ax3.set_zlabel("z")
    fig.colorbar(sc, ax=ax2, label="speed (m/s)")
    fig.suptitle(title or f"{plan.method}: lap {plan.lap_time:.2f} s")
    save_figure(fig, path)
    plt.close(fig)


def save_figure(fig: Any, path: Path) -> None:
    """Save a matplotlib figure as PNG atomically."""
    import io as _io
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic_write_bytes(path, buf.getvalue())

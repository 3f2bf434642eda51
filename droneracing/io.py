"""Result files shared by every method: trajectory.csv, summary.json and plots, written atomically."""

from __future__ import annotations

import json
import os
import platform
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

TRAJECTORY_COLUMNS = ["t", "px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
                      "f1", "f2", "f3", "f4"]


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write to a temporary file beside ``path`` and rename it over, so no reader sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Text version of :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode())


def versions() -> dict[str, str]:
    """Versions of the packages behind a result."""
    import casadi
    import flax
    import jax
    import optax

    from droneracing import __version__
    return {"droneracing": __version__, "python": platform.python_version(), "jax": jax.__version__,
            "flax": flax.__version__, "optax": optax.__version__, "numpy": np.__version__,
            "casadi": casadi.__version__, "device": str(jax.devices()[0].platform)}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


def write_json(path: str | Path, data: dict) -> None:
    """Atomically write a JSON file (NaN and inf become null)."""
    atomic_write_text(path, json.dumps(_jsonable(data), indent=2) + "\n")


def write_trajectory_csv(path: str | Path, t: np.ndarray, states: np.ndarray, thrusts: np.ndarray) -> None:
    """trajectory.csv: t (N,), states (N, 13) [pos, quat, vel, ang_vel], thrusts (N, 4) in newtons
    applied from each row's time to the next."""
    table = np.concatenate([np.asarray(t)[:, None], np.asarray(states), np.asarray(thrusts)], axis=1)
    lines = [",".join(TRAJECTORY_COLUMNS)] + [",".join(f"{v:.6g}" for v in row) for row in table]
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Columns of a trajectory.csv by name."""
    path = Path(path)
    header = path.read_text().split("\n", 1)[0].split(",")
    if header != TRAJECTORY_COLUMNS:
        raise ValueError(f"{path}: expected columns {','.join(TRAJECTORY_COLUMNS)}, got {','.join(header)}")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(header)}


def read_summary(path: str | Path) -> dict:
    """A summary.json, or a clear error naming the file."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no summary.json here (is it a run or plan directory?)") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"{path}: not valid JSON: {err}") from None

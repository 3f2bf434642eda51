"""Result files shared by every method: trajectory.csv, summary.json and plots, written atomically."""

from __future__ import annotations

import csv
import dataclasses
import functools
import io
import json
import os
import platform
import shlex
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Any

import jax
import numpy as np
import yaml

from droneracing.core.validation import InputError, one_line
from droneracing.core.version import __version__

TRAJECTORY_COLUMNS = ["t", "px", "py", "pz", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz",
                      "f1", "f2", "f3", "f4"]
TMP_SUFFIX = ".tmp"
"""Suffix of the temporary files behind atomic writes."""


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write to a temporary file beside ``path`` and rename it over, so no reader sees half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_SUFFIX)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the mode open() would
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # read once: setting it to read it is not safe beside threads that create files


def remove_stale_temporaries(directory: str | Path) -> list[Path]:
    """Delete the temporary files a killed writer left in ``directory``; returns them."""
    stale = sorted(Path(directory).glob(f".*{TMP_SUFFIX}"))
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def atomic_write_text(path: str | Path, text: str) -> None:
    """Text version of :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode())


def versions() -> dict[str, str]:
    """Versions of the packages behind a result (read from the installed metadata: nothing is imported)."""
    out = {"droneracing": __version__, "python": platform.python_version()}
    for name in ("jax", "jaxlib", "flax", "optax", "numpy", "scipy", "casadi"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


@functools.lru_cache(maxsize=None)
def git_state() -> dict[str, Any]:
    """{"commit", "dirty"} of the git checkout the package runs from (None for both when it is not
    one, as for an installed wheel); "dirty": tracked files differ from the commit."""
    root = Path(__file__).resolve().parents[2]  # the checkout above the droneracing package
    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None
    commit = git("rev-parse", "HEAD") if (root / ".git").exists() else None
    status = git("status", "--porcelain", "--untracked-files=no") if commit else None
    return {"commit": commit, "dirty": None if status is None else bool(status)}


def provenance(seed: int | None = None, config: Any = None) -> dict[str, Any]:
    """What a result came from: package versions, git commit (and whether the tree was dirty), the
    command line, JAX backend and device count, the seed and the resolved config (a dataclass or a
    mapping; left out when None)."""

    if dataclasses.is_dataclass(config):
        config = dataclasses.asdict(config)
    out = {"versions": versions(), "git": git_state(), "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
           "backend": jax.default_backend(),
           "device_count": jax.local_device_count(), "seed": seed}
    return out if config is None else {**out, "config": config}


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


def write_csv_rows(path: str | Path, rows: list[dict]) -> None:
    """A CSV of dict rows (columns: the union of their keys, in first-seen order; None as empty), atomically."""
    fields = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fields)
    w.writeheader()
    w.writerows({k: "" if r.get(k) is None else r[k] for k in fields} for r in rows)
    atomic_write_text(path, buf.getvalue())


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


def read_document(path: str | Path, missing: str = "no such file", error: type[Exception] = InputError,
                  mapping: str | None = None) -> Any:
    """The document of a JSON (``.json``) or YAML file, or ``error`` naming the file: ``missing`` where
    it does not exist, and where it is not valid; ``mapping``: what the document must be a mapping of
    (None: anything)."""
    path = Path(path)
    try:
        text = path.read_text()
        data = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except FileNotFoundError:
        raise error(f"{path}: {missing}") from None
    except (json.JSONDecodeError, yaml.YAMLError, UnicodeDecodeError) as err:
        kind = "JSON" if path.suffix == ".json" else "YAML or JSON"
        raise error(f"{path}: not valid {kind}: {one_line(err)}") from None
    if mapping is not None and not isinstance(data, dict):
        kind = "a JSON object" if path.suffix == ".json" else "a mapping"
        raise error(f"{path}: must hold {kind} ({mapping}), got {type(data).__name__}")
    return data


def read_summary(path: str | Path) -> dict:
    """A summary.json, or a clear error naming the file."""
    return read_document(path, "no summary.json here (is it a run or plan directory?)", mapping="a summary")


def read_config_file(path: str | Path) -> Any:
    """A config file's document (YAML or JSON), or InputError naming it."""
    return read_document(path, "no such config file (option --config)")

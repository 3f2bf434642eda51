"""Initial states taken from a trajectory: a planned lap or a recorded flight (not in the paper).

The paper's distributed initialization starts drones hovering around the path-segment centres and
later from states of the policy's own rollouts. On a track where the policy's own line leads into
a crash (a long descent flown straight at the next gate, too fast to turn for it), neither start
teaches it a different line. Drawing some starts from the states of a good trajectory, such as the
time-optimal lap of :mod:`droneracing.baselines.timeopt`, shows it states on that line, at speed,
with the gate it is heading for: the policy still learns everything by reinforcement, from
states it might never have reached by itself.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from droneracing.baselines.timeopt import plan_time_optimal
from droneracing.core.dynamics import QuadParams, QuadState
from droneracing.core.files import TRAJECTORY_COLUMNS, read_trajectory_csv, write_trajectory_csv
from droneracing.core.gates import plane_crossings
from droneracing.core.track import Track

FILE = "init_trajectory.csv"
"""Name of the copy of the trajectory kept in a run directory."""
PLANNED = "time-optimal"
"""The init_trajectory value that plans the track's time-optimal lap at the start of training."""


def next_gates(track: Track, pos: np.ndarray) -> np.ndarray:
    """(N,) index of the gate each point of a path is heading for, or -1 past an open course's end.

    A gate is passed where the path crosses its plane forwards
    (:func:`droneracing.core.gates.plane_crossings`) less than one side length from its centre along
    either axis of the opening. The first gate is the first one crossed, so a periodic lap that
    starts on gate 1's plane (just before or just after it) is labelled right either way; gates
    then follow in order.
    """
    pos = jnp.asarray(pos, jnp.float32)
    x0, x1, _, yz = jax.vmap(plane_crossings, (None, 0, 0))(track, pos[:-1], pos[1:])  # (N - 1, G, ...)
    near = jnp.max(jnp.abs(yz), axis=-1) < track.size
    crosses = np.asarray((x0 < 0.0) & (x1 >= 0.0) & near)  # (N - 1, G)
    rows, gates = np.nonzero(crosses)
    if rows.size == 0:
        raise ValueError("the trajectory passes no gate of the track")
    gate, num = int(gates[np.argmin(rows)]), track.num_gates
    labels = np.empty(len(pos), int)
    for i in range(len(pos)):
        labels[i] = gate
        if gate >= 0 and i < len(pos) - 1 and crosses[i, gate]:
            gate = (gate + 1) % num if track.closed else (gate + 1 if gate + 1 < num else -1)
    return labels


def trajectory_starts(path: str | Path, track: Track, quad: QuadParams) -> tuple[QuadState, np.ndarray]:
    """(QuadState batched over the rows, next gate per row) of a trajectory.csv, rows past the end
    of an open course left out; a ValueError naming the file if it does not fit the track."""
    path = Path(path)
    cols = read_trajectory_csv(path)
    table = np.stack([cols[c] for c in TRAJECTORY_COLUMNS], axis=1)
    if not np.all(np.isfinite(table)):
        raise ValueError(f"{path}: non-finite values in the trajectory")
    try:
        gates = next_gates(track, table[:, 1:4])
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
    keep = gates >= 0
    t = table[keep]
    quat = t[:, 4:8] / np.linalg.norm(t[:, 4:8], axis=1, keepdims=True)
    thrust = np.clip(t[:, 14:18], float(quad.thrust_min), float(quad.thrust_max))
    states = QuadState(pos=jnp.asarray(t[:, 1:4], jnp.float32), quat=jnp.asarray(quat, jnp.float32),
                       vel=jnp.asarray(t[:, 8:11], jnp.float32), ang_vel=jnp.asarray(t[:, 11:14], jnp.float32),
                       thrust=jnp.asarray(thrust, jnp.float32))
    return states, gates[keep]


def prepare(init_trajectory: str, run_dir: str | Path, track: Track, quad: QuadParams,
            reuse: bool = True) -> tuple[Path, float]:
    """The run directory's copy of the trajectory that seeds resets, made unless it is there and
    ``reuse`` (a resumed run): the file ``init_trajectory`` names copied, or for 'time-optimal'
    the track's time-optimal lap planned now. Returns (path, seconds spent making it: 0 if reused)."""
    target = Path(run_dir) / FILE
    if reuse and target.is_file():
        return target, 0.0
    t0 = time.perf_counter()
    if init_trajectory == PLANNED:
        plan = plan_time_optimal(track, quad)
        if not plan.extras.get("success", False):
            raise ValueError(f"init_trajectory: the time-optimal planner failed ({plan.solver_status})")
        write_trajectory_csv(target, plan.times, plan.states, plan.thrusts)
    else:
        source = Path(init_trajectory)
        if not source.is_file():
            raise ValueError(f"init_trajectory: no such file: {source} (give a trajectory.csv or '{PLANNED}')")
        trajectory_starts(source, track, quad)  # check it before copying
        tmp = target.with_suffix(".tmp")
        shutil.copyfile(source, tmp)
        tmp.replace(target)
    return target, time.perf_counter() - t0

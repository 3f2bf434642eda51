"""Figures a person would rather look at than read: tracks, trajectories coloured by speed.

matplotlib (Agg, no display) loads when the first figure is drawn, not when this module is imported:
training, evaluation and planning import it, and most of their work draws nothing.
"""

from __future__ import annotations

import functools
import io
from pathlib import Path

import numpy as np

from droneracing.core.files import atomic_write_bytes
from droneracing.core.track import Track


@functools.cache
def pyplot():
    """matplotlib.pyplot on the Agg backend, imported on the first call."""
    import matplotlib  # noqa: I001 -- import time: only where a figure is drawn
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _gate_corners(track: Track, i: int) -> np.ndarray:
    c, r, h = np.asarray(track.pos[i]), np.asarray(track.rot[i]), 0.5 * float(track.size[i])
    local = np.array([[0, -h, -h], [0, h, -h], [0, h, h], [0, -h, h], [0, -h, -h]])
    return c + local @ r.T


def draw_track(ax3d, ax2d, track: Track) -> None:
    """Gates as squares (3D) and segments (top view) with their numbers."""
    for i in range(track.num_gates):
        q = _gate_corners(track, i)
        ax3d.plot(q[:, 0], q[:, 1], q[:, 2], color="k", lw=1.5)
        ax2d.plot(q[:2, 0], q[:2, 1], color="k", lw=2.5)
        c = np.asarray(track.pos[i])
        ax2d.annotate(f"G{i + 1}", c[:2], textcoords="offset points", xytext=(4, 4), fontsize=8)
        ax3d.text(*c, f"G{i + 1}", fontsize=7)
    s = np.asarray(track.start_pos)
    ax2d.plot(*s[:2], "g^", ms=8, label="start")
    ax3d.scatter(*s, color="g", marker="^")


def _axes(title: str):
    plt = pyplot()
    fig = plt.figure(figsize=(13, 5.5))
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    ax2d = fig.add_subplot(1, 2, 2)
    ax2d.set_aspect("equal", adjustable="datalim")
    ax2d.set_xlabel("x (m)"), ax2d.set_ylabel("y (m)"), ax2d.set_title("top view")
    ax3d.set_xlabel("x (m)"), ax3d.set_ylabel("y (m)"), ax3d.set_zlabel("z (m)")
    fig.suptitle(title)
    return fig, ax3d, ax2d


def plot_track(track: Track, out: str | Path, title: str = "") -> None:
    """Draw a track in 3D and from above, with the polyline through the gates."""
    fig, ax3d, ax2d = _axes(title)
    draw_track(ax3d, ax2d, track)
    p = np.asarray(track.pos)
    p = np.concatenate([p, p[:1]]) if track.closed else p
    ax3d.plot(p[:, 0], p[:, 1], p[:, 2], "--", color="tab:blue", lw=0.8)
    ax2d.plot(p[:, 0], p[:, 1], "--", color="tab:blue", lw=0.8, label="gate to gate")
    ax2d.legend(loc="best", fontsize=8)
    save_figure(fig, out)


def plot_trajectory(track: Track, pos: np.ndarray, vel: np.ndarray, out: str | Path, title: str = "") -> None:
    """Trajectory coloured by speed over the track, 3D and top view (like the paper's Fig. 4)."""
    plt = pyplot()
    fig, ax3d, ax2d = _axes(title)
    draw_track(ax3d, ax2d, track)
    speed = np.linalg.norm(vel, axis=1)
    norm = plt.Normalize(speed.min(), max(speed.max(), speed.min() + 1e-6))
    ax3d.scatter(pos[:, 0], pos[:, 1], pos[:, 2], c=speed, cmap="viridis", norm=norm, s=2)
    sc = ax2d.scatter(pos[:, 0], pos[:, 1], c=speed, cmap="viridis", norm=norm, s=3)
    fig.colorbar(sc, ax=ax2d, label="speed (m/s)")
    save_figure(fig, out)


def _equal_3d(fig) -> None:
    """Equal scale on all 3D axes, so climbs look as steep as they are."""
    plt = pyplot()
    for ax in fig.axes:
        if hasattr(ax, "get_zlim"):
            lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
            span = np.maximum(lims[:, 1] - lims[:, 0], 1e-3)
            ax.set_box_aspect(tuple(span))
            # a flat track squeezes the z axis: fewer ticks keep its labels apart
            ax.zaxis.set_major_locator(plt.MaxNLocator(max(2, int(8 * span[2] / span[:2].max()))))


def save_figure(fig, out: str | Path) -> None:
    """Write a figure atomically (format from the suffix of ``out``) and close it."""
    plt = pyplot()

    _equal_3d(fig)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format=Path(out).suffix.lstrip(".") or "png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())




def _top_gates(ax, track: Track, color: str = "k", lw: float = 2.0, alpha: float = 1.0) -> None:
    for i in range(int(track.num_gates)):
        q = _gate_corners(track, i)
        ax.plot(q[:2, 0], q[:2, 1], color=color, lw=lw, alpha=alpha)


def plot_perturbed(nominal: Track, tracks: list[Track], traces: list[tuple], out: str | Path, title: str = "") -> None:
    """Top view of many races on perturbed versions of one track over its nominal gates (the paper's
    perturbation figure): each race's path coloured by speed, each perturbed gate in grey."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 7))
    speeds = np.concatenate([s[live] for _, s, live in traces]) if traces else np.zeros(1)
    norm = plt.Normalize(float(speeds.min()), max(float(speeds.max()), float(speeds.min()) + 1e-6))
    for t in tracks:
        _top_gates(ax, t, color="0.6", lw=1.0, alpha=0.5)
    for pos, speed, live in traces:
        sc = ax.scatter(pos[live, 0], pos[live, 1], c=speed[live], cmap="viridis", norm=norm, s=0.3)
    _top_gates(ax, nominal, color="k", lw=2.5)
    if traces:
        fig.colorbar(sc, ax=ax, label="speed (m/s)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)"), ax.set_ylabel("y (m)"), ax.set_title(title)
    save_figure(fig, out)


def plot_track_grid(tracks: list[Track], traces: list[tuple], labels: list[str], out: str | Path,
                    title: str = "", cols: int = 4) -> None:
    """A grid of top views: one race per panel, its path coloured by speed over its track's gates."""
    plt = pyplot()
    n = max(len(traces), 1)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.3 * rows), squeeze=False)
    speeds = np.concatenate([s[live] for _, s, live in traces]) if traces else np.zeros(1)
    norm = plt.Normalize(float(speeds.min()), max(float(speeds.max()), float(speeds.min()) + 1e-6))
    sc = None
    for k, ax in enumerate(axes.flat):
        ax.set_axis_off()
        if k >= len(traces):
            continue
        pos, speed, live = traces[k]
        _top_gates(ax, tracks[k])
        s = np.asarray(tracks[k].start_pos)
        ax.plot(s[0], s[1], "g^", ms=5)
        sc = ax.scatter(pos[live, 0], pos[live, 1], c=speed[live], cmap="viridis", norm=norm, s=0.5)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(labels[k], fontsize=8)
    if sc is not None:
        fig.colorbar(sc, ax=axes, label="speed (m/s)", shrink=0.6)
    fig.suptitle(title)

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(out).suffix.lstrip(".") or "png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())

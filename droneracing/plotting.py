"""Figures a person would rather look at than read: tracks, trajectories coloured by speed."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from droneracing.track import Track  # noqa: E402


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
    for ax in fig.axes:
        if hasattr(ax, "get_zlim"):
            lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
            span = np.maximum(lims[:, 1] - lims[:, 0], 1e-3)
            ax.set_box_aspect(tuple(span))
            # a flat track squeezes the z axis: fewer ticks keep its labels apart
            ax.zaxis.set_major_locator(plt.MaxNLocator(max(2, int(8 * span[2] / span[:2].max()))))


def save_figure(fig, out: str | Path) -> None:
    """Write a figure atomically (format from the suffix of ``out``) and close it."""
    import io

    from droneracing.io import atomic_write_bytes
    _equal_3d(fig)
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format=Path(out).suffix.lstrip(".") or "png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())



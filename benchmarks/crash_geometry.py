"""Where a universal policy crashes: crash rates per gate encounter against the geometry of the
course around that gate, from a `droneracing evaluate RUN --random-tracks N` directory.

The courses are drawn again from the evaluation's own seed, level and gate count (the same
courses, as `evaluate` drew them). Every gate a race reached is one encounter: passed, or the
gate the race crashed on its way to (gates_passed is its index). For each encounter: the length
of the leg into the gate and of the leg before, the climb angle of the leg into it, the turn of
the travel heading at the gate before and at this one, the angle between the gate's normal and
the leg into it, and the gate's height. Printed and written: crashes per 1000 encounters in each
fifth of every feature, and the mean of each feature over crashes and over passes.

    python benchmarks/crash_geometry.py runs/universal/eval_random_1000_seed1 --out benchmarks/results/x.json
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from droneracing.core.files import provenance, write_json
from droneracing.core.validation import InputError, one_line

FEATURES = ("leg_m", "leg_before_m", "climb_deg", "turn_before_deg", "turn_deg", "gate_yaw_off_deg", "height_m")


def _angle(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def encounters(pos: np.ndarray, rot: np.ndarray, start: np.ndarray, passed: int, crashed: bool) -> list[list[float]]:
    """Feature rows (FEATURES order) of the gates one open course's race reached."""
    pts = np.concatenate([start[None], pos])
    leg = np.diff(pts, axis=0)  # leg[g]: into gate g
    heading = np.arctan2(leg[:, 1], leg[:, 0])
    rows = []
    for g in range(min(passed + int(crashed), len(pos))):
        length = float(np.linalg.norm(leg[g]))
        out = heading[g + 1] if g + 1 < len(pos) else heading[g]
        normal = rot[g][:, 0]
        rows.append([length, float(np.linalg.norm(leg[g - 1])) if g else 0.0,
                     float(np.degrees(np.arcsin(leg[g][2] / length))),
                     float(np.degrees(abs(_angle(heading[g] - heading[g - 1])))) if g else 0.0,
                     float(np.degrees(abs(_angle(out - heading[g])))),
                     float(np.degrees(abs(_angle(np.arctan2(normal[1], normal[0]) - heading[g])))), float(pos[g][2])])
    return rows


def analyse(eval_dir: Path) -> dict:
    """Crash rates by course geometry of one many-track evaluation of random courses."""
    import jax

    from droneracing.evaluation import races as mt
    path = eval_dir / "summary.json"
    if not path.is_file():
        raise InputError(f"{path}: not found (give a directory written by "
                         f"`droneracing evaluate RUN --random-tracks N`)")
    s = json.loads(path.read_text())
    cfg = s.get("config", {})
    if not cfg.get("random_tracks"):
        raise InputError(f"{path}: not an evaluation on random courses "
                         f"(config.random_tracks is {cfg.get('random_tracks')})")
    env = cfg["train_config"]["env"]
    tracks = mt.random_tracks(jax.random.PRNGKey(int(s["seed"])), int(cfg["random_tracks"]), int(env["random_gates"]),
                              float(cfg["level"]), float(env["gate_size"] or 1.6))
    pos, rot, start = (np.asarray(x) for x in (tracks.pos, tracks.rot, tracks.start_pos))
    with open(eval_dir / "tracks.csv", newline="") as f:
        races = list(csv.DictReader(f))
    X, crash = [], []
    for i, r in enumerate(races):
        passed, crashed = int(r["gates_passed"]), r["crashed"] == "True"
        rows = encounters(pos[i], rot[i], start[i], passed, crashed)
        X += rows
        crash += [crashed and g == passed for g in range(len(rows))]
    X, crash = np.asarray(X), np.asarray(crash)
    out = {"evaluation": str(eval_dir), "races": len(races), "crashes": int(crash.sum()), "encounters": len(crash),
           "features": {}}
    for j, name in enumerate(FEATURES):
        edges = np.quantile(X[:, j], np.linspace(0, 1, 6))
        bins = np.clip(np.searchsorted(edges, X[:, j], side="right") - 1, 0, 4)
        out["features"][name] = {
            "crash_mean": float(X[crash, j].mean()) if crash.any() else None, "pass_mean": float(X[~crash, j].mean()),
            "fifths": [{"from": float(edges[k]), "to": float(edges[k + 1]), "encounters": int((bins == k).sum()),
                        "crashes": int(crash[bins == k].sum()),
                        "per_1000": 1000.0 * float(crash[bins == k].mean()) if (bins == k).any() else None}
                       for k in range(5)]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("eval_dir", help="RUN/eval_random_N_seedS, written by `droneracing evaluate RUN --random-tracks N`")
    p.add_argument("--out", default=None, help="JSON to write [EVAL_DIR/crash_geometry.json]")
    args = p.parse_args(argv)
    try:
        result = analyse(Path(args.eval_dir))
    except InputError as err:
        print(f"crash_geometry: error: {one_line(err)}", file=sys.stderr)
        return 2
    print(f"{result['crashes']} crashes in {result['encounters']} gate encounters of {result['races']} races; "
          "crashes per 1000 encounters by fifth of each feature:")
    for name, f in result["features"].items():
        cells = "  ".join(f"[{b['from']:.1f}, {b['to']:.1f}] {b['per_1000']:.1f}" for b in f["fifths"])
        print(f"  {name:17s} {cells}")
    out = Path(args.out) if args.out else Path(args.eval_dir) / "crash_geometry.json"
    write_json(out, {**result, **provenance(None, {"eval_dir": args.eval_dir})})
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

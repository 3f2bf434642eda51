"""A table's training runs: where each run and seed lives, training or resuming it, racing it once
(an evaluation already on disk for the same checkpoint and tracks is read, not raced again), and
its figures over seeds."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Mapping

import numpy as np

from droneracing.core.files import atomic_write_text, provenance, read_summary, write_json
from droneracing.core.validation import InputError
from droneracing.evaluation.races import crash_places
from droneracing.learning import checkpoint as ckpt
from droneracing.learning.config_file import config_to_dict
from droneracing.learning.request import TrainRequest, request_command, train
from droneracing.runs.evaluation import evaluate_many, evaluate_run, many_tracks_options

RunOptions = Mapping[str, Any]
"""How a table trains one of its runs: config fields (``{"safety": 0.1, "curriculum": True}``), the
``track`` and the shortcuts ``random_tracks`` and ``randomize_gates`` of
:class:`~droneracing.learning.request.TrainRequest`; a field's value may be a :class:`PolicyOf`."""
_REQUEST_KEYS = ("track", "random_tracks", "randomize_gates")


@dataclass(frozen=True)
class PolicyOf:
    """A config field's value that names the ``policy`` file (last.msgpack: where training stopped) of
    another run of the same table and seed, ``name`` trained with ``options`` ((key, value) pairs of
    :data:`RunOptions`): a run that starts from it (``init_policy``) has that run trained first."""

    name: str
    options: tuple[tuple[str, Any], ...]
    policy: str = "last.msgpack"

    def path(self, runs: Path, seed: int) -> Path:
        return seed_run(runs, self.name, seed) / self.policy


def resolved(options: RunOptions, runs: Path, seed: int) -> dict[str, Any]:
    """``options`` with every :class:`PolicyOf` replaced by its file's path for ``seed``."""
    return {k: str(v.path(runs, seed)) if isinstance(v, PolicyOf) else v for k, v in options.items()}


def with_dependencies(table_runs: dict[str, RunOptions]) -> dict[str, RunOptions]:
    """``table_runs`` (run name -> options) with the runs their :class:`PolicyOf` options name before
    them, each once."""
    out: dict[str, RunOptions] = {}
    for name, options in table_runs.items():
        for o in options.values():
            if isinstance(o, PolicyOf):
                out.update({k: v for k, v in with_dependencies({o.name: dict(o.options)}).items() if k not in out})
        out.setdefault(name, options)
    return out


def train_request(run: Path, options: RunOptions, minutes: float | None = None, seed: int = 0,
                  config: str | None = None, steps: int | None = None, resume: bool = False,
                  quiet: bool = False) -> TrainRequest:
    """The request that trains run directory ``run`` with ``options`` (resolved: no :class:`PolicyOf`)."""
    fields = {k: v for k, v in options.items() if k not in _REQUEST_KEYS}
    return TrainRequest(out=run, track=options.get("track"), fields=fields, config=config, minutes=minutes,
                        steps=steps, seed=seed, resume=resume, quiet=quiet,
                        random_tracks=bool(options.get("random_tracks", False)),
                        randomize_gates=options.get("randomize_gates"))


@dataclass(frozen=True)
class TableSpec:
    """What a table is made of: its runs directory and output directory; whether to ``train`` the
    runs first (within ``minutes`` each, or to their total_steps; with ``config``, ``quiet``); the
    training seeds ``seed`` ... ``seed + seeds - 1``; ``samples`` test tracks per row, seeded by
    ``seed`` + 1 for every training seed; and which policy of each run races (``policy``: best, the
    one its validation kept, or last)."""

    runs: Path
    out: Path
    minutes: float | None = None
    seed: int = 0
    seeds: int = 1
    samples: int = 1000
    train: bool = False
    quiet: bool = False
    config: str | None = None
    policy: str = "best"

    @property
    def keys(self) -> range:
        return range(self.seed, self.seed + self.seeds)

    @property
    def test_seed(self) -> int:
        return self.seed + 1

    def run(self, name: str, seed: int, options: RunOptions) -> Path:
        """The directory of run ``name`` of ``seed``, trained (or resumed) first where ``train``, after
        the runs whose policies its options name (:class:`PolicyOf`) where it has not started yet."""
        run = seed_run(self.runs, name, seed)
        if self.train and not has_policy(run):
            for o in options.values():
                if isinstance(o, PolicyOf):
                    self.run(o.name, seed, dict(o.options))
        if self.train:
            train_run(run, resolved(options, self.runs, seed), self.minutes, seed, self.quiet, self.config)
        return run

    def raced(self, run: Path) -> dict:
        """:func:`raced_run` of the table's policy."""
        return raced_run(run, self.policy)

    def raced_many(self, run: Path, name: str, **tracks) -> dict:
        """:func:`raced_many` of the table's policy on its test tracks, into ``out``/eval_<name> (with
        _last for the last policy)."""
        where = self.out / (f"eval_{name}" + ("_last" if self.policy == "last" else ""))
        return raced_many(run, where, policy=self.policy, seed=self.test_seed, **tracks)

    def run_rows(self, table_runs: dict[str, RunOptions]) -> list[dict]:
        """:func:`run_rows` of the table's seeds, the runs that others start from included."""
        return run_rows(self.runs, with_dependencies(table_runs), self.keys, self.minutes, self.config)

    def provenance(self, **extra) -> dict:
        """The result's provenance: seed, the table's settings and ``extra``, config, versions, commit."""
        return provenance(self.seed, {"minutes": self.minutes, "samples": self.samples, "seeds": self.seeds,
                                      "policy": self.policy, **extra})


def run_command(run: Path, options: RunOptions, minutes: float | None, seed: int, config: str | None = None,
                steps: int | None = None) -> str:
    """The commands that trained the run (config.json's ``commands``, joined by '; '), else the one
    ``--train`` would run."""
    try:
        made = json.loads((run / "config.json").read_text()).get("commands")
    except (OSError, ValueError, AttributeError):
        made = None
    if made:
        return "; ".join(made)
    return request_command(train_request(run, options, minutes, seed, config, None if minutes else steps))


def train_run(run: Path, options: RunOptions, minutes: float | None, seed: int, quiet: bool, config: str | None,
              steps: int | None = None) -> None:
    """Train (or resume) one run until it has spent ``minutes``, or (None) its config's total_steps
    (``steps`` for a new run: its step budget and total)."""
    meta = ckpt.load_meta(run) if has_policy(run) else {}
    budget_steps, budget_minutes = None, None
    if minutes is None:
        budget_steps = steps if steps and not meta else None  # a resume runs on to its total
        if meta and meta.get("steps", 0) >= ckpt.load_config(run)[0].total_steps:
            return
    else:
        done = meta.get("wall_s", 0.0)
        if done >= 60 * minutes - 1:
            return
        budget_minutes = minutes - done / 60
    train(train_request(run, options, budget_minutes, seed, config, budget_steps, resume=has_policy(run),
                        quiet=quiet))  # Ctrl-C raises KeyboardInterrupt through here: the table waits for a rerun


def has_policy(run: Path) -> bool:
    """Whether a run has a checkpoint (a run killed before its first one has only config.json)."""
    return (run / ckpt.CHECKPOINT).exists()


def need_run(run: Path) -> Path:
    """``run``, if it is trained; else InputError naming it."""
    if not has_policy(run):
        raise InputError(f"{run}: no trained run there; give --train to train it (or --runs DIR where the runs are, "
                         "or fewer --seeds)")
    return run


def seed_run(runs: Path, name: str, seed: int) -> Path:
    """The directory of a table's run ``name`` trained with ``seed``."""
    return runs / name / f"seed{seed}"


def over_seeds(values: list, higher_is_worse: bool = True) -> dict:
    """The median, best and worst of one figure over seeds, and the figures themselves; None (a seed
    without the figure: a crashed race has no lap) counts as worse than any value, and a median that
    falls on one is None."""
    missing = math.inf if higher_is_worse else -math.inf
    ranked = sorted(values, key=lambda v: missing if v is None else v, reverse=not higher_is_worse)
    if not ranked:
        return {"median": None, "best": None, "worst": None, "seeds": []}
    n = len(ranked)
    mid = ranked[(n - 1) // 2: n // 2 + 1]
    return {"median": None if any(v is None for v in mid) else sum(mid) / len(mid), "best": ranked[0],
            "worst": ranked[-1], "seeds": list(values)}


def spread(name: str, values: list, higher_is_worse: bool = True) -> dict:
    """``name``: the median of the seeds' figures, ``name_worst``: the worst, ``name_seeds``: each seed's."""
    s = over_seeds(values, higher_is_worse)
    return {name: s["median"], f"{name}_worst": s["worst"], f"{name}_seeds": s["seeds"]}


def seeds_cell(values: list, fmt: str) -> str:
    """A table cell of a figure over seeds: the median, then each seed's in brackets where there are several."""
    def one(v):
        return "-" if v is None else format(v, fmt)
    median = one(over_seeds(values)["median"])
    return median if len(values) < 2 else f"{median} ({' / '.join(one(v) for v in values)})"


def seeds_text(seeds: range) -> str:
    """'seed 0' or 'seeds 0, 1, 2'."""
    return ("seed " if len(seeds) == 1 else "seeds ") + ", ".join(map(str, seeds))


def run_rows(runs: Path, table_runs: dict[str, RunOptions], seeds: range, minutes: float | None,
             config: str | None) -> list[dict]:
    """One row per run and seed: where it is, the command that made it (or would), the commit it was
    trained on and its steps and minutes (none where it is not trained)."""
    rows = []
    for name, options in table_runs.items():
        for k in seeds:
            run = seed_run(runs, name, k)
            row = {"run": name, "seed": k, "dir": str(run), "trained": has_policy(run),
                   "command": run_command(run, resolved(options, runs, k), minutes, k, config)}
            if row["trained"]:
                row.update({"git": trained_on(run), **trained_figures(run)})
            rows.append(row)
    return rows


def runs_lines(rows: list[dict]) -> list[str]:
    """The markdown of :func:`run_rows`."""
    lines = ["| run | seed | trained (min, M steps) | commit | command |", "|---|---|---|---|---|"]
    for r in rows:
        if not r["trained"]:
            lines.append(f"| {r['run']} | {r['seed']} | not trained | | `{r['command']}` |")
            continue
        steps = f"{r['train_steps'] / 1e6:.1f}" if r["train_steps"] else "-"
        commit = ((r.get("git") or {}).get("commit") or "")[:7]
        lines.append(f"| {r['run']} | {r['seed']} | {r['train_minutes']:g}, {steps} | {commit} | `{r['command']}` |")
    return lines


def trained_figures(run: Path) -> dict:
    meta = ckpt.load_meta(run) if has_policy(run) else {}
    return {"train_steps": meta.get("steps"), "train_minutes": round(meta.get("wall_s", 0.0) / 60, 2),
            "best_found_at_steps": meta.get("best_steps")}


RACE_LAPS = 4
"""Laps of a run's race on its own track (its nominal lap), from the start at rest."""


def raced_run(run: Path, policy: str = "best") -> dict:
    """The 4-lap evaluation of a run's ``policy`` (best or last) on its own track: its summary.json
    (``evaluate``'s, in the run directory for the best policy, in its eval_last/ for the last) when
    it is of the run's last checkpoint, else evaluated again."""
    steps = ckpt.load_meta(run).get("steps") if has_policy(run) else None
    where = run if policy == "best" else run / "eval_last"
    kept = (None, ckpt.BEST if (run / ckpt.BEST).exists() else ckpt.LAST) if policy == "best" else (ckpt.LAST,)
    if (where / "summary.json").exists():
        s = read_summary(where / "summary.json")
        if s.get("train_steps") == steps and s.get("laps_requested") == RACE_LAPS and s.get("policy_file") in kept:
            return s
    return evaluate_run(run, RACE_LAPS, policy)


def raced_many(run: Path, out: Path, policy: str = "best", **options) -> dict:
    """``evaluate_many(run, out=out, policy=policy, **options)`` (tracks, level, samples, seed): the
    summary.json already in ``out`` when it is of the same policy of the run's last checkpoint and
    the same tracks (so tables sharing a run and an output directory race it once), else evaluated again."""
    if (out / "summary.json").exists() and has_policy(run):
        s = read_summary(out / "summary.json")
        tracks = {k: v for k, v in options.items() if k != "seed"}
        cfg = s.get("config", {})
        same_run = cfg.get("train_config") == json.loads(json.dumps(config_to_dict(ckpt.load_config(run)[0])))
        if (s.get("train_steps") == ckpt.load_meta(run).get("steps")
                and s.get("policy_file") == (ckpt.BEST if policy == "best" else ckpt.LAST)
                and s.get("seed") == options.get("seed", 1) and same_run
                and all(cfg.get(k) == v for k, v in many_tracks_options(**tracks).items())):
            return s
    return evaluate_many(run, out=out, policy=policy, **options)


def nominal_lap(summary: dict) -> float | None:
    """The mean flying lap of a race on a run's own track; None where it crashed."""
    return None if summary["crashed"] else summary["lap_time_s"]


def crash_kinds(summaries: list[dict]) -> dict[str, int]:
    """Crashes by kind, summed over many-track summaries (seeds)."""
    kinds: dict[str, int] = {}
    for s in summaries:
        for kind, n in s["crash_kinds"].items():
            kinds[kind] = kinds.get(kind, 0) + n
    return kinds


def first_lap_per_1000(summary: dict) -> float:
    """Crashes per 1000 races before the first gate's second pass (a one-lap race from rest) of a
    many-track summary: its ``first_lap_crashes``, or from its races where an older summary lacks it."""
    n = summary.get("first_lap_crashes")
    if n is None:


        races = summary["races"]
        result = SimpleNamespace(crashed=np.array([r["crashed"] for r in races], bool),
                                 gates_passed=np.array([r["gates_passed"] for r in races]))
        n = crash_places(result, np.array([r["gates"] for r in races]))["first_lap_crashes"]
    return 1000.0 * n / summary["tracks"]


def trained_on(run: Path) -> dict | None:
    """The git state a run was started on (the first of config.json's ``trained_on``; its ``git``, the
    last training's, in runs written before that list)."""
    data = ckpt.load_config(run)[1]
    first = (data.get("trained_on") or [None])[0]
    return {k: v for k, v in first.items() if k != "from_steps"} if isinstance(first, dict) else data.get("git")


def write_table(out: Path, name: str, data: dict, lines: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / f"{name}.json", data)
    atomic_write_text(out / f"{name}.md", "\n".join(lines) + "\n")

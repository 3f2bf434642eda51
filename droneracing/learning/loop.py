"""The host-side training loop: jitted chunks of updates, with evaluation, logging and checkpoints between."""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import shutil
import threading
import time
from pathlib import Path

import jax
import numpy as np
from filelock import FileLock, Timeout
from tqdm import tqdm

from droneracing.core.files import atomic_write_text, git_state, remove_stale_temporaries, write_json
from droneracing.core.track import track_to_yaml
from droneracing.core.validation import MAX_STEPS, SEED, InputError, check, positive
from droneracing.core.validation import steps as steps_rule
from droneracing.learning import checkpoint as ckpt
from droneracing.learning import starts
from droneracing.learning.config import PPOConfig, check_config
from droneracing.learning.parallel import make_chunk, place, resolve_devices
from droneracing.learning.report import better_validation, make_evaluator, make_start_validator, make_validator
from droneracing.learning.run_files import RUN_QUAD, RUN_TRACK, quad_to_dict, run_track_and_quad
from droneracing.learning.train import TrainState, full_steps_for, make_train, policy_weights

TRACK_COPY = RUN_TRACK
LOCK = ".lock"
"""The file a training process locks in its run directory while it writes there (filelock)."""
"""The run directory's copy of the track it trained on (not written for random tracks)."""
SNAPSHOTS = "snapshots"
"""The run directory's folder of copies of itself at chosen step counts (:func:`keep_snapshot`)."""
EVAL_FIELDS = ["wall_s", "steps", "lap_time_s", "crashed", "gates_passed", "laps_completed", "validation_crash_ratio",
               "validation_lap_time_s", "best_lap_time_s"]
VALIDATION_FIELDS = ["wall_s", "steps", "crash_ratio", "success_rate", "lap_time_s", "gates_passed", "min_margin_m",
                     "level", "best_crash_ratio"]
"""evals.csv columns of runs on perturbed or random tracks (validation on cfg.validation_tracks tracks)."""


class CsvLog:
    """Append-only CSV with a header fixed by the first row written."""

    def __init__(self, path: Path, fields: list[str] | None = None):
        self.path, self.fields, self.given = path, fields, fields
        if path.exists() and path.stat().st_size:
            with open(path, newline="") as f:
                self.fields = next(csv.reader(f))

    def _widen(self, added: list[str]) -> None:
        _widen_rows(self.path, self.fields, added)
        self.fields = self.fields + added

    def keep_until(self, steps: int) -> None:
        """Drop the rows logged after ``steps`` environment steps, and a last line cut short by a kill."""
        if not self.path.exists():
            return
        text = self.path.read_text()
        whole = text[: text.rfind("\n") + 1]  # a line without its newline was cut short
        lines = whole.splitlines()
        if not lines:  # not even the header is whole
            self.path.unlink()
            self.fields = self.given
            return
        col = self.fields.index("steps")
        rows = [r for r in csv.reader(lines[1:]) if len(r) == len(self.fields)]
        keep = [r for r in rows if _is_int(r[col]) and int(r[col]) <= steps]
        if whole != text or len(keep) < len(lines) - 1:
            out = io.StringIO()
            csv.writer(out).writerows([self.fields, *keep])
            atomic_write_text(self.path, out.getvalue())

    def write(self, row: dict) -> None:
        new = self.fields is None or not self.path.exists()
        self.fields = self.fields or list(row)
        added = [k for k in row if k not in self.fields]
        if added and not new:  # a column this run adds (a resumed run of newer code): the file gets it
            self._widen(added)
        elif added:
            self.fields = self.fields + added
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow({k: "" if row.get(k) is None else row[k] for k in self.fields})


def _widen_rows(path: Path, fields: list[str], added: list[str]) -> None:
    """Rewrite the CSV at ``path`` (header ``fields``) with ``added`` columns, empty in its rows."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))[1:]
    out = io.StringIO()
    csv.writer(out).writerows([fields + added, *[r + [""] * len(added) for r in rows]])
    atomic_write_text(path, out.getvalue())


def _is_int(text: str) -> bool:
    try:
        int(text)
    except ValueError:
        return False
    return True


LAST_OF_CHUNK = ("tracks/full_level_steps",)
"""Metrics that are a state, not a rate: a chunk's row holds the value of its last update."""


def _chunk_means(metrics: dict) -> dict[str, float]:
    """Means over the updates of a chunk (NaN-aware, for lap times of rollouts without a lap), except
    LAST_OF_CHUNK, the last update's value."""
    out = {}
    for k, v in jax.device_get(metrics).items():
        v = np.asarray(v, float)
        if k in LAST_OF_CHUNK:
            out[k] = float(v.reshape(-1)[-1])
        else:
            out[k] = float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")
    return out


def _progress(total: float, initial: float, unit: str, quiet: bool):
    return tqdm(total=total, initial=initial, unit=unit, disable=quiet, dynamic_ncols=True,
                bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} {unit} [{elapsed}<{remaining}{postfix}]")


def extra_terms_record(extra_terms: dict) -> dict:
    """What config.json keeps of the user's reward terms (code, not config): each term's function, by
    module and name, and its weight."""
    return {name: {"function": f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}",
                   "weight": float(weight)} for name, (fn, weight) in extra_terms.items()}


def run_training(cfg: PPOConfig, out: str | Path, seed: int = 0, minutes: float | None = None,
                 steps: int | None = None, resume: bool = False, quiet: bool = False,
                 extra_terms: dict | None = None, command: str | None = None,
                 snapshots: tuple[int, ...] = ()) -> dict:
    """Train until the wall-clock or step budget is spent; returns the best evaluation. Ctrl-C
    keeps the last checkpoint and raises KeyboardInterrupt on to the caller.
    ``extra_terms``: the user's reward terms, {name: (fn, weight)}, passed to make_train;
    ``command``: the command line that asked for this, added to config.json's ``commands`` (every
    command that trained the run, the first made it); ``snapshots``: step counts at which the run
    directory is also copied to ``snapshots/STEPS`` (:func:`keep_snapshot`)."""
    out = Path(out)
    cfg = check_run(cfg, out, seed, minutes, steps, resume, snapshots)
    out.mkdir(parents=True, exist_ok=True)
    lock = FileLock(out / LOCK, timeout=0)
    try:
        lock.acquire()
    except Timeout:
        raise InputError(f"{out}: another process is training this run directory (it holds {out / LOCK})") from None
    try:
        return _train(cfg, out, seed, minutes, steps, resume, quiet, extra_terms, command, snapshots)
    finally:
        lock.release()


def _train(cfg: PPOConfig, out: Path, seed: int, minutes: float | None, steps: int | None, resume: bool, quiet: bool,
           extra_terms: dict | None, command: str | None, snapshots: tuple[int, ...]) -> dict:
    """run_training's work, in a run directory it holds the lock of."""
    track, quad = run_track_and_quad(cfg, out if resume else None)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)  # left by a writer killed mid-write; the files they were for are whole
    resuming = resume and (out / ckpt.CHECKPOINT).exists()
    extra, prepare_s = {}, 0.0
    if extra_terms:
        extra["extra_reward_terms"] = extra_terms_record(extra_terms)
    if cfg.init_trajectory:
        path, prepare_s = starts.prepare(cfg.init_trajectory, out, track, quad, reuse=resuming)
        trainer, init, chunk = _programs(cfg, track, quad, starts.trajectory_starts(path, track, quad), extra_terms)
        extra.update(init_trajectory_file=path.name, init_trajectory_states=int(trainer.env_params.demo.count))
        if not quiet:
            made = f", made in {prepare_s:.1f} s" if prepare_s else ""
            print(f"starts from {extra['init_trajectory_states']} states of {path}{made}")
    else:
        trainer, init, chunk = _programs(cfg, track, quad, None, extra_terms)
    ts: TrainState = init(jax.random.PRNGKey(seed))
    if cfg.init_policy and not resuming:  # a resumed run's weights come from its checkpoint
        ts = ckpt.start_from_policy(ts, cfg.init_policy, out, tanh_mean=cfg.tanh_mean)
        extra["init_policy_file"] = ckpt.INIT_POLICY
    # Planning the starting trajectory is part of the run's wall-clock time.
    meta = {"wall_s": prepare_s, "best_lap_time_s": None, "best_steps": None, "seed": seed}
    best = None  # (net_params, stats) of the best evaluation, saved with every checkpoint
    if resuming:
        ts, meta = ckpt.load_state(out, ts), ckpt.load_meta(out)
        if ckpt.load_config(out)[0].track_level != cfg.track_level:  # the full-level clock is the ceiling's
            ts = ts.replace(full_steps=full_steps_for(cfg, ts))
        best = ckpt.load_best(out, ts.net_params, ts.stats)
        if best is not None:  # best.msgpack is derived from the checkpoint: rewrite it from there
            ckpt.save_policy(out / ckpt.BEST, *best)
    ts = place(trainer, ts)
    before = ckpt.load_config(out)[1] if resuming else {}
    extra["commands"] = [*before.get("commands", []), *([command] if command else [])]
    # config.json's "git" is the tree of this (last) training; "trained_on" has one per training, first to last.
    extra["trained_on"] = [*before.get("trained_on", [before["git"]] if "git" in before else []),
                           {**git_state(), "from_steps": int(ts.steps)}]
    ckpt.save_config(out, cfg, {"seed": meta["seed"], "observation_normalization": "running",
                                "devices": [str(d) for d in jax.local_devices()[:cfg.num_devices]], **extra})
    write_json(out / RUN_QUAD, quad_to_dict(quad))
    if cfg.track_sampler != "random":  # the nominal track as flown (gate sizes and thrust-to-weight included)
        twr = 4 * float(quad.thrust_max) / (float(quad.mass) * float(quad.gravity))
        atomic_write_text(out / TRACK_COPY, track_to_yaml(track, name=Path(cfg.track).stem, exact=True,
                                                          thrust_to_weight=round(twr, 6)))  # quad.json: exact
    multi = cfg.track_sampler != "fixed"
    assess = _validation(trainer, meta) if multi else _nominal(trainer, meta)
    start_steps, wall0 = int(ts.steps), meta["wall_s"]
    # Rows logged after the checkpoint (by a run killed before its next one) are dropped: they are redone.
    metrics_log, evals_log = CsvLog(out / "metrics.csv"), CsvLog(out / "evals.csv",
                                                                 VALIDATION_FIELDS if multi else EVAL_FIELDS)
    metrics_log.keep_until(start_steps)
    evals_log.keep_until(start_steps)
    from tensorboardX import SummaryWriter  # import time (protobuf): only when a run logs
    tb = SummaryWriter(str(out / "tb"), purge_step=start_steps + 1)  # events after the checkpoint are redone
    budget_steps = start_steps + steps if steps else None
    if (budget_steps or 0) + cfg.batch_size * cfg.eval_every > MAX_STEPS:
        raise InputError(f"steps: {start_steps} done + {steps} more pass {MAX_STEPS}, the trainer's int32 count")
    budget_s = wall0 - prepare_s + minutes * 60 if minutes else None
    # The bar counts the run's steps (or seconds) from 0, so a resumed run's shows where it stands.
    bar = _progress(budget_s or budget_steps or cfg.total_steps, wall0 if budget_s else start_steps,
                    "s" if budget_s else "steps", quiet)
    t0 = time.time()
    interrupted = False
    try:
        while True:
            wall = wall0 + time.time() - t0
            done_steps = int(ts.steps)
            if snapshot_due(out, snapshots, done_steps):  # the checkpoint holds ts: the state at done_steps
                keep_snapshot(out, done_steps)
            if (budget_s and wall >= budget_s) or (budget_steps and done_steps >= budget_steps) or \
                    (not budget_s and not budget_steps and done_steps >= cfg.total_steps):
                break
            t_chunk = time.time()
            ts, metrics = chunk(ts)
            row = _chunk_means(metrics)
            n_steps = int(ts.steps)
            wall = wall0 + time.time() - t0
            steps_per_s = cfg.eval_every * cfg.batch_size / (time.time() - t_chunk)
            policy = jax.device_get((policy_weights(cfg, ts), ts.stats))
            ev, improved, status = assess(policy, n_steps, wall)
            if improved:
                best = policy
            row.update(wall_s=wall, steps=n_steps, steps_per_s=steps_per_s)
            metrics_log.write({"wall_s": wall, "steps": n_steps, **row})
            for k, v in row.items():
                if math.isfinite(v):
                    tb.add_scalar(k, v, n_steps)
            ev["level"] = float(ts.level)
            evals_log.write(ev)
            for k, v in ev.items():
                if k not in ("wall_s", "steps", "level") and isinstance(v, (int, float)) and math.isfinite(v):
                    tb.add_scalar(f"eval/{k}", v, n_steps)
            meta["wall_s"] = wall
            _save(out, ts, meta, best)
            if improved:  # after the checkpoint that records it; a resume rewrites it from there
                ckpt.save_policy(out / ckpt.BEST, *best)
            ckpt.save_policy(out / ckpt.LAST, *policy)
            done = wall if budget_s else n_steps
            bar.update(min(done, bar.total) - bar.n)  # tqdm drops its total once n passes it
            lap = row["episode/lap_time"]
            bar.set_postfix_str(f"{row['steps_per_s']:.0f} steps/s, lap {lap:.2f} s, "
                                f"crash {row['episode/crash_ratio']:.2f}, "
                                f"{status}")
    except KeyboardInterrupt:  # the last checkpoint stands: a state saved now would lack its logs and evaluation
        print(f"\ninterrupted: {out} resumes from its checkpoint at {ckpt.load_meta(out).get('steps', 0)} steps"
              if (out / ckpt.CHECKPOINT).exists() else f"\ninterrupted before the first checkpoint in {out}")
        interrupted = True
        raise  # the command line's main turns it into exit status 130; a caller stops too
    finally:
        bar.close()
        _close_writer(tb, timeout_s=10.0 if interrupted else None)
    return meta


def _programs(cfg: PPOConfig, track, quad, starts_: tuple | None, extra_terms: dict | None):
    """(trainer, jitted init, jitted chunk of cfg.eval_every updates) of a run: built once per process for
    equal settings (the config, the track's and quadrotor's values, the trajectory starts' values and the
    reward terms), so that a process that trains several runs of one config traces it once. The track's name
    and the policy a run starts from are not part of the key: the trainer reads neither (the track's values
    are in the key, and the starting policy is loaded into the state after init)."""
    same = dataclasses.replace(cfg, track="", init_policy="")
    key = (same, _digest((track, quad, starts_)), tuple(sorted((extra_terms or {}).items())))
    try:
        hit = _PROGRAMS.get(key)
    except TypeError:  # a setting that cannot be hashed (a user's term weight): built for this run only
        return _build_programs(cfg, track, quad, starts_, extra_terms)
    if hit is None:
        hit = _PROGRAMS[key] = _build_programs(cfg, track, quad, starts_, extra_terms)
        while len(_PROGRAMS) > 8:
            del _PROGRAMS[next(iter(_PROGRAMS))]
    return hit


def _build_programs(cfg, track, quad, starts_, extra_terms):
    trainer = make_train(cfg, track, quad, starts_, extra_terms=extra_terms)
    return trainer, jax.jit(trainer.init), jax.jit(make_chunk(trainer, cfg.eval_every))


def _digest(tree) -> tuple:
    """A pytree's structure (its static fields included) and its leaves' shapes, types and values, as one
    hashable key."""
    leaves, treedef = jax.tree.flatten(tree)
    leaves = [np.asarray(x) for x in leaves]
    return treedef, tuple((x.shape, x.dtype.str, x.tobytes()) for x in leaves)


_PROGRAMS: dict = {}


def _close_writer(tb, timeout_s: float | None) -> None:
    """Close the TensorBoard writer; with ``timeout_s``, in a daemon thread waited on that long, so
    that a writer whose logging thread missed its stop signal (an interrupt inside one of its queue
    operations) cannot hang the process. Its events since the checkpoint are redone on resume."""
    if timeout_s is None:
        tb.close()
        return
    closer = threading.Thread(target=tb.close, daemon=True)
    closer.start()
    closer.join(timeout_s)


def _nominal(trainer, meta: dict):
    """assess(policy, steps, wall) -> (evals.csv row, improved, status text) of a fixed-track run: the
    policy kept is chosen on races from held-out starts (report.validation_starts: the lowest crash
    ratio, then the fastest mean lap), never on the race from the track's start, which is the test;
    that race is flown too and logged (lap_time_s, crashed) as the learning curve."""
    evaluate_policy = make_evaluator(trainer, trainer.cfg.eval_laps)
    validate = make_start_validator(trainer)

    def assess(policy, n_steps: int, wall: float):
        _, summary = evaluate_policy(*policy)
        check = validate(*policy)
        improved = better_validation(check, meta.get("best_validation"))
        if improved:
            meta.update(best_validation={k: check[k] for k in ("crash_ratio", "success_rate", "mean_lap_time_s")},
                        best_lap_time_s=check["mean_lap_time_s"], best_steps=n_steps, best_wall_s=wall)
        ev = {"wall_s": wall, "steps": n_steps, "lap_time_s": summary["lap_time_s"],
              "crashed": int(summary["crashed"]), "gates_passed": summary["gates_passed"],
              "laps_completed": summary["laps_completed"], "validation_crash_ratio": check["crash_ratio"],
              "validation_lap_time_s": check["mean_lap_time_s"], "best_lap_time_s": meta["best_lap_time_s"]}
        status = (f"eval {summary['lap_time_s'] or float('nan'):.2f} s{'(x)' if summary['crashed'] else ''}, "
                  f"validation crash {check['crash_ratio']:.2f} lap {check['mean_lap_time_s'] or float('nan'):.2f} s")
        return ev, improved, status

    return assess


def _validation(trainer, meta: dict):
    """assess(policy, steps, wall) -> (evals.csv row, improved, status text): races on the run's fixed
    validation tracks; the lowest crash ratio (then the fastest mean lap) is the best."""
    validate = make_validator(trainer)

    def assess(policy, n_steps: int, wall: float):
        summary = validate(*policy)
        improved = better_validation(summary, meta.get("best_validation"))
        if improved:
            meta.update(best_validation={k: summary[k] for k in ("crash_ratio", "success_rate", "mean_lap_time_s")},
                        best_crash_ratio=summary["crash_ratio"], best_lap_time_s=summary["mean_lap_time_s"],
                        best_steps=n_steps, best_wall_s=wall)
        margin = summary["min_margin_m"]
        ev = {"wall_s": wall, "steps": n_steps, "crash_ratio": summary["crash_ratio"],
              "success_rate": summary["success_rate"], "lap_time_s": summary["mean_lap_time_s"],
              "gates_passed": summary["mean_gates_passed"], "min_margin_m": margin["mean"] if margin else None,
              "best_crash_ratio": meta.get("best_crash_ratio")}
        status = (f"validation crash {summary['crash_ratio']:.3f}, "
                  f"lap {summary['mean_lap_time_s'] or float('nan'):.2f} s, "
                  f"best {meta.get('best_crash_ratio'):.3f}")
        return ev, improved, status

    return assess


def _save(out: Path, ts: TrainState, meta: dict, best: tuple | None) -> None:
    """The checkpoint (state, bookkeeping and best policy in one atomic file), then checkpoint.json, a
    readable copy of the bookkeeping."""
    meta = {**meta, "steps": int(ts.steps), "updates": int(ts.update)}
    ckpt.save_state(out, ts, meta, best)
    write_json(out / "checkpoint.json", meta)


def snapshot_due(out: Path, snapshots: tuple[int, ...], steps: int) -> bool:
    """Whether the checkpoint at ``steps`` is to be kept as the snapshot of a step count in ``snapshots``:
    the first checkpoint at or past it that has none yet (on a resume past it, the checkpoint resumed from:
    a run killed while it copied, or given --snapshots only now)."""
    if not snapshots:  # no directory listing per chunk for runs that keep none
        return False
    kept = [int(p.name) for p in (out / SNAPSHOTS).glob("*") if p.name.isdigit()]
    return any(s <= steps and not any(s <= k <= steps for k in kept) for s in snapshots)


def keep_snapshot(out: Path, steps: int) -> Path:
    """A copy of the run directory as its checkpoint at ``steps`` left it, in ``out/snapshots/STEPS``
    (its TensorBoard logs and other snapshots aside): a run directory of its own, which ``--resume``
    continues, so that a copy of it can try other settings from there (a branch)."""
    dest = out / SNAPSHOTS / str(steps)
    part = dest.with_name(f".{steps}.part")  # a snapshot appears whole or not at all
    shutil.rmtree(part, ignore_errors=True)
    left_out = ("tb", SNAPSHOTS, LOCK)
    shutil.copytree(out, part, ignore=lambda d, names: [n for n in names if Path(d) == out and n in left_out])
    shutil.rmtree(dest, ignore_errors=True)
    part.rename(dest)
    return dest


def check_run(cfg: PPOConfig, out: Path, seed: int, minutes: float | None, steps: int | None,
              resume: bool, snapshots: tuple[int, ...] = ()) -> PPOConfig:
    """The config with its devices resolved, once the config, the budgets and the run directory are
    valid (InputError otherwise): nothing is written before this passes."""
    check_config(cfg)
    check(seed, SEED, "seed")
    if minutes is not None:
        check(minutes, positive(), "minutes")
    if steps is not None:
        check(steps, steps_rule(1), "steps")
    for s in snapshots:
        check(s, steps_rule(1), "snapshots")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory (the run directory to write)")
    if not resume and (out / ckpt.CHECKPOINT).exists():
        raise InputError(f"{out}: holds a training run already ({ckpt.CHECKPOINT}); resume it, or train into "
                         "another directory")
    if resume and (out / ckpt.CHECKPOINT).exists():
        ckpt.load_meta(out)  # a checkpoint that cannot be read is named now, not after the trainer is built
    return resolve_devices(cfg)

"""``droneracing reproduce table1|table2|table3|table4|table5|simreal``: the paper's tables, our figures
beside its own, and the sim-to-real table (:mod:`droneracing.experiments`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from droneracing.core.validation import SEED, InputError, at_least, check, positive
from droneracing.experiments.ablations import table4, table5
from droneracing.experiments.simreal import MPC_QUADS, SIMREAL_TRACKS, simreal
from droneracing.experiments.table1 import TABLE1_TRACKS, table1
from droneracing.experiments.table_runs import TableSpec
from droneracing.experiments.tables import OPTIMAL_COURSES, SHARED_RUNS, table2, table3


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Regenerate one of the paper's tables."""
    if args.minutes is not None:
        check(args.minutes, positive(), "option --minutes")
    check(args.seed, SEED, "option --seed")
    if args.samples is None:
        args.samples = 100 if args.table == "simreal" else 1000
    check(args.samples, at_least(1), "option --samples")
    seeds = check(args.seeds, at_least(1), "option --seeds")
    runs = Path(args.runs or f"runs/{SHARED_RUNS.get(args.table, args.table)}")
    spec = TableSpec(runs=runs, out=Path(args.out or runs), minutes=args.minutes, seed=args.seed, seeds=seeds,
                     samples=args.samples, train=args.train, quiet=args.quiet, config=args.config, policy=args.policy)
    if args.table == "table1":
        tracks = [t.strip() for t in (args.tracks or ",".join(TABLE1_TRACKS)).split(",") if t.strip()]
        unknown = [t for t in tracks if t not in TABLE1_TRACKS]
        if unknown or not tracks:
            raise InputError(f"option --tracks: {args.tracks!r}: give some of {', '.join(TABLE1_TRACKS)}, "
                             "comma-separated")
        data = table1(spec, tracks)
    elif args.table == "simreal":
        tracks = args.tracks.split(",") if args.tracks else list(SIMREAL_TRACKS)
        if not tracks or any(t not in SIMREAL_TRACKS for t in tracks):
            raise InputError(f"option --tracks: {args.tracks!r}: give some of {', '.join(SIMREAL_TRACKS)}, "
                             "comma-separated")
        data = simreal(spec, tuple(tracks), mpc_quads=check(args.mpc_quads, at_least(0), "option --mpc-quads"))
    elif args.table == "table3":
        data = table3(spec, check(args.optimal, at_least(0), "option --optimal"))
    else:
        data = {"table2": table2, "table4": table4, "table5": table5}[args.table](spec)
    print((spec.out / f"{args.table}.md").read_text())
    print(f"wrote {spec.out / (args.table + '.md')}, {spec.out / (args.table + '.json')}")
    return 0 if data else 1


def add_reproduce_parser(subparsers) -> argparse.ArgumentParser:
    """``reproduce table1|table2|table3|table4|table5 [--train] [--minutes M] [--runs DIR] [--out DIR] [--samples N]
    [--seed S] [--seeds N] [--tracks A,B] [--policy best|last]``."""
    p = subparsers.add_parser("reproduce", help="regenerate one of the paper's Tables I-V (our figures beside its own)")
    p.add_argument("table", choices=["table1", "table2", "table3", "table4", "table5", "simreal"],
                   help="a table of the paper, or simreal: policies and MPC under model mismatch (docs/sim_to_real.md)")
    p.add_argument("--train", action="store_true", help="train the table's runs that are missing or unfinished first")
    p.add_argument("--minutes", type=float, default=None,
                   help="wall-clock training budget per run, in place of the step budgets [table1: 135 M / 227 M "
                        "steps on Split-S / AlphaPilot, the recipe's 370.6 M on AirSim; table3: 60 min; table2, "
                        "table4, table5: none, each run trains to its config's total_steps]")
    p.add_argument("--runs", default=None,
                   help="directory of the table's runs [runs/<table>; table4, table5: runs/table2, whose randomized "
                        "run is a row of theirs]")
    p.add_argument("--out", default=None, help="directory for the table and its evaluations [the --runs directory]")
    p.add_argument("--samples", type=int, default=None,
                   help="test tracks per row [1000]; simreal: quadrotors per mismatch level [100]")
    p.add_argument("--mpc-quads", type=int, default=MPC_QUADS,
                   help=f"simreal: quadrotors per level the MPC flies (the first of --samples) [{MPC_QUADS}]")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the first training run of each row; test tracks use seed + 1 [0]")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="config file every run trains with (train --config); the table's options override it")
    p.add_argument("--optimal", type=int, default=OPTIMAL_COURSES,
                   help=f"table3: test courses also planned time-optimally (about 10 s each; 0: none) "
                        f"[{OPTIMAL_COURSES}]")
    p.add_argument("--seeds", type=int, default=3,
                   help="training seeds per run (seed, seed + 1, ...), each in <runs>/<run>/seed<k> [3]")
    p.add_argument("--tracks", default=None, help=f"table1: tracks [{','.join(TABLE1_TRACKS)}]; simreal: "
                                                  f"[{','.join(SIMREAL_TRACKS)}]")
    p.add_argument("--policy", choices=["best", "last"], default="best",
                   help="which policy of each run races: the one its validation kept, or the last [best]")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_with_default_minutes)
    return p


def _with_default_minutes(args: argparse.Namespace) -> int:
    if args.minutes is None:
        args.minutes = {"table3": 60.0}.get(args.table)
    return cmd_reproduce(args)


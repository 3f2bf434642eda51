"""``droneracing export RUN [--format onnx|npz|c] [--out PATH]`` (:mod:`droneracing.runs.export`)."""

from __future__ import annotations

import argparse

from droneracing.runs.run import export_run


def cmd_export(args: argparse.Namespace) -> int:
    """``droneracing export``: write the file and say where."""
    out = export_run(args.run_dir, args.format, args.out)
    print(f"wrote {out}")
    return 0


def add_export_parser(subparsers) -> argparse.ArgumentParser:
    """``export RUN [--format onnx|npz] [--out FILE]``."""
    p = subparsers.add_parser("export", help="export a run's deterministic policy (ONNX, npz or C99)")
    p.add_argument("run_dir", help="a directory written by `train`")
    # No argparse choices: a wrong format is reported in one line like every other bad input.
    p.add_argument("--format", default="onnx", help="onnx (default), npz, or c (a C99 header and source)")
    p.add_argument("--out", default=None, help="file to write (default RUN/policy.onnx or RUN/policy.npz; for c a "
                                               "directory, default RUN/policy_c)")
    p.set_defaults(func=cmd_export)
    return p

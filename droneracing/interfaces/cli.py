"""The ``droneracing`` command line: tracks, training, evaluation, planning and comparison."""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from droneracing.core.devices import split_cpu
from droneracing.core.track import builtin_tracks, get_track, track_length
from droneracing.core.validation import InputError, one_line
from droneracing.evaluation.plots import plot_track
from droneracing.interfaces.track_files import sample_track_files
from droneracing.learning.recipe import rule_markdown


def _tracks(args: argparse.Namespace) -> None:
    names = args.tracks or builtin_tracks()
    if args.twr and not args.twr > 1.0:
        raise InputError(f"option --twr must be 0 (each track's) or above 1 (the quadrotor must hover), got {args.twr}")
    if args.settings:
        print(rule_markdown(names, args.twr))
        return
    loaded = [(name, *get_track(name)) for name in names]  # a bad file fails before any output
    width = max(12, *map(len, names))
    print(f"{'name':<{width}} {'gates':>5} {'length (m)':>11} {'TWR':>5}  title")
    for name, track, meta in loaded:
        print(f"{name:<{width}} {track.num_gates:>5} {track_length(track):>11.1f} "
              f"{meta.get('thrust_to_weight', float('nan')):>5.1f}  {meta.get('title', '')}")


def _show_track(args: argparse.Namespace) -> None:
    track, meta = get_track(args.track, args.traversal_axis)
    title = f"{meta.get('title', args.track)}: {track.num_gates} gates, {track_length(track):.1f} m"
    plot_track(track, args.out, title)
    print(f"wrote {args.out}")


def _sample_tracks(args: argparse.Namespace) -> None:
    paths = sample_track_files(args.out, track=args.track, random_tracks=args.random_tracks,
                               randomize_gates=args.randomize_gates, samples=args.samples, level=args.level,
                               seed=args.seed, gates=args.gates, gate_size=args.gate_size, twr=args.twr,
                               bounds=args.perturb_bounds)
    print(f"wrote {len(paths)} track files to {args.out}")


def _numbers(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _add_track_parsers(sub) -> None:
    p = sub.add_parser("tracks", help="list the built-in tracks (or the given ones), or the training settings "
                                      "the track rule gives them")
    p.add_argument("tracks", nargs="*", metavar="TRACK",
                   help="built-in track names or track files [the built-in tracks]")
    p.add_argument("--settings", action="store_true",
                   help="print what the rule reads off each track and the training settings it gives it "
                        "(as `droneracing train` options), a Markdown table")
    p.add_argument("--twr", type=float, default=0.0,
                   help="thrust-to-weight ratio for --settings (0: each track's own, else 3.3)")
    p.set_defaults(func=_tracks)
    p = sub.add_parser("show-track", help="draw a track (3D and top view)")
    p.add_argument("track", help="built-in track name or path of a track .yaml")
    p.add_argument("--out", default="track.png", help="image file to write (default track.png)")
    p.add_argument("--traversal-axis", default="-x", choices=["x", "-x", "y", "-y"],
                   help="for Flightmare-format files: the gate-frame axis the drone flies along")
    p.set_defaults(func=_show_track)
    p = sub.add_parser("sample-tracks", help="write random or perturbed courses as track files (the ones "
                                             "`evaluate` races with the same options)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--random-tracks", type=int, default=None, metavar="N",
                      help="N random courses of complexity --level (as `evaluate --random-tracks N`)")
    what.add_argument("--randomize-gates", type=float, default=None, metavar="LEVEL",
                      help="--samples perturbations of --track at LEVEL in [0, 1] (as `evaluate --randomize-gates`)")
    p.add_argument("--track", default=None, help="built-in track or track file to perturb")
    p.add_argument("--samples", type=int, default=1000, help="perturbed tracks for --randomize-gates [1000]")
    p.add_argument("--level", type=float, default=1.0, help="complexity in [0, 1] of the random courses [1]")
    p.add_argument("--seed", type=int, default=1, help="seed of the courses (evaluate's default too) [1]")
    p.add_argument("--gates", type=int, default=None, help="gates of a random course [12]")
    p.add_argument("--gate-size", type=float, default=None, help="gate side (m) of the random courses [1.6]")
    p.add_argument("--twr", type=float, default=None,
                   help="thrust-to-weight ratio written into the random courses' files [6.4]")
    p.add_argument("--perturb-bounds", type=_numbers, default=None, metavar="DX,DY,DZ,DYAW",
                   help="largest gate displacement at level 1 (m, m, m, rad) [1,1,0.5,0.3]")
    p.add_argument("--out", required=True, help="new or empty directory for the track files")
    p.set_defaults(func=_sample_tracks)


# Command groups live beside the code they drive; each module offers add_*_parser(subparsers).
_GROUPS = [
    ("droneracing.interfaces.train_commands", ("add_train_parser", "add_evaluate_parser", "add_demo_parser")),
    ("droneracing.interfaces.plan_commands", ("add_plan_parser", "add_compare_parser")),
    ("droneracing.interfaces.replay", ("add_replay_parser",)),
    ("droneracing.interfaces.export", ("add_export_parser",)),
    ("droneracing.interfaces.reproduce", ("add_reproduce_parser",)),
]


class _Defaults(argparse.HelpFormatter):
    """Help that shows each option's real default in brackets, unless its text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        shown = not any(action.default is v for v in (None, False, argparse.SUPPRESS))  # 0 is a default to show
        if action.option_strings and shown and "default" not in text and "[" not in text:
            text += f" [{action.default}]".replace("%", "%%")
        return text


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (the option, the value, what is wrong) and exit status 2;
    sub-command parsers are of the same class."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)  # with ~50 options, a prefix is more likely a typo than a choice
        kwargs.setdefault("formatter_class", _Defaults)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = Parser(prog="droneracing", description=__doc__)
    parser.add_argument("--debug", action="store_true", help="show the full traceback of every error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_track_parsers(sub)
    for module, names in _GROUPS:
        mod = importlib.import_module(module)
        for name in names:
            getattr(mod, name)(sub)
    return parser


def _ours(err: BaseException) -> bool:
    """An error about the user's input: raised by droneracing's own code (a ValueError it raised with
    the file, option or field named) or a file that cannot be read or written; anything else is a bug
    and keeps its traceback."""
    if isinstance(err, (InputError, OSError)):
        return True
    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    return tb is not None and Path(tb.tb_frame.f_code.co_filename).resolve().is_relative_to(PACKAGE)


PACKAGE = Path(__file__).resolve().parents[1]  # the droneracing package


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``droneracing`` command."""
    split_cpu()  # one CPU device per core: training splits its envs over them
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv  # recorded by the runs it makes
    try:
        code = args.func(args)
    except (ValueError, OSError) as err:  # InputError, TrackError; unreadable or unwritable files
        if args.debug or not _ours(err):
            raise
        print(f"droneracing {args.command}: error: {one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"droneracing {args.command}: interrupted", file=sys.stderr)
        return 130
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())

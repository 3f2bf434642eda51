"""The README's commands name real options and run, its Python example runs, and the docs' links resolve."""

import re
import shlex
from pathlib import Path

import pytest

from droneracing.core.track import TRACK_DIR

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = [README, ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").glob("*.md"))]

# A tiny training budget: the options of tests/test_ppo_cli.py, so the compile cache is shared.
TINY = {"num_envs": 16, "num_steps": 8, "num_minibatches": 2, "num_epochs": 1, "hidden": (16, 16),
        "eval_every": 2, "eval_laps": 1, "eval_max_lap_s": 2.0}
TINY_ARGS = [a for k, v in TINY.items()
             for a in (f"--{k.replace('_', '-')}", ",".join(map(str, v)) if isinstance(v, tuple) else str(v))]
TINY_STEPS = 512

# A two-gate open course: the planners' quick-start commands run on it instead of Split-S.
TINY_TRACK = """name: tiny
closed: false
start: {position: [0, 0, 1.5]}
gates:
  - {name: G1, position: [4.0, 0.0, 1.5], yaw_deg: 0}
  - {name: G2, position: [8.0, 1.0, 1.5], yaw_deg: 0}
"""


def fenced(text: str, lang: str) -> list[str]:
    """Bodies of the fenced code blocks of one language."""
    return re.findall(rf"^```{lang}\n(.*?)^```", text, flags=re.S | re.M)


def commands(block: str) -> list[list[str]]:
    """argv (after the program name) of every ``droneracing`` call in a bash block, comments dropped."""
    out = []
    for line in block.splitlines():
        words = shlex.split(line, comments=True)
        start = 0
        for i, w in enumerate(words + ["&&"]):
            if w in ("&&", "||", ";", "|"):
                if words[start:i] and Path(words[start]).name == "droneracing":
                    out.append(words[start + 1:i])
                start = i + 1
    return out


def readme_blocks() -> list[list[list[str]]]:
    """The droneracing commands of each bash block of the README, per block."""
    return [commands(b) for b in fenced(README.read_text(), "bash")]


def test_every_readme_command_names_a_real_subcommand_and_its_options(capsys):
    from droneracing.interfaces.cli import build_parser
    cmds = [c for block in readme_blocks() for c in block]
    assert {c[0] for c in cmds} >= {"demo", "tracks", "show-track", "plan", "train", "evaluate", "compare"}
    for argv in cmds:
        try:
            build_parser().parse_args(argv)
        except SystemExit as exit_:
            pytest.fail(f"README command `droneracing {' '.join(argv)}` does not parse: {capsys.readouterr().err}"
                        f" (exit {exit_.code})")


def _slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces as hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_every_relative_link_in_the_docs_points_to_an_existing_file_and_heading():
    checked = 0
    for doc in DOCS:
        text = re.sub(r"^```.*?^```", "", doc.read_text(), flags=re.S | re.M)  # links in code are not links
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            file = (doc.parent / path).resolve() if path else doc
            assert file.exists(), f"{doc.relative_to(ROOT)}: link to missing {target}"
            if anchor and file.suffix == ".md":
                slugs = {_slug(h) for h in re.findall(r"^#+ (.*)$", file.read_text(), flags=re.M)}
                assert anchor in slugs, f"{doc.relative_to(ROOT)}: no heading #{anchor} in {path or doc.name}"
            checked += 1
    assert checked >= 20, checked


def _tiny(argv: list[str], track: Path) -> list[str]:
    """A README command with a tiny budget: train for TINY_STEPS steps, one lap, planners on ``track``."""
    cmd, args = argv[0], list(argv[1:])
    if cmd == "train":
        i = args.index("--minutes")
        del args[i:i + 2]
        args += ["--steps", str(TINY_STEPS), "--quiet", *TINY_ARGS]
    if cmd in ("evaluate", "plan"):
        if "--laps" in args:
            del args[args.index("--laps"):args.index("--laps") + 2]
        args += ["--laps", "1"]
    if cmd == "plan":
        args[args.index("--track") + 1] = str(track)
    return [cmd, *args]


@pytest.mark.slow
def test_quick_start_commands_run_with_tiny_budgets(tmp_path, monkeypatch):
    from droneracing.interfaces.cli import main
    quick = next(b for b in readme_blocks() if any(c[0] == "train" for c in b))
    assert [c[0] for c in quick] == ["tracks", "show-track", "plan", "plan", "train", "evaluate", "compare"]
    track = tmp_path / "tiny.yaml"
    track.write_text(TINY_TRACK)
    monkeypatch.chdir(tmp_path)
    for argv in quick:
        assert main(_tiny(argv, track)) == 0, argv
    for run in ("runs/to_split_s", "runs/ms_split_s", "runs/split_s"):
        assert (tmp_path / run / "summary.json").is_file(), run
    for name in ("config.json", "checkpoint.msgpack", "checkpoint.json", "last.msgpack", "metrics.csv", "evals.csv",
                 "trajectory.csv", "learning_curve.png"):
        assert (tmp_path / "runs/split_s" / name).is_file(), name
    assert (tmp_path / "split_s.png").is_file()


@pytest.mark.slow
def test_python_example_trains_and_evaluates(tmp_path, monkeypatch):
    (code,) = [b for b in fenced(README.read_text(), "python") if "run_training" in b]
    tiny = ", ".join(f"{k}={v!r}" for k, v in TINY.items())
    for old, new in (('track_config("split_s")', f'track_config("split_s", {tiny})'),
                     ("minutes=20", f"steps={TINY_STEPS}"), ("laps=4", "laps=1")):
        assert code.count(old) == 1, f"the README's example no longer has {old!r}"
        code = code.replace(old, new)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "my_track.yaml").write_text((TRACK_DIR / "alphapilot.yaml").read_text())
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["run"].policy_file in ("best.msgpack", "last.msgpack")
    assert "best_lap_time_s" in scope["best"]
    assert scope["summary"]["track"] == "split_s" and scope["summary"]["laps_requested"] == 1
    for name in ("summary.json", "trajectory.csv",
                 "best.msgpack" if scope["best"]["best_lap_time_s"] else "last.msgpack"):
        assert (tmp_path / "runs/api_split_s" / name).is_file(), name

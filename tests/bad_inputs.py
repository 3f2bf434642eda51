"""Bad inputs to every command, what each must print, and the table of them in docs/bad_inputs.md.

``python tests/bad_inputs.py`` runs every case through ``droneracing.interfaces.cli.main`` and rewrites
docs/bad_inputs.md; tests/test_bad_input_cli.py runs the same cases and asserts one line on stderr,
naming what it must, and exit status 2.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Callable, NamedTuple

import yaml

ROOT = Path(__file__).resolve().parent.parent
TRACK = yaml.safe_load((ROOT / "droneracing" / "core" / "track_data" / "split_s.yaml").read_text())
TINY = {"num_envs": 16, "num_steps": 8, "num_minibatches": 2, "num_epochs": 1, "hidden": [16, 16]}


class Case(NamedTuple):
    group: str
    what: str
    argv: list[str]  # "{d}" stands for the case's scratch directory
    needle: str  # must appear in the one line printed
    setup: Callable[[Path], None] = lambda d: None
    creates_nothing: str = ""  # a path (with {d}) that must not exist afterwards


def track(**change) -> Callable[[Path], None]:
    """Setup writing {d}/t.yaml: Split-S with top-level fields changed (None deletes one)."""
    def setup(d: Path) -> None:
        doc = {k: v for k, v in {**TRACK, **change}.items() if v is not None}
        (d / "t.yaml").write_text(yaml.safe_dump(doc))
    return setup


def gate(index: int, **fields) -> Callable[[Path], None]:
    """Setup writing {d}/t.yaml: Split-S with gate ``index`` (0-based) replaced by ``fields``."""
    gates = [dict(g) for g in TRACK["gates"]]
    gates[index] = fields
    return track(gates=gates)


def text(name: str, content: str | bytes) -> Callable[[Path], None]:
    def setup(d: Path) -> None:
        path = d / name
        path.parent.mkdir(parents=True, exist_ok=True)
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    return setup


def config(**change) -> Callable[[Path], None]:
    """Setup writing a run directory {d}/run whose config.json holds a tiny config with ``change``."""
    from droneracing.learning.config import SECTIONS
    fields = {"track": "split_s", **TINY, **change}
    home = {name: section for section, names in SECTIONS.items() for name in names}
    sections: dict = {}
    for name, value in fields.items():
        sections.setdefault(home.get(name, "ppo"), {})[name] = value
    return text("run/config.json", json.dumps({"config": sections, "seed": 0}))


def policy(hidden: tuple[int, ...], cut: int = 0, name: str = "best.msgpack") -> Callable[[Path], None]:
    """Setup writing a run directory whose policy file has networks of ``hidden`` sizes (or is cut short)."""
    def setup(d: Path) -> None:
        import jax

        from droneracing.learning import checkpoint as ckpt
        from droneracing.learning.config import PPOConfig
        from droneracing.learning.train import make_train
        config()(d)
        cfg = PPOConfig(**{**TINY, "hidden": hidden})
        ts = jax.eval_shape(make_train(cfg).init, jax.random.PRNGKey(0))
        net, stats = jax.tree.map(lambda s: jax.numpy.zeros(s.shape, s.dtype), (ts.net_params, ts.stats))
        ckpt.save_policy(d / "run" / name, net, stats)
        if cut:
            data = (d / "run" / name).read_bytes()
            (d / "run" / name).write_bytes(data[: len(data) // cut])
    return setup


def both(*setups: Callable[[Path], None]) -> Callable[[Path], None]:
    return lambda d: [s(d) for s in setups] and None


TRAIN = ["train", "--out", "{d}/new", "--steps", "64"]
SHOW = ["show-track", "{d}/t.yaml", "--out", "{d}/t.png"]

CASES = [
    Case("track file", "`closed: \"no\"` (a string)", SHOW, "field 'closed' must be true or false, got 'no'",
         track(closed="no"), "{d}/t.png"),
    Case("track file", "`gates: 5`", SHOW, "field 'gates' must be a list, got int", track(gates=5)),
    Case("track file", "`start: 5`", SHOW, "field 'start' must be a mapping", track(start=5)),
    Case("track file", "`thrust_to_weight: abc`", SHOW, "field 'thrust_to_weight' must be a number, got 'abc'",
         track(thrust_to_weight="abc")),
    Case("track file", "`thrust_to_weight: -2`", SHOW, "field 'thrust_to_weight' must be a number > 1",
         track(thrust_to_weight=-2)),
    Case("track file", "zero quaternion", SHOW, "gate 2: field 'quaternion' must be a non-zero quaternion",
         gate(1, position=[9, 6, 1], quaternion=[0, 0, 0, 0])),
    Case("track file", "no `gates`", SHOW, "missing field 'gates'", track(gates=None)),
    Case("track file", "one gate", SHOW, "a track needs at least two gates", track(gates=TRACK["gates"][:1])),
    Case("track file", "two gates 0.5 m apart", SHOW, "gates 1 and 2 are 0.500 m apart",
         gate(1, position=[TRACK["gates"][0]["position"][0] + 0.5, *TRACK["gates"][0]["position"][1:]], yaw_deg=0)),
    Case("track file", "position of two numbers", SHOW, "gate 3: field 'position' must be a list of 3 numbers",
         gate(2, position=[1, 2], yaw_deg=0)),
    Case("track file", "position 1e39 m", SHOW, "gate 3 field 'position' must be finite and within",
         gate(2, position=[1e39, 0, 2], yaw_deg=0)),
    Case("track file", "gate without heading", SHOW, "gate 3: missing field 'yaw_deg' (or 'quaternion')",
         gate(2, position=[0, 0, 2])),
    Case("track file", "`yaw_deg: north`", SHOW, "gate 3: field 'yaw_deg' must be a number, got 'north'",
         gate(2, position=[0, 0, 2], yaw_deg="north")),
    Case("track file", "gate size -1", SHOW, "gate 3 field 'size' must be a number in (0, 100] m, got -1.0",
         gate(2, position=[0, 0, 2], yaw_deg=0, size=-1)),
    Case("track file", "not YAML", SHOW, "not valid YAML", text("t.yaml", "gates: [\n  - {position: [")),
    Case("track file", "a list at the top level", SHOW, "expected a mapping at the top level", text("t.yaml", "- 1\n")),
    Case("track file", "no such file", SHOW, "no such track file"),
    Case("track file", "`tracks --settings` of a missing file", ["tracks", "--settings", "split_s", "{d}/none.yaml"],
         "none.yaml: no such track file"),
    Case("option", "`tracks --settings --twr 0.5`", ["tracks", "--settings", "--twr", "0.5"],
         "option --twr must be 0 (each track's) or above 1 (the quadrotor must hover), got 0.5"),
    Case("track file", "for training: `thrust_to_weight: 0.5`", [*TRAIN, "--track", "{d}/t.yaml"],
         "field 'thrust_to_weight' must be a number > 1", track(thrust_to_weight=0.5), "{d}/new"),
    Case("option", "`--num-envs 0`", [*TRAIN, "--num-envs", "0"], "option --num-envs must be an integer >= 1, got 0",
         creates_nothing="{d}/new"),
    Case("option", "`--num-minibatches 0`", [*TRAIN, "--num-minibatches", "0"],
         "option --num-minibatches must be an integer >= 1, got 0", creates_nothing="{d}/new"),
    Case("option", "`--num-minibatches` above the batch", [*TRAIN, "--num-envs", "4", "--num-steps", "2",
         "--num-minibatches", "16"],
         "option --num-minibatches (16) must be at most the batch, num_envs x num_steps = 8",
         creates_nothing="{d}/new"),
    Case("option", "`--minutes 0`", [*TRAIN, "--minutes", "0"], "option --minutes must be a number > 0, got 0.0",
         creates_nothing="{d}/new"),
    Case("option", "`--minutes -1`", [*TRAIN, "--minutes", "-1"], "option --minutes must be a number > 0, got -1.0",
         creates_nothing="{d}/new"),
    Case("option", "`--steps 0`", ["train", "--out", "{d}/new", "--steps", "0"],
         "option --steps must be an integer in [1, 2147483647], got 0", creates_nothing="{d}/new"),
    Case("option", "`--snapshots 1e8`", [*TRAIN, "--snapshots", "1e8"],
         "option --snapshots must be step counts separated by commas (e.g. 100000000,200000000), got '1e8'",
         creates_nothing="{d}/new"),
    Case("option", "`--snapshots 64,0`", [*TRAIN, "--snapshots", "64,0"],
         "option --snapshots must be an integer in [1, 2147483647], got 0", creates_nothing="{d}/new"),
    Case("option", "`--eval-every 0`", [*TRAIN, "--eval-every", "0"], "option --eval-every must be an integer >= 1",
         creates_nothing="{d}/new"),
    Case("option", "`--num-envs abc`", [*TRAIN, "--num-envs", "abc"], "argument --num-envs: invalid int value: 'abc'"),
    Case("option", "`--hidden 6a`", [*TRAIN, "--hidden", "6a"],
         "argument --hidden: expected integers separated by commas"),
    Case("option", "`--lr 0.001,0,5,10` (a schedule to 0)", [*TRAIN, "--lr", "0.001,0,5,10"],
         "option --lr (end) must be a number > 0, got 0.0", creates_nothing="{d}/new"),
    Case("option", "`--anneal-lr maybe`", [*TRAIN, "--anneal-lr", "maybe"],
         "argument --anneal-lr: expected true/false"),
    Case("option", "`--init sideways`", [*TRAIN, "--init", "sideways"],
         "option --init must be one of 'distributed', 'start', got 'sideways'", creates_nothing="{d}/new"),
    Case("option", "`--gamma 1`", [*TRAIN, "--gamma", "1"], "option --gamma must be a number in (0, 1), got 1.0",
         creates_nothing="{d}/new"),
    Case("option", "`--min-log-std` above `--init-log-std`", [*TRAIN, "--min-log-std", "0"],
         "option --min-log-std (0.0) must be <= the track's setting 'init_log_std' (-1.5)",
         creates_nothing="{d}/new"),
    Case("option", "`--random-tracks` with `--track-sampler fixed`",
         [*TRAIN, "--random-tracks", "--track-sampler", "fixed"],
         "option --random-tracks sets track_sampler random, but option --track-sampler gives fixed: give one of them",
         creates_nothing="{d}/new"),
    Case("option", "`--seed -1`", [*TRAIN, "--seed", "-1"],
         "option --seed must be an integer in [0, 4294967295], got -1",
         creates_nothing="{d}/new"),
    Case("option", "`--num-devices 3` on fewer devices", [*TRAIN, "--num-envs", "6", "--num-devices", "3"],
         "num_devices=3, but JAX sees", creates_nothing="{d}/new"),
    Case("option", "`--track nowhere`", [*TRAIN, "--track", "nowhere"], "unknown track 'nowhere'",
         creates_nothing="{d}/new"),
    Case("option", "`evaluate --laps 0`", ["evaluate", "{d}/run", "--laps", "0"],
         "option --laps must be an integer >= 1, got 0", config()),
    Case("option", "`plan --tol -1`", ["plan", "--method", "min-snap", "--track", "split_s", "--out", "{d}/p",
         "--tol", "-1"], "option --tol must be a number > 0, got -1.0", creates_nothing="{d}/p"),
    Case("option", "`plan --twr 0.5`", ["plan", "--method", "min-snap", "--track", "split_s", "--out", "{d}/p",
         "--twr", "0.5"], "option --twr (the quadrotor must hover) must be a number > 1", creates_nothing="{d}/p"),
    Case("option", "`plan --method fast`", ["plan", "--method", "fast", "--track", "split_s", "--out", "{d}/p"],
         "argument --method: invalid choice: 'fast'"),
    Case("option", "an unknown option", [*TRAIN, "--num-env", "8"], "unrecognized arguments: --num-env 8"),
    Case("config file", "`\"num_envs\": \"abc\"` in config.json", ["evaluate", "{d}/run"],
         "config.json: field 'num_envs' must be an integer >= 1, got 'abc'", config(num_envs="abc")),
    Case("config file", "`\"gamma\": 1.5` in config.json, on --resume", ["train", "--out", "{d}/run", "--resume"],
         "config.json: field 'gamma' must be a number in (0, 1), got 1.5", config(gamma=1.5)),
    Case("config file", "an unknown field in config.json", ["evaluate", "{d}/run"],
         "config.json: section 'ppo' has no field(s) 'speed'", config(speed=3)),
    Case("config file", "`\"hidden\": [0]` in config.json", ["evaluate", "{d}/run"],
         "field 'hidden' must be a list of integers >= 1, got [0]", config(hidden=[0])),
    Case("config file", "config.json not JSON", ["evaluate", "{d}/run"], "config.json: not valid JSON",
         text("run/config.json", "{\"config\": ")),
    Case("config file", "config.json without `config`", ["evaluate", "{d}/run"],
         "config.json: missing field 'config'",
         text("run/config.json", "{\"seed\": 0}")),
    Case("run directory", "`evaluate` of a missing directory", ["evaluate", "{d}/none"], "none: no such run directory"),
    Case("run directory", "`evaluate` of a directory without config.json", ["evaluate", "{d}/run"],
         "not a training run directory (no config.json)", text("run/notes.txt", "x")),
    Case("run directory", "`evaluate` before any policy was saved", ["evaluate", "{d}/run"],
         "no trained policy yet", config()),
    Case("run directory", "`evaluate --policy last` of a run with only best.msgpack",
         ["evaluate", "{d}/run", "--policy", "last"], "no last.msgpack yet (option --policy last)", policy((16, 16))),
    Case("run directory", "`evaluate --policy worst`", ["evaluate", "{d}/run", "--policy", "worst"],
         "argument --policy: invalid choice: 'worst'", config()),
    Case("run directory", "best.msgpack of other network sizes", ["evaluate", "{d}/run"],
         "best.msgpack: does not fit this run's config", policy((8,))),
    Case("option", "`--init-policy` of a missing file", [*TRAIN, "--init-policy", "{d}/none.msgpack"],
         "none.msgpack): no such policy file or run directory", creates_nothing="{d}/new"),
    Case("option", "`--init-policy` of a run with other network sizes", [*TRAIN, "--init-policy", "{d}/run"],
         "run/best.msgpack: does not fit this run's config", policy((8,)),
         creates_nothing="{d}/new"),
    Case("run directory", "best.msgpack cut short", ["evaluate", "{d}/run"],
         "best.msgpack: unreadable (truncated or not a droneracing checkpoint)", policy((16, 16), cut=3)),
    Case("run directory", "checkpoint.msgpack cut short, on --resume", ["train", "--out", "{d}/run", "--resume",
         "--steps", "64"], "checkpoint.msgpack: unreadable (truncated", policy((16, 16), 2, "checkpoint.msgpack")),
    Case("run directory", "a new run into a directory holding one", ["train", "--out", "{d}/run", "--steps", "64"],
         "holds a training run already (checkpoint.msgpack)", both(config(), text("run/checkpoint.msgpack", b"x"))),
    Case("run directory", "`--out` names a file", ["train", "--out", "{d}/f", "--steps", "64"],
         "exists and is not a directory", text("f", "x")),
    Case("many tracks", "`evaluate --tracks` of a missing directory", ["evaluate", "{d}/run", "--tracks", "{d}/none"],
         "option --tracks: ", config()),
    Case("many tracks", "`evaluate --tracks` of a directory without track files",
         ["evaluate", "{d}/run", "--tracks", "{d}/empty"], "holds no track files (.yaml, .yml)",
         both(config(), text("empty/notes.txt", "x"))),
    Case("many tracks", "`evaluate --tracks` of a directory with a bad track file",
         ["evaluate", "{d}/run", "--tracks", "{d}/t"], "b.yaml: gate 2: missing field 'position'",
         both(config(), text("t/a.yaml", yaml.safe_dump(TRACK)),
              text("t/b.yaml", yaml.safe_dump({**TRACK, "gates": [TRACK["gates"][0], {"yaw_deg": 0}]})))),
    Case("many tracks", "`evaluate --randomize-gates 1.5`", ["evaluate", "{d}/run", "--randomize-gates", "1.5"],
         "option --randomize-gates must be a number in [0, 1], got 1.5", config()),
    Case("many tracks", "`evaluate --random-tracks 0`", ["evaluate", "{d}/run", "--random-tracks", "0"],
         "option --random-tracks must be an integer >= 1, got 0", config()),
    Case("many tracks", "`evaluate --random-tracks 5 --level 2`", ["evaluate", "{d}/run", "--random-tracks", "5",
                                                                   "--level", "2"],
         "option --level must be a number in [0, 1], got 2.0", config()),
    Case("many tracks", "`evaluate --randomize-gates` of a random-track run",
         ["evaluate", "{d}/run", "--randomize-gates", "0.5"], "the run was trained on random tracks",
         both(policy((16, 16)), config(track_sampler="random"))),
    Case("many tracks", "`sample-tracks --randomize-gates 1` without `--track`",
         ["sample-tracks", "--randomize-gates", "1", "--out", "{d}/s"],
         "option --randomize-gates: give the track to perturb with --track", creates_nothing="{d}/s"),
    Case("many tracks", "`sample-tracks --random-tracks 5 --level 2`",
         ["sample-tracks", "--random-tracks", "5", "--level", "2", "--out", "{d}/s"],
         "option --level must be a number in [0, 1], got 2.0", creates_nothing="{d}/s"),
    Case("many tracks", "`sample-tracks --perturb-bounds 1,1`",
         ["sample-tracks", "--track", "alphapilot", "--randomize-gates", "1", "--perturb-bounds", "1,1", "--out",
          "{d}/s"], "option --perturb-bounds must be four numbers >= 0", creates_nothing="{d}/s"),
    Case("many tracks", "`sample-tracks --out` a directory that holds track files",
         ["sample-tracks", "--random-tracks", "2", "--out", "{d}"], "already holds track files", track()),
    Case("many tracks", "`train --randomize-gates 2`", [*TRAIN, "--randomize-gates", "2"],
         "option --randomize-gates must be a number in [0, 1], got 2.0", creates_nothing="{d}/new"),
    Case("many tracks", "`train --random-tracks --randomize-gates 0.5`",
         [*TRAIN, "--random-tracks", "--randomize-gates", "0.5"],
         "options --random-tracks and --randomize-gates exclude each other", creates_nothing="{d}/new"),
    Case("many tracks", "`train --curriculum` on a fixed track", [*TRAIN, "--curriculum"],
         "option --curriculum (True) needs perturbed or random tracks", creates_nothing="{d}/new"),
    Case("many tracks", "`train --track-replay` on a fixed track", [*TRAIN, "--track-replay", "0.25"],
         "option --track-replay (0.25) needs perturbed or random tracks", creates_nothing="{d}/new"),
    Case("many tracks", "`train --track-replay 1`", [*TRAIN, "--random-tracks", "--track-replay", "1"],
         "option --track-replay", creates_nothing="{d}/new"),
    Case("option", "`train --policy-average 1` (no weight left for new updates)", [*TRAIN, "--policy-average", "1"],
         "option --policy-average must be a number in [0, 1), got 1.0", creates_nothing="{d}/new"),
    Case("many tracks", "`train --train-bounds-scale` on a fixed track", [*TRAIN, "--train-bounds-scale", "1.25"],
         "option --train-bounds-scale (1.25) needs perturbed tracks", creates_nothing="{d}/new"),
    Case("option", "`train --train-bounds-scale 0`", [*TRAIN, "--train-bounds-scale", "0"],
         "option --train-bounds-scale must be a number > 0, got 0.0", creates_nothing="{d}/new"),
    Case("many tracks", "`train --track-replay` with a bank of one course",
         [*TRAIN, "--random-tracks", "--track-replay", "0.5", "--track-bank", "1"],
         "needs a track bank of at least 2 courses", creates_nothing="{d}/new"),
    Case("many tracks", "`train --schedule-clock` that is not a clock", [*TRAIN, "--schedule-clock", "hours"],
         "option --schedule-clock", creates_nothing="{d}/new"),
    Case("many tracks", "`train --pool-per-gate` on random tracks", [*TRAIN, "--random-tracks", "--pool-per-gate"],
         "option --pool-per-gate (True) needs a fixed track", creates_nothing="{d}/new"),
    Case("many tracks", "`train --track-level 1.2`", [*TRAIN, "--random-tracks", "--track-level", "1.2"],
         "option --track-level must be a number in [0, 1], got 1.2", creates_nothing="{d}/new"),
    Case("option", "`reproduce table1 --tracks split_s,moon`", ["reproduce", "table1", "--runs", "{d}/t1", "--tracks",
                                                                 "split_s,moon"],
         "option --tracks: 'split_s,moon': give some of split_s, alphapilot, airsim", creates_nothing="{d}/t1"),
    Case("option", "`reproduce table1 --seeds 0`", ["reproduce", "table1", "--runs", "{d}/t1", "--seeds", "0"],
         "option --seeds must be", creates_nothing="{d}/t1"),
    Case("option", "`reproduce table2 --seeds 0`", ["reproduce", "table2", "--runs", "{d}/t2", "--seeds", "0"],
         "option --seeds must be", creates_nothing="{d}/t2"),
    Case("option", "`reproduce table4` without its runs", ["reproduce", "table4", "--runs", "{d}/t2"],
         "t2/gates1/seed0: no trained run there; give --train to train it", creates_nothing="{d}/t2"),
    Case("config file", "`train --config` of a missing file", [*TRAIN, "--config", "{d}/exp.yaml"],
         "option --config: no such file", creates_nothing="{d}/new"),
    Case("config file", "`train --config` with an unknown field", [*TRAIN, "--config", "{d}/exp.yaml"],
         "exp.yaml: unknown config field(s) 'speed'", text("exp.yaml", "speed: 3\n"), creates_nothing="{d}/new"),
    Case("config file", "`train --config` with a field in the wrong section", [*TRAIN, "--config", "{d}/exp.yaml"],
         "exp.yaml: section 'reward' has no field(s) 'gamma' ('gamma' is in section 'ppo')",
         text("exp.yaml", "reward: {gamma: 0.99}\n"), creates_nothing="{d}/new"),
    Case("config file", "`train --config` with a schedule ending before it starts",
         [*TRAIN, "--config", "{d}/exp.yaml"],
         "exp.yaml: field 'crash_penalty': end_steps (10) must be >= start_steps (20)",
         text("exp.yaml", "reward: {crash_penalty: {start: 10, end: 5, start_steps: 20, end_steps: 10}}\n"),
         creates_nothing="{d}/new"),
    Case("option", "`--gamma 0.98,0.99` (a schedule needs four numbers)", [*TRAIN, "--gamma", "0.98,0.99"],
         "argument --gamma: expected a number or START,END,START_STEPS,END_STEPS", creates_nothing="{d}/new"),
    Case("config file", "`train --config` with `num_envs: 0`", [*TRAIN, "--config", "{d}/exp.yaml"],
         "exp.yaml: field 'num_envs' must be an integer >= 1, got 0", text("exp.yaml", "num_envs: 0\n"),
         creates_nothing="{d}/new"),
    Case("run directory", "`compare` of a directory without summary.json", ["compare", "{d}/none"],
         "no summary.json here"),
    Case("run directory", "`replay` of a run trained on random tracks", ["replay", "{d}/run", "--out", "{d}/r.html"],
         "trained on random tracks, it has no one race to replay", config(track_sampler="random"), "{d}/r.html"),
    Case("run directory", "`compare` of a summary.json holding a list", ["compare", "{d}/s"],
         "summary.json: must hold a JSON object", text("s/summary.json", "[1, 2]")),
    Case("run directory", "`compare` of a summary.json with a lap time of 'fast'", ["compare", "{d}/s"],
         "summary.json: field 'lap_time_s' must be a number > 0, got 'fast'",
         text("s/summary.json", json.dumps({"track": "split_s", "method": "ppo", "lap_time_s": "fast"}))),
]


def run_case(case: Case, directory: Path) -> tuple[int, str]:
    """(exit status, what was printed on stderr) of the case run in ``directory``."""
    from droneracing.interfaces.cli import main
    case.setup(directory)
    argv = [a.replace("{d}", str(directory)) for a in case.argv]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse
            code = exit_.code
    return int(code or 0), err.getvalue()


def table() -> str:
    """docs/bad_inputs.md: every case with the line it prints and its exit status."""
    rows = ["# Bad input: what each command prints",
            "",
            "Every input below is refused before anything is written, with one line on stderr and exit status 2.",
            f"Generated by `python tests/bad_inputs.py` ({len(CASES)} cases; `tests/test_bad_input_cli.py` checks "
            "them); `D` is a scratch directory.",
            "", "| input | kind | command | printed | exit |", "|---|---|---|---|---|"]
    for case in CASES:
        with tempfile.TemporaryDirectory() as d:
            code, err = run_case(case, Path(d))
            line = err.strip().replace(d, "D")
        command = " ".join(a.replace("{d}", "D") for a in case.argv).replace("|", "\\|")
        rows.append(f"| {case.what} | {case.group} | `droneracing {command}` | {line.replace('|', '/')} | {code} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    from droneracing.core.devices import split_cpu
    split_cpu(2)
    (ROOT / "docs" / "bad_inputs.md").write_text(table())
    print(f"wrote docs/bad_inputs.md ({len(CASES)} cases)")

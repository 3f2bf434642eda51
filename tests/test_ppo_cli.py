"""The train / evaluate commands with a tiny budget, and their errors on bad input (the command's main in
this process: its start as a program is tests/test_cli.py's)."""

import contextlib
import io
import json
from types import SimpleNamespace

import pytest

from droneracing.interfaces.cli import main
from droneracing.interfaces.train_options import request_of

TINY = ["--num-envs", "16", "--num-steps", "8", "--num-minibatches", "2", "--num-epochs", "1", "--hidden", "16,16",
        "--eval-every", "2", "--eval-laps", "1", "--eval-max-lap-s", "2"]


def _cli(*args):
    """``droneracing ARGS``: its exit status, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exit_:  # argparse
            code = exit_.code
    return SimpleNamespace(returncode=int(code or 0), stdout=out.getvalue(), stderr=err.getvalue())


@pytest.mark.slow
def test_train_and_evaluate_write_every_file(tmp_path):
    run = tmp_path / "run"
    r = _cli("train", "--track", "split_s", "--out", str(run), "--steps", "512", "--quiet", *TINY)
    assert r.returncode == 0, r.stderr
    for name in ("config.json", "track.yaml", "checkpoint.msgpack", "checkpoint.json", "last.msgpack", "metrics.csv",
                 "evals.csv",
                 "trajectory.csv", "summary.json", "trajectory.png", "learning_curve.png"):
        assert (run / name).is_file(), name
    assert list((run / "tb").iterdir()), "no TensorBoard events"
    from droneracing.core.track import get_track, load_track
    copy, meta = load_track(run / "track.yaml")  # the track as trained on, loadable
    assert meta["thrust_to_weight"] == 3.3 and abs(copy.pos - get_track("split_s")[0].pos).max() < 1e-3
    header = (run / "metrics.csv").read_text().splitlines()[0].split(",")
    for term in ("progress", "safety", "body_rate", "crash"):
        assert f"reward/{term}" in header
    s = json.loads((run / "summary.json").read_text())
    for key in ("track", "method", "lap_time_s", "lap_times_s", "crashed", "gates_passed", "safety_margin_m",
                "config", "versions", "seed"):
        assert key in s, key
    assert s["method"] == "ppo" and s["track"] == "split_s"
    config = json.loads((run / "config.json").read_text())
    for record in (s, config):  # provenance: versions, commit, devices, seed
        assert {"versions", "git", "device_count", "seed"} <= set(record) and "commit" in record["git"]
    assert config["config"]["ppo"]["num_devices"] >= 1 and s["config"] == config["config"]
    assert set(config["config"]) == {"ppo", "env", "dynamics", "reward", "curriculum", "evaluation"}  # its sections
    steps = json.loads((run / "checkpoint.json").read_text())["steps"]
    r = _cli("train", "--out", str(run), "--resume", "--steps", "256", "--quiet", "--no-evaluate")
    assert r.returncode == 0, r.stderr
    assert json.loads((run / "checkpoint.json").read_text())["steps"] >= steps + 256
    made = json.loads((run / "config.json").read_text())["commands"]  # every command that trained it
    assert made == [f"droneracing train --track split_s --out {run} --steps 512 --quiet {' '.join(TINY)}",
                    f"droneracing train --out {run} --resume --steps 256 --quiet --no-evaluate"]
    trained_on = json.loads((run / "config.json").read_text())["trained_on"]  # the tree of each, and where
    assert [t["from_steps"] for t in trained_on] == [0, steps] and all("commit" in t for t in trained_on)
    r = _cli("evaluate", str(run), "--laps", "1")
    assert r.returncode == 0 and "lap time" in r.stdout, r.stderr
    best = json.loads((run / "summary.json").read_text())
    r = _cli("evaluate", str(run), "--laps", "1", "--policy", "last")
    assert r.returncode == 0 and "eval_last" in r.stdout, r.stderr
    last = json.loads((run / "eval_last" / "summary.json").read_text())
    assert last["policy_file"] == "last.msgpack" and (run / "eval_last" / "trajectory.csv").is_file()
    assert json.loads((run / "summary.json").read_text()) == best  # the best policy's results stay


@pytest.mark.parametrize("args, needle", [
    (["train", "--track", "no_such_track", "--out", "{tmp}/x", "--steps", "1"], "no_such_track"),
    (["evaluate", "{tmp}/missing"], "missing"),
    (["train", "--track", "split_s", "--out", "{tmp}/x", "--steps", "1", "--init-policy", "{tmp}/nope.msgpack"],
     "option --init-policy ({tmp}/nope.msgpack): no such policy file or run directory"),
])
def test_bad_input_gives_one_line_error(tmp_path, args, needle):
    r = _cli(*[a.format(tmp=tmp_path) for a in args])
    assert r.returncode != 0
    assert "Traceback" not in r.stderr and needle.format(tmp=tmp_path) in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_track_settings_apply_under_the_options():
    import argparse

    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning.config import PPOConfig, Schedule
    from droneracing.learning.recipe import settings_of_track
    from droneracing.learning.request import preset_applied, resolve

    sub = argparse.ArgumentParser().add_subparsers()
    parser = add_train_parser(sub)
    def parse(*a):
        return request_of(parser.parse_args(["--out", "x", "--quiet", *a]))
    alphapilot = settings_of_track("alphapilot")
    assert alphapilot["gamma"] != PPOConfig.gamma
    assert resolve(parse("--track", "alphapilot")).gamma == alphapilot["gamma"]
    assert resolve(parse("--track", "alphapilot", "--gamma", "0.97")).gamma == Schedule(0.97)
    moving = resolve(parse("--crash-penalty", "10,5,60000000,100000000")).crash_penalty  # a schedule option
    assert moving == Schedule(10.0, 5.0, 60_000_000, 100_000_000) and float(moving.at(80_000_000)) == 7.5
    assert resolve(parse("--lr", "0.001,0.0001,50e6,55e6")).lr == Schedule(1e-3, 1e-4, 50_000_000, 55_000_000)
    assert "gamma" not in preset_applied(parse("--track", "alphapilot", "--gamma", "0.97"))
    assert preset_applied(parse("--track", "alphapilot")) == alphapilot
    assert resolve(parse()) == PPOConfig(init_log_std=-1.5, min_log_std=-1.5)  # split_s: the noise alone
    universal = resolve(parse("--random-tracks"))  # the universal recipe under the options
    assert universal.hidden == (128, 128) and universal.gamma == Schedule(0.99) and universal.track_sampler == "random"
    assert universal.lr == Schedule(1e-3, 1e-4, 50_000_000, 55_000_000) and universal.gate_scale == Schedule(0.8)
    assert universal.crash_penalty == Schedule(5.0, 40.0, 40_000_000, 55_000_000)
    assert universal.track_replay == 0.25 and resolve(parse("--random-tracks", "--track-replay", "0")).track_replay == 0
    assert resolve(parse("--random-tracks", "--lr", "0.0005")).lr == Schedule(5e-4)  # an option over the recipe
    assert resolve(parse("--random-tracks", "--hidden", "64,64")).hidden == (64, 64)
    assert "hidden" not in preset_applied(parse("--random-tracks", "--hidden", "64,64"))
    randomized = resolve(parse("--track", "alphapilot", "--randomize-gates", "0.5"))  # the track's rule, then the
    assert randomized.track_sampler == "perturbed" and randomized.track_level == 0.5  # randomization's on top
    assert randomized.gamma == alphapilot["gamma"] and randomized.bounds_margin == alphapilot["bounds_margin"]
    assert randomized.track_replay == 0.25 and randomized.schedule_clock == "full_level"
    assert randomized.lr == Schedule(1e-3, 1e-4, 20_000_000, 25_000_000)
    assert alphapilot["crash_penalty"] == Schedule(10.0, 5.0, 60_000_000, 100_000_000)
    assert randomized.crash_penalty == Schedule(10.0, 40.0, 7_000_000, 22_000_000)  # from the track's start, x4
    assert randomized.crash_speed == Schedule(0.0)  # the penalty alone, not the fast-leg rule's speed cost
    assert randomized.min_log_std == Schedule(-3.0) and randomized.init_log_std == -2.0  # nor its noise
    assert (randomized.race_start_prob == 0.25
            and randomized.total_steps == 350_000_000)  # the step budget of its documented runs
    assert (resolve(parse("--randomize-gates", "1")).crash_penalty
            == Schedule(5.0, 20.0, 7_000_000, 22_000_000))  # split_s: none
    assert resolve(parse("--track", "alphapilot")).track_replay == 0  # none of it without --randomize-gates
    applied = preset_applied(parse("--track", "alphapilot", "--randomize-gates", "1", "--lr", "0.002"))
    assert ("lr" not in applied and applied["crash_penalty"] == randomized.crash_penalty
            and applied["gamma"] == alphapilot["gamma"])
    resumed = PPOConfig(track="alphapilot", gamma=0.95)
    assert resolve(parse("--lr", "0.002"), base=resumed) == PPOConfig(track="alphapilot", gamma=0.95, lr=0.002)


def test_the_tracks_noise_floor_follows_a_lower_initial_noise(tmp_path):
    import argparse

    from droneracing.core.validation import InputError
    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning.config import Schedule
    from droneracing.learning.recipe import TRACK_LOG_STD, floor_at_init, track_config
    from droneracing.learning.request import check_request, preset_applied, resolve

    sub = argparse.ArgumentParser().add_subparsers()
    parser = add_train_parser(sub)
    def parse(*a):
        return request_of(parser.parse_args(["--out", str(tmp_path / "run"), "--quiet", *a]))
    low = TRACK_LOG_STD - 0.5
    cfg = check_request(parse("--init-log-std", str(low)))  # was: "--min-log-std must be <= --init-log-std"
    assert cfg.init_log_std == cfg.min_log_std.start == low and cfg.min_log_std.constant
    assert preset_applied(parse("--init-log-std", str(low)))["min_log_std"] == low
    high = resolve(parse("--track", "alphapilot", "--init-log-std", str(TRACK_LOG_STD + 0.5)))
    assert high.min_log_std == Schedule(TRACK_LOG_STD)  # a higher start keeps the rule's floor
    both = resolve(parse("--init-log-std", str(low), "--min-log-std", str(low - 1)))
    assert both.min_log_std == Schedule(low - 1)  # a floor given is the floor taken
    assert track_config("split_s", init_log_std=low).min_log_std == Schedule(low)  # the library's entry point too
    randomized = resolve(parse("--randomize-gates", "0.5", "--init-log-std", "-3.5"))
    assert randomized.min_log_std == Schedule(-3.5)
    falling = resolve(parse("--min-log-std=-1.5,-2.5,3e8,3e8"))  # a floor that moves during training
    assert falling.min_log_std == Schedule(-1.5, -2.5, 300_000_000, 300_000_000)
    assert floor_at_init({"min_log_std": Schedule(-1.0, -2.0, 5, 5)}, {"init_log_std": -1.5}) == {
        "min_log_std": Schedule(-1.5, -2.0, 5, 5)}  # lowered where above the initial noise, start and end alike
    with pytest.raises(InputError, match=r"--min-log-std \(-1.5,-1.0,5,5\) must be <= .*init_log_std' \(-1.5\) "
                                         "from start to end"):
        check_request(parse("--min-log-std=-1.5,-1.0,5,5"))


def test_anneal_lr_false_means_a_constant_rate_on_every_track(tmp_path):
    import argparse

    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning.config import Schedule
    from droneracing.learning.recipe import track_config
    from droneracing.learning.request import resolve
    from droneracing.learning.train import learning_rate

    parser = add_train_parser(argparse.ArgumentParser().add_subparsers())
    def parse(*a):
        return request_of(parser.parse_args(["--out", str(tmp_path / "run"), "--quiet", *a]))
    assert not track_config("airsim").lr.constant  # the long-leg rule's schedule
    for cfg in (resolve(parse("--track", "airsim", "--anneal-lr", "false")), track_config("airsim", anneal_lr=False),
                resolve(parse("--random-tracks", "--anneal-lr", "false"))):
        assert cfg.lr == Schedule(1e-3) and learning_rate(cfg) == pytest.approx(1e-3)
    given = resolve(parse("--track", "airsim", "--anneal-lr", "false", "--lr", "1e-3,2e-4,0,1000"))
    assert given.lr == Schedule(1e-3, 2e-4, 0, 1000)  # a schedule given is followed
    assert resolve(parse("--track", "airsim", "--anneal-lr", "true")).lr == track_config("airsim").lr


def test_the_library_and_the_command_line_resolve_a_run_alike(tmp_path, capsys, monkeypatch):
    import argparse

    import yaml

    from droneracing.core.validation import InputError
    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning import checkpoint as ckpt
    from droneracing.learning.config import Schedule
    from droneracing.learning.recipe import track_config
    from droneracing.learning.request import check_request, field_namer, preset_applied, resolve

    parser = add_train_parser(argparse.ArgumentParser().add_subparsers())
    def parse(*a, out=tmp_path / "run"):
        return request_of(parser.parse_args(["--out", str(out), "--quiet", *a]))
    assert resolve(parse("--random-tracks")) == resolve(parse("--track-sampler", "random"))  # the shortcut is that
    assert resolve(parse("--random-tracks")) == track_config("split_s", track_sampler="random")
    assert (resolve(parse("--track", "alphapilot", "--randomize-gates", "0.5"))
            == track_config("alphapilot", track_sampler="perturbed", track_level=0.5))
    assert resolve(parse("--track", "airsim", "--track-sampler", "random")).approach_funnel == 1.0  # no long-leg rule
    with pytest.raises(InputError, match="^option --random-tracks sets track_sampler random, but option "
                                         "--track-sampler gives fixed"):
        resolve(parse("--random-tracks", "--track-sampler", "fixed"))
    with pytest.raises(InputError, match="--randomize-gates sets track_level 0.5"):
        resolve(parse("--randomize-gates", "0.5", "--track-level", "0.3"))
    file = tmp_path / "f.yaml"
    file.write_text(yaml.safe_dump({"env": {"twr": 1.5}, "ppo": {"total_steps": 5_000_000}}))
    own = resolve(parse("--track", "alphapilot", "--config", str(file), "--twr", "0"))  # 0: the track's 6.4
    assert own.gamma == track_config("alphapilot").gamma == Schedule(0.99)
    assert resolve(parse("--track", "alphapilot", "--config", str(file))).approach_funnel == 4.0  # 1.5: a long leg
    assert resolve(parse("--config", str(file), "--steps", "1000000")).total_steps == 5_000_000  # the file's
    steps = parse("--track", "airsim", "--steps", "100000000")
    assert check_request(steps).total_steps == 100_000_000 and "total_steps" not in preset_applied(steps)
    assert field_namer(parse("--track", "airsim", "--steps", "64"), None)("total_steps") == "option --steps"
    named = field_namer(parse("--random-tracks"), None)
    assert named("track_replay") == "the setting 'track_replay' of --random-tracks"
    perturbed = field_namer(parse("--track-sampler", "perturbed"), None)  # the option, not a shortcut not given
    assert perturbed("track_replay") == "the setting 'track_replay' of track_sampler 'perturbed'"
    assert field_namer(parse("--track", "airsim"), None)("gamma") == "the track's setting 'gamma'"
    low = check_request(parse("--random-tracks", "--init-log-std", "-3.5"))  # PPOConfig's floor -3 follows it
    assert low.init_log_std == low.min_log_std.start == -3.5
    run = tmp_path / "resumed"
    ckpt.save_config(run, check_request(parse("--track", "airsim", out=run)), {"seed": 0})
    assert check_request(parse("--resume", "--anneal-lr", "false", out=run)).lr == Schedule(1e-3)
    assert check_request(parse("--resume", out=run)).lr == track_config("airsim").lr
    import droneracing.learning.request
    from droneracing.interfaces.train_commands import cmd_train
    monkeypatch.setattr(droneracing.learning.request, "run_training", lambda *a, **k: {})  # the resolution, not the run
    cmd_train(parser.parse_args(["--out", str(tmp_path / "run"), "--quiet", "--track", "airsim", "--steps", "64",
                                 "--no-evaluate"]))
    assert ("the schedules min_log_std=-1.0,-2.0,310640640,310640640, gamma=0.995,0.99,310640640,310640640, "
            "lr=0.001,0.0001,0,310640640") in capsys.readouterr().err


RECIPE_RUNS = ("train_split_s_logstd15_seed0", "train_split_s_logstd15_seed1", "train_split_s_logstd15_seed2",
               "alphapilot_logstd15_seed1", "alphapilot_logstd15_seed2",
               "train_airsim_longleg_floor_falls_seed0", "train_airsim_longleg_floor_falls_seed1",
               "train_airsim_longleg_floor_falls_seed2",
               "universal_table3_cp40_seed0", "universal_table3_cp40_seed1", "universal_table3_cp40_seed2",
               "universal_table3_no_safety_seed1", "universal_table3_no_safety_seed2",
               "universal_table3_plain_seed0", "universal_table3_plain_seed1",
               "universal_table3_plain_seed2")
"""Result files of the runs behind the README's tables, each trained by one ``droneracing train`` command
(and resumes of it that set nothing else)."""


def _recipe_moved(tmp_path, record: dict, argv: list[str]) -> dict:
    """The fields of ``record``'s config that the train options ``argv`` now resolve to otherwise."""
    import argparse

    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning.config_file import config_to_dict
    from droneracing.learning.request import check_request
    parser = add_train_parser(argparse.ArgumentParser().add_subparsers())
    args = parser.parse_args([*argv, "--out", str(tmp_path / "run"), "--quiet"])
    resolved = config_to_dict(check_request(request_of(args)))
    return {(section, k): (v, resolved[section].get(k)) for section, fields in record["config"].items()
            for k, v in fields.items() if k != "num_devices" and resolved[section].get(k) != v}


def _record(name: str) -> dict:
    from pathlib import Path
    return json.loads((Path(__file__).resolve().parents[1] / "benchmarks" / "results" / f"{name}.json").read_text())


@pytest.mark.parametrize("name", RECIPE_RUNS)
def test_a_measured_runs_command_still_resolves_to_the_config_it_trained_with(tmp_path, name):
    import shlex
    record = _record(name)
    command, *resumes = record["commands"]
    for later in resumes:  # a resume that sets no option keeps the run's config
        options = {w for w in shlex.split(later)[2:] if w.startswith("--")}
        assert options <= {"--resume", "--out", "--no-evaluate", "--snapshots"}, later
    argv = shlex.split(command)[2:]
    out = argv.index("--out")
    del argv[out:out + 2]  # _recipe_moved gives its own
    changed = _recipe_moved(tmp_path, record, argv)
    assert not changed, f"{command}: the recipe moved (recorded, now)"


def test_the_readmes_airsim_command_trains_the_config_of_the_rules_runs(tmp_path):
    """The README's AirSim row is ``droneracing train --track airsim --seed S``; its runs were trained with
    the late-phase floor as an option before the rule took it."""
    for seed in (0, 1, 2):
        changed = _recipe_moved(tmp_path, _record(f"train_airsim_longleg_floor_falls_seed{seed}"),
                                ["--track", "airsim", "--seed", str(seed)])
        assert not changed, f"seed {seed}: the rule differs from its runs (recorded, now)"


def test_a_config_file_in_sections_with_schedules(tmp_path):
    import argparse

    import yaml

    from droneracing.core.validation import InputError
    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.learning.config import PPOConfig, Schedule
    from droneracing.learning.config_file import config_from_dict, config_to_dict
    from droneracing.learning.request import resolve
    exp = tmp_path / "exp.yaml"
    exp.write_text(yaml.safe_dump({"ppo": {"gamma": {"start": 0.98, "end": 0.99, "start_steps": 1000,
                                                     "end_steps": 3000}, "num_envs": 256},
                                   "reward": {"crash_penalty": [10, 5, 0, 2000]}, "evaluation": {"eval_laps": 2}}))
    parser = add_train_parser(argparse.ArgumentParser().add_subparsers())
    cfg = resolve(request_of(parser.parse_args(["--out", "x", "--config", str(exp), "--num-envs", "128"])))
    assert cfg.num_envs == 128 and cfg.eval_laps == 2  # the option over the file
    assert cfg.gamma == Schedule(0.98, 0.99, 1000, 3000) and float(cfg.gamma.at(2000)) == pytest.approx(0.985)
    assert float(cfg.crash_penalty.at(500)) == pytest.approx(8.75)
    assert config_from_dict(config_to_dict(cfg)) == cfg  # config.json round trip
    # Older flat files, with the sentinels the schedules replaced, mean the same.
    old = config_from_dict({"gamma": 0.98, "gamma_final": 0.99, "gamma_start_steps": 1000, "gamma_end_steps": 3000,
                            "crash_penalty_final": -1.0, "body_rate_steps": 500})
    assert old.gamma == cfg.gamma and old.crash_penalty == Schedule(5.0)
    assert old.body_rate == Schedule(0.001, 0.0, 500, 500) and float(old.body_rate.at(500)) == 0.0
    assert config_from_dict({}) == PPOConfig()
    assert config_from_dict({"curriculum": True, "track_sampler": "random"}).curriculum  # a field and a section
    with pytest.raises(InputError, match="section 'reward' has no field.*'gamma' is in section 'ppo'"):
        config_from_dict({"reward": {"gamma": 0.99}}, "exp.yaml")
    with pytest.raises(InputError, match=r"exp.yaml: field 'gamma': end_steps \(10\) must be >= start_steps"):
        config_from_dict({"ppo": {"gamma": {"start": 0.98, "end": 0.99, "start_steps": 20, "end_steps": 10}}},
                         "exp.yaml")
    with pytest.raises(InputError, match=r"field 'gamma' \(end\) must be a number in \(0, 1\), got 1.5"):
        config_from_dict({"gamma": [0.98, 1.5, 0, 10]}, "exp.yaml")


def test_every_config_field_is_in_exactly_one_section():
    import dataclasses

    from droneracing.learning.config import SECTIONS, PPOConfig
    placed = [name for names in SECTIONS.values() for name in names]
    assert sorted(placed) == sorted(f.name for f in dataclasses.fields(PPOConfig))


def test_the_settings_tables_in_the_docs_are_those_of_the_code():
    from pathlib import Path

    from droneracing.interfaces.train_options import settings_markdown
    doc = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    assert settings_markdown() in doc, "run python scripts/settings_doc.py"


def test_the_track_settings_come_from_the_tracks_data_not_its_name(tmp_path):
    import dataclasses

    import yaml

    from droneracing.core.track import TRACK_DIR, get_track
    from droneracing.learning.config import Schedule
    from droneracing.learning.recipe import settings_of_track, track_config, track_facts
    data = yaml.safe_load((TRACK_DIR / "alphapilot.yaml").read_text())
    (tmp_path / "mine.yaml").write_text(yaml.safe_dump(data))
    assert settings_of_track(str(tmp_path / "mine.yaml")) == settings_of_track("alphapilot")  # a copy: the same
    track, _ = get_track("alphapilot")
    facts = track_facts(track, 6.4)
    assert facts["longest_leg_m"] == pytest.approx(38.5, abs=0.1)
    assert facts["leg_top_speed_mps"] == pytest.approx((9.81 * (6.4 ** 2 - 1) ** 0.5 * facts["longest_leg_m"]) ** 0.5)
    own = settings_of_track("alphapilot")
    assert own["bounds_margin"] == 8.0 and own["gamma"] == Schedule(0.99) and own["total_steps"] == 300_000_000
    assert own["crash_speed"] == Schedule(0.3, 0.0, 50_000_000, 70_000_000) and own["min_log_std"] == -1.5
    assert track_config("alphapilot").crash_speed == own["crash_speed"]
    assert track_config("split_s").crash_speed == Schedule(0.0)  # a 21 m/s leg: none
    split_s = track_config("split_s")  # every fixed track: the initial noise as its floor
    assert split_s.init_log_std == split_s.min_log_std.start == -1.5
    slow = settings_of_track("alphapilot", twr=1.5)  # 11 m/s^2: no fast leg, but 3.7 s on the longest
    assert slow == {**{k: v for k, v in own.items() if k not in ("crash_penalty", "crash_speed")},
                    "gamma": Schedule(0.995, 0.99, 310_640_640, 310_640_640),
                    "approach_funnel": 4.0, "pool_success_threshold": 0.8, "pool_hysteresis": 0.2,
                    "init_log_std": -1.0, "min_log_std": Schedule(-1.0, -2.0, 310_640_640, 310_640_640),
                    "lr": Schedule(1e-3, 1e-4, 0, 310_640_640),
                    "total_steps": 370_640_640}  # the long leg's phases, not the long course's 300 M anneal
    assert facts["leg_time_s"] == pytest.approx(2 * facts["longest_leg_m"] / facts["leg_top_speed_mps"])
    assert "approach_funnel" not in own  # a 1.6 s leg: the 2 s horizon (gamma 0.99, above)
    airsim = settings_of_track("airsim")  # a 97 m leg, 2.5 s at full thrust: the 4 s horizon and the funnel
    assert airsim["gamma"] == Schedule(0.995, 0.99, 310_640_640, 310_640_640) and airsim["approach_funnel"] == 4.0
    horizon = airsim["gamma"]  # 4 s, then 2 s once the laps are flown
    assert float(horizon.at(310_000_000)) == pytest.approx(0.995) and float(horizon.at(320e6)) == pytest.approx(0.99)
    rate = track_config("airsim")  # the annealed constant's rate over the main phase, its least in the late one
    assert rate.total_steps == 370_640_640 and float(rate.lr.at(0)) == pytest.approx(1e-3)
    assert float(rate.lr.at(155_320_320)) == pytest.approx(5.5e-4) and float(rate.lr.at(340e6)) == pytest.approx(1e-4)
    assert float(rate.gamma.at(rate.total_steps - 1)) == pytest.approx(0.99)  # a default run reaches the late phase
    assert airsim["pool_success_threshold"] == 0.8 and airsim["pool_hysteresis"] == 0.2
    assert airsim["init_log_std"] == airsim["min_log_std"].start == -1.0  # the long leg's wider noise,
    assert float(rate.min_log_std.at(310_000_000)) == -1.0 and float(rate.min_log_std.at(320e6)) == -2.0  # then less
    assert "pool_hysteresis" not in own
    assert (track_config("airsim").approach_funnel == 4.0
            and track_config("airsim", approach_funnel=1.0).approach_funnel == 1.0)
    for scale, expect in ((0.4, {}), (0.8, {"gamma"}), (1.0, set(own)), (1.7, set(own) | {"approach_funnel"})):
        def scaled(p):  # horizontally, and heights above the lowest opening's reach, so no gate sinks underground
            return [scale * p[0], scale * p[1], 1.0 + scale * (p[2] - 1.0)]
        small = data | {"gates": [g | {"position": scaled(g["position"])} for g in data["gates"]],
                        "start": {"position": scaled(data["start"]["position"])}}
        (tmp_path / "s.yaml").write_text(yaml.safe_dump(small))
        assert set(settings_of_track(str(tmp_path / "s.yaml"))) >= set(expect)
        if not expect:
            noise = {"init_log_std": -1.5, "min_log_std": -1.5}
            assert settings_of_track(str(tmp_path / "s.yaml")) == noise  # the noise alone
    random = track_config("alphapilot", track_sampler="random")  # random courses: --random-tracks' settings
    assert random == dataclasses.replace(track_config("airsim", track_sampler="random"), track="alphapilot")
    assert random.hidden == (128, 128) and random.total_steps == 100_000_000

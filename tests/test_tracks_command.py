"""`droneracing tracks`: the listing and the track rule's table of settings."""


def test_the_track_rule_table_is_the_codes_and_its_options_train_the_rule(tmp_path, capsys):
    import argparse
    import dataclasses
    import shlex
    from pathlib import Path

    import yaml

    from droneracing.core.track import TRACK_DIR, builtin_tracks
    from droneracing.interfaces.cli import main
    from droneracing.interfaces.train_commands import add_train_parser
    from droneracing.interfaces.train_options import request_of
    from droneracing.learning.config import Schedule
    from droneracing.learning.recipe import rule_markdown, settings_of_track, settings_options, track_config
    from droneracing.learning.request import check_request
    doc = (Path(__file__).resolve().parents[1] / "docs" / "training.md").read_text()
    assert rule_markdown(builtin_tracks()) in doc, "run droneracing tracks --settings"
    parser = add_train_parser(argparse.ArgumentParser().add_subparsers())
    for name in builtin_tracks():  # on Split-S, whose rule sets the noise alone, a track's options train its rule
        options = shlex.split(settings_options(settings_of_track(name)))
        given = check_request(request_of(parser.parse_args(["--track", "split_s", *options, "--out", "x", "--quiet"])))
        assert dataclasses.replace(given, track=name) == track_config(name), name
    assert settings_options({"gamma": Schedule(0.99), "min_log_std": Schedule(-1.0, -2.0, 5, 5)}) == (
        "--gamma 0.99 --min-log-std=-1.0,-2.0,5,5")  # '=' where the value starts with a minus
    data = yaml.safe_load((TRACK_DIR / "alphapilot.yaml").read_text())
    mine = tmp_path / "mine.yaml"
    mine.write_text(yaml.safe_dump({**data, "thrust_to_weight": 1.5}))  # 3.7 s on the longest leg: the long-leg rule
    capsys.readouterr()
    assert main(["tracks", "--settings", str(mine)]) == 0
    row = capsys.readouterr().out.splitlines()[2]
    assert row.startswith(f"| `{mine}` (TWR 1.5) | 235.2 m | 38.5 m |") and "--approach-funnel 4.0" in row
    assert main(["tracks", "--settings", str(mine), "--twr", "6.4"]) == 0  # another quadrotor: AlphaPilot's rule
    assert capsys.readouterr().out.splitlines()[2] == rule_markdown(["alphapilot"]).splitlines()[2].replace(
        "`alphapilot`", f"`{mine}`")
    assert main(["tracks", str(mine), "split_s"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert len(listed) == 3 and listed[1].split()[:4] == [str(mine), "11", "235.2", "1.5"]


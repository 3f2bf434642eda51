"""Result files: the mode of atomic writes, and the provenance every result records."""

import os
import subprocess
from pathlib import Path

import pytest

from droneracing.core.files import atomic_write_text, git_state, provenance, remove_stale_temporaries, write_json

ROOT = Path(__file__).resolve().parent.parent


def test_atomic_writes_get_the_mode_open_would_give(tmp_path):
    old = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "a.json", "{}")
        with open(tmp_path / "b.csv", "w") as f:
            f.write("x\n")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == (tmp_path / "b.csv").stat().st_mode & 0o777 == 0o644


def test_stale_temporaries_are_removed_and_nothing_else(tmp_path):
    (tmp_path / ".checkpoint.msgpack.abc123.tmp").write_bytes(b"half")
    (tmp_path / "checkpoint.msgpack").write_bytes(b"whole")
    assert [p.name for p in remove_stale_temporaries(tmp_path)] == [".checkpoint.msgpack.abc123.tmp"]
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.msgpack"]


@pytest.mark.skipif(not (ROOT / ".git").exists(), reason="not a git checkout")
def test_provenance_names_the_commit_and_the_config(tmp_path):
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    p = provenance(7, {"lr": 0.001})
    assert p["git"]["commit"] == head == git_state()["commit"] and isinstance(p["git"]["dirty"], bool)
    assert p["seed"] == 7 and p["config"] == {"lr": 0.001} and p["device_count"] >= 1
    assert p["versions"]["droneracing"] and p["versions"]["jax"]
    write_json(tmp_path / "r.json", p)  # JSON-serialisable as it is
    assert p["command"]  # the command line that made it


def test_every_result_file_records_a_clean_commit_or_is_listed_as_legacy():
    record = (ROOT / "docs" / "experiments.md").read_text()
    legacy = record[record.index("## Legacy result files"):]
    unlisted = []
    for f in sorted((ROOT / "benchmarks" / "results").glob("*.json")):
        text = f.read_text()
        if ('"commit"' not in text or '"dirty": true' in text) and f"`{f.name}`" not in legacy:
            unlisted.append(f.name)
    assert unlisted == []

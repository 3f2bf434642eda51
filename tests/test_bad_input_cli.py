"""Every bad input of tests/bad_inputs.py: one line on stderr, naming the problem, exit status 2, nothing written."""

from pathlib import Path

import pytest
from bad_inputs import CASES, run_case

DOC = (Path(__file__).resolve().parent.parent / "docs" / "bad_inputs.md").read_text()


@pytest.mark.parametrize("case", CASES, ids=[f"{c.group}: {c.what}" for c in CASES])
def test_bad_input_is_one_line_and_exit_2(case, tmp_path):
    code, err = run_case(case, tmp_path)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert case.needle in lines[0], lines[0]
    if case.creates_nothing:
        assert not Path(case.creates_nothing.replace("{d}", str(tmp_path))).exists()
    printed = lines[0].replace(str(tmp_path), "D").replace("|", "/")
    assert f"| {case.what} |" in DOC and f"| {printed} | 2 |" in DOC, "docs/bad_inputs.md is out of date"


def test_the_docs_table_has_every_case():
    assert len(CASES) >= 30 and DOC.count("\n| ") - 1 == len(CASES)

"""Heavy optional libraries load only in the modules that use them."""

import functools
import json
import subprocess
import sys

HEAVY = ("casadi", "tensorboardX", "matplotlib")


@functools.cache
def _loaded_after(statement: str) -> dict[str, bool]:
    """Which of HEAVY are in sys.modules after running ``statement`` in a fresh interpreter."""
    code = f"import json, sys\n{statement}\nprint(json.dumps({{m: m in sys.modules for m in {HEAVY!r}}}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1])


def _core() -> dict[str, bool]:
    return _loaded_after("import droneracing, droneracing.core.env, droneracing.learning.train")


def test_env_and_trainer_do_not_import_casadi_or_tensorboardx():
    assert (_core()["casadi"], _core()["tensorboardX"]) == (False, False)


def test_env_and_trainer_do_not_import_matplotlib():
    assert _core()["matplotlib"] is False


def test_the_probe_sees_an_import():
    # The checks above would pass vacuously if the probe could not see imports at all.
    assert _loaded_after("import casadi")["casadi"] is True

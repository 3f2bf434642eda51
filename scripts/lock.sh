#!/usr/bin/env bash
# Regenerate requirements.lock: install the project with every extra except cuda into a
# fresh virtual environment, within pyproject.toml's ranges, and write the exact versions pip chose.
# Usage: scripts/lock.sh [VENV_DIR]   (run with Python 3.11 on Linux x86_64; the lock is for the CPU)
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${1:-$(mktemp -d)/venv}"
python="${PYTHON:-python3.11}"
# Every extra in pyproject.toml but cuda (JAX's GPU wheels). The test extra holds stable-baselines3
# for its example's test: torch's default Linux wheel brings its CUDA libraries (about 3 GB).
extras="$("$python" -c '
import tomllib
extras = tomllib.load(open("pyproject.toml", "rb"))["project"].get("optional-dependencies", {})
print(",".join(name for name in extras if name != "cuda"))')"
"$python" -m venv "$venv"
"$venv/bin/pip" install --quiet --upgrade pip
"$venv/bin/pip" install --quiet -e ".[$extras]"
{
    echo "# Exact versions of droneracing[$extras] and everything they pull in, as tested"
    echo "# (Python $("$venv/bin/python" -c 'import platform; print(platform.python_version())'), Linux x86_64, CPU)."
    echo "# Install: pip install -r requirements.lock && pip install --no-deps -e ."
    echo "# Regenerate after changing pyproject.toml's dependencies: scripts/lock.sh"
    "$venv/bin/pip" freeze --exclude-editable | grep -v '^#'
} > requirements.lock
echo "wrote requirements.lock from $venv"

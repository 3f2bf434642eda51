"""The C99 export: compiled with the system C compiler, it reproduces the JAX policy on 1000 observations."""

import re
import shutil
import subprocess

import numpy as np
import pytest
from test_export import CFG, _jax_actions, _observations, _run  # noqa: F401 (the fixture's run)

from droneracing.runs.export_c import HEADER, SOURCE
from droneracing.runs.run import export_run

HARNESS = r"""
#include <stdio.h>
#include "droneracing_policy.h"
int main(void) {
    float obs[DRONERACING_OBS_DIM], action[DRONERACING_ACT_DIM];
    while (fread(obs, sizeof(float), DRONERACING_OBS_DIM, stdin) == DRONERACING_OBS_DIM) {
        droneracing_act(obs, action);
        fwrite(action, sizeof(float), DRONERACING_ACT_DIM, stdout);
    }
    return 0;
}
"""
CC = shutil.which("cc") or shutil.which("gcc")


def _compiled(tmp_path, source_dir):
    (tmp_path / "main.c").write_text(HARNESS)
    binary = tmp_path / "policy"
    subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", f"-I{source_dir}",
                    str(tmp_path / "main.c"), str(source_dir / SOURCE), "-lm", "-o", str(binary)], check=True,
                   capture_output=True, text=True)
    return binary


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    import dataclasses
    return {"tanh": _run(tmp_path_factory, CFG), "linear": _run(tmp_path_factory, dataclasses.replace(CFG,
                                                                                                     tanh_mean=False))}


@pytest.mark.skipif(CC is None, reason="no C compiler on this machine")
@pytest.mark.parametrize("kind", ["tanh", "linear"])
def test_the_compiled_policy_matches_the_jax_policy(runs, kind, tmp_path):
    run = runs[kind]
    out = export_run(run["dir"], "c")
    header = (out / HEADER).read_text()
    obs_dim = run["trainer"].env.cfg.obs_size
    assert f"#define DRONERACING_OBS_DIM {obs_dim}\n" in header
    assert "void droneracing_act(const float *obs, float *action);" in header
    assert "malloc" not in (out / SOURCE).read_text()
    obs = _observations(run["stats"], n=1000)
    done = subprocess.run([str(_compiled(tmp_path, out))], input=obs.astype("<f4").tobytes(), capture_output=True,
                          check=True)
    actions = np.frombuffer(done.stdout, "<f4").reshape(1000, 4)
    ref = _jax_actions(run, obs)
    assert np.abs(actions - ref).max() <= 1e-5
    assert ref.std(axis=0).min() > 0.2  # the actions vary: the comparison has teeth
    thrust = float(re.search(r"DRONERACING_THRUST_MAX_N ([0-9.e+-]+)f", header).group(1))
    assert thrust == pytest.approx(float(run["trainer"].env_params.quad.thrust_max), rel=1e-6)

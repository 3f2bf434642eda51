"""A run's deterministic policy as dependency-free C99: a header and a source for a flight controller.

The header declares exactly::

    #define DRONERACING_OBS_DIM <n>
    #define DRONERACING_ACT_DIM 4
    void droneracing_act(const float *obs, float *action);

``droneracing_act`` computes what the ONNX and npz exports compute (:mod:`droneracing.runs.export`):
the observation's z-score clipped to +-obs_clip, the actor's tanh layers, the final clip of the four
rotor commands to [-1, 1]. float32 throughout, weights as ``static const float`` arrays, no heap, no
state: call it at the control rate with the observation of :mod:`droneracing.core.observation`. A
command a in [-1, 1] is rotor thrust ``THRUST_MIN + (a + 1) / 2 (THRUST_MAX - THRUST_MIN)`` newtons
(the header's DRONERACING_THRUST_MIN_N / _MAX_N, the quadrotor the policy was trained on). A policy of
the rate interface (``DRONERACING_ACTION_RATE 1``) commands instead the collective thrust
``4 (THRUST_MIN + (a0 + 1) / 2 (THRUST_MAX - THRUST_MIN)) / MASS`` m/s^2 and the body rates
``a1..a3 * DRONERACING_MAX_RATE_X/_Y/_Z`` rad/s, for the flight controller's rate loop.
"""

from __future__ import annotations

import json

import numpy as np

from droneracing.runs.folded import ExportedPolicy

HEADER = "droneracing_policy.h"
SOURCE = "droneracing_policy.c"


def _lit(value: float) -> str:
    """A float32 value as a C float literal that reads back to the same float ("%.9g" round-trips float32)."""
    text = f"{float(np.float32(value)):.9g}"
    if not np.isfinite(np.float32(value)):
        raise ValueError(f"the policy holds a non-finite number ({text}): it cannot be exported")
    return (text if any(c in text for c in ".e") else text + ".0") + "f"


def _floats(values: np.ndarray, per_line: int = 8) -> str:
    """float32 values as C float literals (:func:`_lit`)."""
    flat = [_lit(v) for v in np.asarray(values, np.float32).ravel()]
    rows = [", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line)]
    return ",\n    ".join(rows)


def c_header(policy: ExportedPolicy, thrust_min: float, thrust_max: float, metadata: dict, mass: float,
             max_rate: tuple[float, float, float] | None = None) -> str:
    """The header: the interface and the policy's provenance as a comment; ``max_rate`` for a policy
    of the rate interface (None: rotor commands)."""
    about = json.dumps(metadata, sort_keys=True)[:2000].replace("*/", "* /")
    rate = "" if max_rate is None else "".join(
        f"#define DRONERACING_MAX_RATE_{axis} {_lit(v)}  /* rad/s at a command of 1 */\n"
        for axis, v in zip("XYZ", max_rate))
    what = ("4 rotor commands in [-1, 1]" if max_rate is None else
            "collective thrust and body rates x, y, z, each in [-1, 1]")
    return f"""/* droneracing policy, exported for a flight controller. Generated; do not edit.
 * {about}
 */
#ifndef DRONERACING_POLICY_H
#define DRONERACING_POLICY_H

#define DRONERACING_OBS_DIM {policy.obs_mean.shape[0]}
#define DRONERACING_ACT_DIM 4
#define DRONERACING_THRUST_MIN_N {_lit(thrust_min)}
#define DRONERACING_THRUST_MAX_N {_lit(thrust_max)}
#define DRONERACING_MASS_KG {_lit(mass)}
#define DRONERACING_ACTION_RATE {0 if max_rate is None else 1}  /* 0: rotor commands; 1: collective and body rates */
{rate}
#ifdef __cplusplus
extern "C" {{
#endif

/* obs: DRONERACING_OBS_DIM floats (droneracing.core.observation); action: {what}. */
void droneracing_act(const float *obs, float *action);

#ifdef __cplusplus
}}
#endif

#endif
"""


def c_source(policy: ExportedPolicy) -> str:
    """The source: constant weights, the z-score, the layers and the clip."""
    widths = [k.shape[1] for k in policy.kernels]
    shape = " -> ".join(map(str, [policy.kernels[0].shape[0], *widths]))
    parts = [f"/* droneracing policy: {len(widths)} layers {shape}. Generated; do not edit. */",
             f'#include <math.h>\n#include "{HEADER}"\n',
             f"#define WIDEST {max(widths + [policy.obs_mean.shape[0]])}",
             f"static const float OBS_MEAN[{policy.obs_mean.size}] = {{\n    {_floats(policy.obs_mean)}}};",
             f"static const float OBS_STD[{policy.obs_std.size}] = {{\n    {_floats(policy.obs_std)}}};",
             f"static const float OBS_CLIP = {_lit(policy.obs_clip)};"]
    for i, (kernel, bias) in enumerate(zip(policy.kernels, policy.biases)):
        parts.append(f"static const float KERNEL_{i}[{kernel.size}] = {{\n    {_floats(kernel)}}};  "
                     f"/* ({kernel.shape[0]}, {kernel.shape[1]}) row-major */")
        parts.append(f"static const float BIAS_{i}[{bias.size}] = {{\n    {_floats(bias)}}};")
    parts.append("""
/* y = x @ kernel + bias for x (n_in,), kernel (n_in, n_out) row-major; tanh unless linear. */
static void layer(const float *x, int n_in, const float *kernel, const float *bias, int n_out, int squash,
                  float *y) {
    for (int j = 0; j < n_out; ++j) {
        float sum = bias[j];
        for (int i = 0; i < n_in; ++i) sum += x[i] * kernel[i * n_out + j];
        y[j] = squash ? tanhf(sum) : sum;
    }
}
""")
    body = ["void droneracing_act(const float *obs, float *action) {",
            "    float a[WIDEST], b[WIDEST];",
            "    for (int i = 0; i < DRONERACING_OBS_DIM; ++i) {",
            "        float z = (obs[i] - OBS_MEAN[i]) / OBS_STD[i];",
            "        a[i] = z < -OBS_CLIP ? -OBS_CLIP : (z > OBS_CLIP ? OBS_CLIP : z);",
            "    }"]
    n_in, src, dst = policy.kernels[0].shape[0], "a", "b"
    for i, kernel in enumerate(policy.kernels):
        last = i == len(policy.kernels) - 1
        squash = 1 if (not last or policy.tanh_output) else 0
        out = "action" if last else dst
        body.append(f"    layer({src}, {n_in}, KERNEL_{i}, BIAS_{i}, {kernel.shape[1]}, {squash}, {out});")
        n_in, src, dst = kernel.shape[1], dst, src
    body += ["    for (int j = 0; j < DRONERACING_ACT_DIM; ++j)",
             "        action[j] = action[j] < -1.0f ? -1.0f : (action[j] > 1.0f ? 1.0f : action[j]);",
             "}"]
    return "\n".join(parts) + "\n" + "\n".join(body) + "\n"

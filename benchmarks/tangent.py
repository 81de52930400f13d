"""The Lyapunov tangent's cost against a plain step: `python -m benchmarks.tangent`.

One device, 208 lanes (the README main job's chunk), the smooth RK4 revolution map of
Table 1 at 256 steps: the warm time a revolution of the plain map and of its `jax.jvp`
(what `classify` pushes for the exponent), and, from the compiled program, the fusions and
the fused operations in the loop's body (a proxy for the work XLA emits per step; a
branch's own computations are not counted).
"""

import json
import re
import time

import jax
import jax.numpy as jnp

import rotorjax as rj
from rotorjax._analysis import smooth_revolution_map

LANES, STEPS, N_REV = 208, 256, 20


def _loop_body_counts(compiled_text):
    """(fusions, fused operations) in the body of the program's while loop."""
    computations = {
        m.group(1).lstrip("%"): m.group(2)
        for m in re.finditer(r"\n(%?[\w.\-]+) [^\n]*-> [^\n]*\{\n(.*?)\n\}", compiled_text, re.S)
    }
    body = computations[re.findall(r"while\(.*?body=%?([\w.\-]+)", compiled_text)[0]]
    called = re.findall(r"fusion\(.*?calls=%?([\w.\-]+)", body)
    ops = sum(len(re.findall(r"=\s*\S+\s+\w+\(", computations.get(c, ""))) for c in called)
    return len(called), ops


def main():
    jax.config.update("jax_enable_x64", True)
    params = rj.RotorParams()
    omegas = jnp.linspace(100.0, 900.0, LANES)
    y0 = jnp.full((LANES, 8), 1e-4)

    # `params` is an argument, as in the library's programs: closed over, it would be a
    # constant, and XLA would fold what depends on it alone.
    def plain(params, omega, y):
        return smooth_revolution_map(params, omega, STEPS, 1e-6)(y)

    def tangent(params, omega, y):
        return jax.jvp(smooth_revolution_map(params, omega, STEPS, 1e-6), (y,), (jnp.ones(8),))

    rows = {}
    for name, one_rev in (("plain", plain), ("tangent", tangent)):
        batched = jax.vmap(one_rev, in_axes=(None, 0, 0))
        compiled = jax.jit(batched).lower(params, omegas, y0).compile()
        fusions, ops = _loop_body_counts(compiled.as_text())
        jax.block_until_ready(compiled(params, omegas, y0))
        times = []
        for _ in range(3):
            start = time.perf_counter()
            for _ in range(N_REV):
                out = compiled(params, omegas, y0)
            jax.block_until_ready(out)
            times.append((time.perf_counter() - start) / N_REV)
        rows[name] = {"ms_per_rev": round(1e3 * min(times), 2), "fusions": fusions,
                      "fused_ops": ops}  # fmt: skip
        print(json.dumps({name: rows[name]}), flush=True)
    ratio = rows["tangent"]["ms_per_rev"] / rows["plain"]["ms_per_rev"]
    print(json.dumps({"tangent_over_plain": round(ratio, 2)}))


if __name__ == "__main__":
    main()

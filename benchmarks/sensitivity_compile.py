"""Where a `sensitivity_map` program's compile goes: `python -m benchmarks.sensitivity_compile`.

Compiles `_periodic_point` (shooting, the monodromy, the response's derivative) vmapped over
4 points at 64 steps a revolution, its parameters batched as `sensitivity_map` passes them
(`tests/test_seeds.py`'s maps take 8 points at these settings), in a fresh process with
JAX's cache off: the trace-and-lower and compile times, the size of the
StableHLO, and (XLA's own log, `TF_CPP_VMODULE=hlo_pass_pipeline=1,cpu_compiler=1`) the
time of HLO passes against LLVM code generation and the slowest passes.
"""

import collections
import json
import os
import re
import subprocess
import sys
import time

_UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0, "min": 60.0}
#: XLA's log lines of the program's two compile phases (HLO passes, then LLVM's code).
_PHASES = {
    "hlo_passes_s": r"Running HLO passes on \[jit__lambda\] for CPU",
    "llvm_s": r"Compiling \[jit__lambda\] for CPU using JIT",
}


def _measure() -> dict:
    import jax
    import jax.numpy as jnp

    import rotorjax as rj
    from rotorjax import _sensitivity

    jax.config.update("jax_enable_x64", True)
    opts = _sensitivity._Options(
        wrt=("E_coating", "k_s"), response="max_normal_force", period=1, steps_per_rev=64,
        n_transient=300, n_record=16, max_steps=50, rtol=1e-12, atol=1e-15,
        epsilon=jnp.asarray(rj.DEFAULT_EPSILON), width=None,
    )  # fmt: skip
    omegas = jnp.array([440.0, 480.0, 500.0, 540.0])
    # The parameters are an argument, every leaf batched, as `sensitivity_map` passes them:
    # closed over, they would be constants that XLA folds.
    params = jax.tree.map(lambda x: jnp.broadcast_to(x, omegas.shape), rj.RotorParams())
    seeds = jnp.tile(jnp.zeros(8).at[0].set(1e-4), (omegas.size, 1))
    program = jax.jit(jax.vmap(lambda p, omega, y: _sensitivity._periodic_point(p, omega, y,
                                                                                opts)))  # fmt: skip
    start = time.perf_counter()
    lowered = program.lower(params, omegas, seeds)
    lowered_at = time.perf_counter()
    lowered.compile()
    text = lowered.as_text()
    return {"trace_and_lower_s": lowered_at - start,
            "compile_s": time.perf_counter() - lowered_at,
            "stablehlo_lines": text.count("\n"),
            "while_loops": text.count("stablehlo.while")}  # fmt: skip


def _passes(log: str) -> tuple[dict, dict]:
    """(the program's HLO-pass and LLVM times, its slowest passes) from XLA's log (s)."""
    totals, phases, active = collections.Counter(), {}, False
    for line in log.splitlines():
        module = re.search(r"Running HLO pass pipeline on module (\S+):", line)
        if module:
            active = module.group(1).startswith("jit__lambda")
        timed = re.search(r"HLO pass: (\S+) time: ([\d.]+) (us|ms|s|min) \(", line)
        if timed and active:
            totals[timed.group(1)] += float(timed.group(2)) * _UNITS[timed.group(3)]
        for phase, pattern in _PHASES.items():
            found = re.search(pattern + r" time: ([\d.]+) (us|ms|s|min) \(", line)
            if found:
                phases[phase] = float(found.group(1)) * _UNITS[found.group(2)]
    return phases, dict(totals.most_common(8))


def main():
    if "--measure" in sys.argv:
        print(json.dumps(_measure()))
        return
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false", "TF_CPP_MIN_LOG_LEVEL": "0",
           "TF_CPP_VMODULE": "hlo_pass_pipeline=1,cpu_compiler=1"}  # fmt: skip
    run = subprocess.run([sys.executable, "-m", "benchmarks.sensitivity_compile", "--measure"],
                         capture_output=True, text=True, env=env, check=True)  # fmt: skip
    result = json.loads(run.stdout.strip().splitlines()[-1])
    phases, slowest = _passes(run.stderr)
    print(json.dumps({**result, **phases, "slowest_passes_s": slowest}, indent=1))


if __name__ == "__main__":
    main()

"""XLA's CPU fusion emitters (session 31) and its parallel codegen split (session 32)
against the compile: `python -m benchmarks.fusion_emitters [--compare split]`.

`--compare emitters` (the default): XLA's CPU compiler emits each fusion as a kernel, by
default through its MLIR fusion emitters (`--xla_cpu_use_fusion_emitters=true`); rotorjax
asks for its LLVM IR emitters (`=false`, `rotorjax._platform.use_fast_fusion_emitters`).
`--compare split`: XLA splits the LLVM module of a program's kernels beside its loops into
`--xla_cpu_parallel_codegen_split_count` parts (32 by default), each compiled on its own;
against one part. Every round runs a fresh process (no compilation cache) that compiles,
under each setting in turn (`compiler_options`, the same lowered programs; the order
alternates over the rounds):

- `kernels`: a program of `N_KERNELS` independent scalar kernels (a square root, a product
  and a quotient each), what a kernel costs that holds almost no work;
- `solve` and `exponents`: the README main job's two programs on one device, a chunk of
  208 points: the solve with its classification, and the Lyapunov tangent.

It reports each compile's wall and CPU time (the process's, all threads), and the medians.
The machine is shared: compare the settings within one run.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parent.parent
#: Scalar kernels in the `kernels` program.
N_KERNELS = 80
#: What `--compare` sets per compile: (XLA's debug option, {label: value}), XLA's default first.
COMPARISONS = {
    "emitters": ("xla_cpu_use_fusion_emitters", {"MLIR (XLA's default)": True, "LLVM IR": False}),
    "split": ("xla_cpu_parallel_codegen_split_count", {"32 parts (XLA's default)": 32,
                                                       "one part": 1}),
}  # fmt: skip

_CHILD = f"""
import json, resource, sys, time
import numpy as np
import jax, jax.numpy as jnp
import rotorjax as rj
from rotorjax._batching import _every_point, point_function
from rotorjax._bifurcation import _Settings, _exponent_point, _independent_point
from rotorjax._solver import solver_config

settings = _Settings(cfg=solver_config().resolved(), converge=False, max_transient=3000,
                     chunk=100, lyapunov=False, n_lyapunov=100)
shared, n = (rj.RotorParams(), None, settings), 208
rows = (np.linspace(100.0, 900.0, n), np.zeros((n, 8)))
solved = {{"y_final": np.zeros((n, 8)), "period": np.zeros(n, int),
          "settling_period": np.zeros(n, int)}}
solve, exponents = (point_function(f, parameter="omega")
                    for f in (_independent_point, _exponent_point))
kernels = lambda x: [jnp.sqrt(x[i]) * (i + 1.5) / (x[i + 1] + 2.0) for i in range({N_KERNELS})]
lowered = {{
    "kernels": jax.jit(kernels).lower(jnp.arange(200.0)),
    "solve": jax.jit(lambda s, b: _every_point(solve, s, b)).lower(shared, rows),
    "exponents": jax.jit(lambda s, b: _every_point(exponents, s, b)).lower(shared,
                                                                           (rows, solved)),
}}


def cpu():
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


out = {{}}
option, settings = sys.argv[1], json.loads(sys.argv[2])
for label, value in settings:
    for name, program in lowered.items():
        wall, used = time.perf_counter(), cpu()
        program.compile(compiler_options={{option: value}})
        out[f"{{name}} {{label}}"] = (time.perf_counter() - wall, cpu() - used)
print(json.dumps(out))
"""


def _round(k: int, compare: str) -> dict:
    option, settings = COMPARISONS[compare]
    order = list(settings.items())[:: -1 if k % 2 == 0 else 1]
    run = subprocess.run([sys.executable, "-c", _CHILD, option, json.dumps(order)], cwd=ROOT,
                         text=True, capture_output=True, env=_environment())  # fmt: skip
    if run.returncode != 0:
        raise RuntimeError(run.stderr[-3000:])
    return json.loads(run.stdout.strip().splitlines()[-1])


def _environment() -> dict:
    # No compilation cache, one device; the process's own setting is overridden per compile.
    return dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false", ROTORJAX_HOST_DEVICES="1")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=4, help="rounds (fresh processes)")
    parser.add_argument("--compare", choices=COMPARISONS, default="emitters")
    args = parser.parse_args(argv)
    rounds = []
    for k in range(args.repeats):
        rounds.append(_round(k, args.compare))
        print(f"round {k + 1}:", {key: [round(x, 3) for x in v] for key, v in rounds[-1].items()},
              flush=True)  # fmt: skip
    print(f"\n| program | {args.compare} | compile wall (s) | compile CPU (s) | median CPU (s) |")
    print("|---|---|---|---|---|")
    for name in ("kernels", "solve", "exponents"):
        for label in COMPARISONS[args.compare][1]:
            times = [r[f"{name} {label}"] for r in rounds]
            walls = ", ".join(f"{wall:.3f}" for wall, _ in times)
            cpus = ", ".join(f"{used:.3f}" for _, used in times)
            median = statistics.median(used for _, used in times)
            print(f"| {name} | {label} | {walls} | {cpus} | {median:.3f} |")


if __name__ == "__main__":
    main()

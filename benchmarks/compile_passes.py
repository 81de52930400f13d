"""Where XLA's CPU compile of the README main job goes, by HLO pass and by LLVM module:
`python -m benchmarks.compile_passes`.

Each run is a fresh process that calls `rotorjax.bifurcation` on the main job's 401 speeds
(from Python: its two programs compile one after the other), with XLA's own timers logged
(`TF_CPP_VMODULE=hlo_pass_pipeline=1,ir_compiler=2`). Reported, as medians over
`--repeats`: the HLO passes' total time (single-threaded), the part of the partitioners
(`shardy-xla`, `spmd-partitioning`, `sharding-propagation`), the number of LLVM modules
(one per XLA kernel) and their compile times: all, the two loop kernels, and the rest.
Variants: JAX's default partitioner (Shardy) and GSPMD (`JAX_USE_SHARDY_PARTITIONER=0`,
which XLA warns is deprecated); with `--before DIR` (a source tree) that code with Shardy
too, interleaved, through `PYTHONPATH`.
"""

import argparse
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path

_JOB = """
import numpy as np, rotorjax as rj
rj.bifurcation(rj.RotorParams(), np.linspace(100, 900, 401))
"""
_PASS = re.compile(r"HLO pass: (\S+) time: ([0-9.]+) (us|ms|s) ")
_MODULE = re.compile(r"Compiled LLVM module: (\S+) time: ([0-9.]+) (us|ms|s) ")
_SECONDS = {"us": 1e-6, "ms": 1e-3, "s": 1.0}
PARTITIONER_PASSES = ("shardy-xla", "spmd-partitioning", "sharding-propagation")
#: The loop kernels: the two largest modules, the solves' loop and the exponents' tangent.
N_LOOP_KERNELS = 2


def run(environ: dict, pythonpath: str | None = None) -> dict:
    """One fresh main job's compile: pass and module times (s) from XLA's log."""
    env = {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "0",
           "TF_CPP_VMODULE": "hlo_pass_pipeline=1,ir_compiler=2", **environ}  # fmt: skip
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    log = subprocess.run([sys.executable, "-c", _JOB], env=env, capture_output=True, text=True,
                         check=True, cwd="/").stderr  # fmt: skip
    passes = [(m[1], float(m[2]) * _SECONDS[m[3]]) for m in _PASS.finditer(log)]
    modules = sorted((float(m[2]) * _SECONDS[m[3]] for m in _MODULE.finditer(log)), reverse=True)
    return {
        "passes": sum(t for _, t in passes),
        "partitioners": sum(t for name, t in passes if name in PARTITIONER_PASSES),
        "modules": len(modules),
        "llvm": sum(modules),
        "loop_kernels": sum(modules[:N_LOOP_KERNELS]),
        "other_kernels": sum(modules[N_LOOP_KERNELS:]),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--before", type=Path, default=None, help="a source tree to compare")
    args = parser.parse_args(argv)
    variants = {"Shardy": ({}, None), "GSPMD": ({"JAX_USE_SHARDY_PARTITIONER": "0"}, None)}
    if args.before is not None:
        variants["before"] = ({}, str(args.before.resolve()))
    rows = {name: [] for name in variants}
    for k in range(args.repeats):
        for name in list(variants) if k % 2 == 0 else list(variants)[::-1]:
            rows[name].append(run(*variants[name]))
            print(name, rows[name][-1], flush=True)
    print("| variant | HLO passes (s) | of which partitioners (s) | LLVM modules "
          "| LLVM, all (s) | the two loop kernels (s) | the other kernels (s) |\n"
          "|---|---|---|---|---|---|---|")  # fmt: skip
    for name, runs in rows.items():
        med = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
        print(
            f"| {name} | {med['passes']:.2f} | {med['partitioners']:.2f} | "
            f"{med['modules']:.0f} | {med['llvm']:.2f} | {med['loop_kernels']:.2f} | "
            f"{med['other_kernels']:.2f} |"
        )


if __name__ == "__main__":
    main()

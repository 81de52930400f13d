"""The README main job's XLA compile, one program against two: `python -m benchmarks.compile_split`.

`bifurcation` runs the solve and the classification (the Lyapunov tangent) as two programs
(`map_in_chunks(then=...)`), which the command line compiles side by side. This measures,
each in a fresh process with JAX's persistent cache off, on the main job's batch (401
speeds from rest on every local device): the one program of the two stages composed, the
two compiled one after the other, and the two compiled in two threads. The modes alternate,
`--repeats` times; the wall time of compiling only (tracing and lowering are reported apart).
"""

import argparse
import json
import os
import subprocess
import sys
import threading
import time

MODES = ("one program", "two in turn", "two side by side")


def _measure(mode: str) -> dict:
    import jax
    import numpy as np
    from jax.sharding import NamedSharding, PartitionSpec

    import rotorjax as rj
    from rotorjax import _batching, _bifurcation
    from rotorjax._solver import solver_config

    jax.config.update("jax_enable_x64", True)
    settings = _bifurcation._Settings(cfg=solver_config().resolved(), converge=False,
                                      max_transient=3000, chunk=100, lyapunov=True,
                                      n_lyapunov=100)  # fmt: skip
    mesh = _batching.local_mesh()
    chunk, _ = _batching.chunk_layout(401, mesh.size)
    n = chunk * mesh.size
    batch = NamedSharding(mesh, PartitionSpec("batch"))
    inputs = jax.device_put((np.linspace(100.0, 900.0, n), np.zeros((n, 8))), batch)
    replicated = NamedSharding(mesh, PartitionSpec())
    shared = jax.device_put((rj.RotorParams(), None, settings), replicated)
    sharded = jax.jit(_batching._sharded_call._fn, static_argnums=(0, 1))

    def lower(stage, batched):
        return sharded.lower(stage, mesh, shared, batched)

    start = time.perf_counter()
    if mode == MODES[0]:
        programs = [lower(_batching.point_function(_composed, parameter="omega"), inputs)]
    else:
        solve = lower(_batching.point_function(_bifurcation._independent_solve,
                                               parameter="omega"), inputs)  # fmt: skip
        first = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype, sharding=batch),
                             solve.out_info)  # fmt: skip
        classes = _batching.point_function(_bifurcation._independent_classes, parameter="omega")
        programs = [solve, lower(classes, (inputs, first))]
    lowered = time.perf_counter()
    seconds = [0.0] * len(programs)

    def compile_one(k):
        begin = time.perf_counter()
        programs[k].compile()
        seconds[k] = time.perf_counter() - begin

    if mode == MODES[2]:
        threads = [threading.Thread(target=compile_one, args=(k,)) for k in range(2)]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    else:
        for k in range(len(programs)):
            compile_one(k)
    return {"mode": mode, "trace_and_lower_s": lowered - start,
            "compile_wall_s": time.perf_counter() - lowered, "each_s": seconds}  # fmt: skip


def _composed(shared, batched, *, parameter):
    """The two stages in one program, as `bifurcation`'s continuation runs them."""
    from rotorjax import _bifurcation

    params, omega, settings = shared
    return _bifurcation._point_function(params, parameter, omega, settings)(*batched)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--mode", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.mode:
        print(json.dumps(_measure(args.mode)))
        return
    env = {**os.environ, "JAX_ENABLE_COMPILATION_CACHE": "false"}
    rows = []
    for _ in range(args.repeats):
        for mode in MODES:
            run = subprocess.run([sys.executable, "-m", "benchmarks.compile_split", "--mode", mode],
                                 capture_output=True, text=True, env=env, check=True)  # fmt: skip
            rows.append(json.loads(run.stdout.strip().splitlines()[-1]))
            row = rows[-1]
            each = ", ".join(f"{s:.2f}" for s in row["each_s"])
            print(f"{mode:>17}: trace+lower {row['trace_and_lower_s']:.2f} s, "
                  f"compile {row['compile_wall_s']:.2f} s wall ({each})", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()

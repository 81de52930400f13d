"""RK4's four stages as a loop of one field evaluation, against the stages written out (tried
in session 24, not landed): `python -m benchmarks.stage_loop`.

The library writes RK4's stages out, so XLA compiles the vector field (and the contact law)
four times a step, and a tangent or a Jacobian four times more. Here `rk4_phased` is
replaced, in a fresh process, by a `fori_loop` over the stages (the stage's shift, weight
and forcing phase read from arrays), and each variant is measured from an empty cache:

- the README main job in the process (`rotorjax --no-cache bifurcation --json`): its XLA
  compile (JAX's log), wall time and motion counts;
- one shooting call (`find_periodic_orbit`, 64 steps a revolution): its XLA compile;
- whether the results depend on the lanes beside them: a small bifurcation (16 speeds,
  exponents included) in one chunk of 16 and in two of 8, on one device: by default (loops
  as single kernels), with `ROTORJAX_CPU_LOOP_KERNELS=off`, and without XLA's
  concurrency-optimized scheduler. The library holds its results to the last bit whatever
  the chunks (`tests/test_devices.py`).

The main job runs twice in its process: `first_s` with the compile, `again_s` compiled.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

from .cli_startup import CHILD_LOG_SETUP

#: Run in the child before rotorjax traces anything: the stage loop in place of the stages.
_PATCH = """
import jax, jax.numpy as jnp
from rotorjax._solver import _rk4
_written_out = _rk4.rk4_phased

def _stage_loop(field, y, h, start, half, end, k1=None):
    if k1 is not None:  # the located step shares its k1: as the library writes it
        return _written_out(field, y, h, start, half, end, k1)
    phases = jax.tree_util.tree_map(lambda *p: jnp.stack(p), start, half, half, end)
    shifts, weights = h * jnp.asarray((0.0, 0.5, 0.5, 1.0)), jnp.asarray((1.0, 2.0, 2.0, 1.0))

    def stage(i, carry):
        k_before, total = carry
        phase = jax.tree_util.tree_map(lambda p: p[i], phases)
        k = field(_rk4._axpy(y, shifts[i], k_before), phase)
        return k, _rk4._axpy(total, weights[i], k)

    zeros = tuple(jnp.zeros_like(yi) for yi in y)
    _, total = jax.lax.fori_loop(0, 4, stage, (zeros, zeros))
    return tuple(yi + h / 6 * ki for yi, ki in zip(y, total, strict=True))

_rk4.rk4_phased = _stage_loop
"""

_MEASURE = """
import contextlib, io, json, re, sys, time
jax.config.update("jax_enable_x64", True)
import numpy as np
import rotorjax as rj
if sys.argv[1] == "loop":
    exec(PATCH)

def xla(name):
    matches = (re.match(XLA_COMPILE_LOG, r) for r in records)
    return sum(float(m["seconds"]) for m in matches if m and m["program"] == f"jit({name})")

out = {}
if sys.argv[2] == "main_job":
    from rotorjax._cli._main import main
    start, stdout = time.perf_counter(), io.StringIO()
    with contextlib.redirect_stdout(stdout):
        main(["--no-cache", "bifurcation", "--json", "--out", sys.argv[3]])
    first = time.perf_counter() - start
    with contextlib.redirect_stdout(io.StringIO()):  # again, compiled: the run and writing
        start = time.perf_counter()
        main(["--no-cache", "bifurcation", "--json", "--out", sys.argv[3]])
    out = {"first_s": first, "again_s": time.perf_counter() - start,
           "xla_s": xla("_sharded_call"),
           "motion_counts": json.loads(stdout.getvalue())["motion_counts"]}
elif sys.argv[2] == "shooting":
    y = np.array([2.3e-3, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    orbit = rj.find_periodic_orbit(rj.RotorParams(), 500.0, y, steps_per_rev=64)
    out = {"xla_s": xla("_find_periodic_orbit"), "status": rj.STATUS_NAMES[int(orbit.status)],
           "multiplier": float(abs(orbit.multipliers[0]))}
else:
    runs = [rj.bifurcation(rj.RotorParams(), np.linspace(100, 200, 16), n_transient=10,
                           n_record=4, samples_per_rev=64, n_lyapunov=5, batch_size=size)
            for size in (16, 8)]
    lyapunov = [ds.lyapunov.values.ravel() for ds in runs]
    out = {"samples_same": bool(np.array_equal(runs[0].poincare, runs[1].poincare)),
           "exponents_differ_at": np.flatnonzero(lyapunov[0] != lyapunov[1]).tolist(),
           "exponent_difference": float(np.max(np.abs(lyapunov[0] - lyapunov[1])))}
print("RESULT " + json.dumps(out))
"""


def _child(variant, what, environ=None):
    with tempfile.TemporaryDirectory() as folder:
        env = dict(os.environ, ROTORJAX_HOST_DEVICES="1" if what == "lanes" else "auto",
                   JAX_ENABLE_COMPILATION_CACHE="false", **(environ or {}))  # fmt: skip
        code = f"PATCH = {_PATCH!r}\n{CHILD_LOG_SETUP}{_MEASURE}"
        run = subprocess.run([sys.executable, "-c", code, variant, what, folder], env=env,
                             cwd=folder, capture_output=True, text=True, check=True)  # fmt: skip
    line = [x for x in run.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line.removeprefix("RESULT "))


#: The setting each row runs under, by name.
SETTINGS = {
    "default": {},
    "loops as kernel launches": {"ROTORJAX_CPU_LOOP_KERNELS": "off"},
    "no concurrency scheduler": {
        "XLA_FLAGS": "--xla_cpu_enable_concurrency_optimized_scheduler=false"
    },
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="rounds of the compile rows")
    args = parser.parse_args(argv)
    cases = [(v, w, "default") for _ in range(args.repeats) for v in ("written_out", "loop")
             for w in ("main_job", "shooting")]  # fmt: skip
    cases += [("loop", "main_job", "no concurrency scheduler")]
    cases += [(v, "lanes", name) for v in ("written_out", "loop") for name in SETTINGS]
    rows = []
    for variant, what, setting in cases:
        rows.append((variant, what, setting, _child(variant, what, SETTINGS[setting])))
        print(rows[-1], flush=True)
    print("| stages | measured | setting | result |\n|---|---|---|---|")
    for variant, what, setting, result in rows:
        print(f"| {variant} | {what} | {setting} | {json.dumps(result)} |")


if __name__ == "__main__":
    main()

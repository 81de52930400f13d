"""RK4's four stages as a loop of one field evaluation, where they are one: the library's
revolution maps (session 28), everywhere (tried in session 24, not landed), or nowhere
(written out, as before session 28): `python -m benchmarks.stage_loop`.

Written out, XLA compiles the vector field (and the contact law) four times a step, and a
tangent or a Jacobian four times more. The library now steps its revolution maps (the
Lyapunov tangent, shooting) by `rk4_stage_loop` and its solves by the stages written out.
Each variant is patched into a fresh process and measured from an empty cache:

- the README main job in the process (`rotorjax --no-cache bifurcation --json`): its XLA
  compile (JAX's log), wall time and motion counts;
- one shooting call (`find_periodic_orbit`, 64 steps a revolution): its XLA compile;
- whether the results depend on the lanes beside them: a small bifurcation (16 speeds,
  exponents included) in one chunk of 16 and in two of 8, on one device: by default
  (rotorjax's flags: loops as single kernels, XLA's memory-minimizing scheduler), with XLA's
  concurrency-optimized scheduler, and with `ROTORJAX_CPU_LOOP_KERNELS=off`. The library
  holds its results to the last bit whatever the chunks (`tests/test_devices.py`).

The main job runs twice in its process: `first_s` with the compile, `again_s` compiled.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

from .cli_startup import CHILD_LOG_SETUP

#: Run in the child before rotorjax traces anything, by variant.
PATCHES = {
    "revolution maps (the library)": "",
    "nowhere (written out)": """
from rotorjax._solver import _rk4
_rk4.rk4_stage_loop = lambda field, y, h, start, half, end: _rk4.rk4_phased(
    field, y, h, start, half, end)
""",
    "everywhere": """
from rotorjax._solver import _rk4
_written_out = _rk4.rk4_phased
def _everywhere(field, y, h, start, half, end, k1=None):
    if k1 is not None:  # the located step shares its k1: as the library writes it
        return _written_out(field, y, h, start, half, end, k1)
    return _rk4.rk4_stage_loop(field, y, h, start, half, end)
_rk4.rk4_phased = _everywhere
""",
}

_MEASURE = """
import contextlib, io, json, re, sys, time
jax.config.update("jax_enable_x64", True)
import numpy as np
import rotorjax as rj
exec(PATCHES[sys.argv[1]])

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
        code = f"PATCHES = {PATCHES!r}\n{CHILD_LOG_SETUP}{_MEASURE}"
        run = subprocess.run([sys.executable, "-c", code, variant, what, folder], env=env,
                             cwd=folder, capture_output=True, text=True, check=True)  # fmt: skip
    line = [x for x in run.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line.removeprefix("RESULT "))


#: The setting each row runs under, by name.
SETTINGS = {
    "default": {},
    "concurrency-optimized scheduler": {
        "XLA_FLAGS": "--xla_cpu_enable_concurrency_optimized_scheduler=true"
    },
    "loops as kernel launches": {"ROTORJAX_CPU_LOOP_KERNELS": "off"},
}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1, help="rounds of the compile rows")
    args = parser.parse_args(argv)
    cases = [(v, w, "default") for _ in range(args.repeats) for v in PATCHES
             for w in ("main_job", "shooting")]  # fmt: skip
    cases += [(v, "lanes", name) for v in PATCHES for name in SETTINGS]
    rows = []
    for variant, what, setting in cases:
        rows.append((variant, what, setting, _child(variant, what, SETTINGS[setting])))
        print(rows[-1], flush=True)
    print("| stages | measured | setting | result |\n|---|---|---|---|")
    for variant, what, setting, result in rows:
        print(f"| {variant} | {what} | {setting} | {json.dumps(result)} |")


if __name__ == "__main__":
    main()

"""What compiling their loops as single CPU kernels costs rotorjax's Newton programs:
`python -m benchmarks.newton_programs [--repeats N] [--special]` (from the repository root).

Each workload runs in a fresh process with no compilation cache, once with
`ROTORJAX_CPU_LOOP_KERNELS=all` (every loop one kernel, as before session 26) and once with
`on`, the default (the loops of shooting, continuation and special points stay XLA's
thunks), interleaved, each setting first in turn. For each: XLA's compile time (JAX's log),
the first call (tracing, compiling and running) and the same call again (compiled, run
only), and the results, which the two settings must give to rounding.

- `shooting`: `find_periodic_orbit` of the full annular rub at β = 0, ω = 500 rad/s;
- `sensitivity`: its periodic sensitivity to E1 = E2 and k_s (`method="periodic"`);
- `continuation`: the period-1 branch over 450–560 rad/s from its own seed;
- `special` (with `--special`, about a minute a process): the ks_design study's
  Neimark–Sacker point at β = 0.5 solved again, and its forward-mode derivative in ln k_s
  (`special_point_value` under `jax.jvp`, as the study's slopes);
- `sensitivity_map` (name it in `--workloads`): a 25 × 5 (ω, k_s) map of the full annular
  rub's `max_normal_force`, from the one ω = 500 rad/s seed, at sensitivity_maps' settings;
- `sensitivity_map_400` (name it too): a 20 × 20 (ω, E_coating) map of `max_normal_force`
  at β = 0 from rest, 100 transient revolutions, at the default 256 steps a revolution.

With `--before DIR` (a source tree, e.g. a `git worktree` of another commit) the two
variants are that code and this one, both with the default setting, in place of the two
settings: each process then runs in its tree, so that it imports that tree's rotorjax.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

from .cli_startup import CHILD_LOG_SETUP

ROOT = Path(__file__).resolve().parent.parent
SETTINGS = ("all", "on")

_SEED = """
import time
import jax, jax.numpy as jnp, numpy as np
import rotorjax as rj
params = rj.RotorParams()
seed = np.asarray(rj.simulate(params, 500.0, n_transient=600, n_record=2).poincare[-1])
"""

#: The maps' start, and the values compared between the variants.
_MAP = """
import time
import jax, numpy as np
import rotorjax as rj
params = rj.RotorParams()
def map_values(ds):
    return np.concatenate([ds[name].values.ravel().astype(float)
                           for name in ("value", "d_E_coating", "d_k_s", "converged", "settled")])
"""

WORKLOADS = {
    "shooting": _SEED
    + """
def call():
    orbit = rj.find_periodic_orbit(params, 500.0, seed)
    return np.asarray(orbit.y0)
""",
    "sensitivity": _SEED
    + """
def call():
    s = rj.sensitivity(params, 500.0, method="periodic", y0=seed)
    return np.concatenate([np.ravel(s.value), np.ravel(s.gradient)])
""",
    "continuation": _SEED
    + """
def call():
    ds = rj.continuation(params, "omega", 450.0, 560.0, omega=500.0, y_seed=seed)
    return np.concatenate([ds.omega.values, [ds.sizes["point"]]])
""",
    "sensitivity_map": _MAP
    + """
seed = rj.simulate(params, 500.0, n_transient=600, n_record=2, samples_per_rev=128).poincare[-1]
axes = {"omega": np.linspace(440.0, 560.0, 25), "k_s": np.geomspace(10e6, 40e6, 5)}
def call():
    return map_values(rj.sensitivity_map(params, axes, response="max_normal_force", y0=seed,
                                         n_transient=300, n_record=16, steps_per_rev=128))
""",
    # A larger map, from rest at the default steps: its shooting's run outweighs its compile.
    "sensitivity_map_400": _MAP
    + """
axes = {"omega": np.linspace(480.0, 540.0, 20), "E_coating": np.linspace(100e9, 210e9, 20)}
def call():
    return map_values(rj.sensitivity_map(params, axes, response="max_normal_force",
                                         n_transient=100))
""",
    "special": """
import sys, time
import equinox as eqx, jax, jax.numpy as jnp, numpy as np
sys.path.insert(0, ".")
import rotorjax as rj
from studies import ks_design
params, branch = ks_design.branch_at(ks_design.K_START)
kinds = list(branch.special_type.values)
index = max(i for i, kind in enumerate(kinds) if kind == "neimark_sacker")
log_k = jnp.log(jnp.asarray(params.k_s, dtype=float))
def speed(x):
    return rj.special_point_value(eqx.tree_at(lambda p: p.k_s, params, jnp.exp(x)), branch, index)
def call():
    value, slope = jax.jvp(speed, (log_k,), (jnp.ones(()),))
    return np.asarray([value, slope])
""",
}

_TIMED = """
import json, re
before = len(records)
start = time.perf_counter()
first = call()
first_s = time.perf_counter() - start
xla = sum(float(m.group("seconds")) for r in records[before:]
          for m in [re.search(XLA_COMPILE_LOG, r)] if m)
start = time.perf_counter()
again = call()
again_s = time.perf_counter() - start
assert np.array_equal(first, again, equal_nan=True)
print(json.dumps({"xla": xla, "first": first_s, "again": again_s,
                  "result": [float(x) for x in np.ravel(first)]}))
"""


def run_one(workload: str, setting: str, tree: Path = ROOT) -> dict:
    """One fresh process in `tree`: `workload` under `ROTORJAX_CPU_LOOP_KERNELS=setting`."""
    env = {**os.environ, "ROTORJAX_CPU_LOOP_KERNELS": setting, "PYTHONPATH": str(tree)}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    code = CHILD_LOG_SETUP + WORKLOADS[workload] + _TIMED
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=tree,
                          capture_output=True, text=True)  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"{workload} ({setting}): {done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _largest_relative_difference(a, b) -> float:
    pairs = [(x, y) for x, y in zip(a, b, strict=True) if x == x and y == y]
    return max((abs(x - y) / max(abs(x), abs(y), 1e-300) for x, y in pairs), default=0.0)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--special", action="store_true", help="also the special point")
    parser.add_argument("--workloads", default="shooting,sensitivity,continuation")
    parser.add_argument("--before", type=Path, default=None, help="a source tree to compare")
    args = parser.parse_args(argv)
    workloads = args.workloads.split(",") + (["special"] if args.special else [])
    if args.before is None:  # variant: (setting, tree)
        variants = {setting: (setting, ROOT) for setting in SETTINGS}
    else:
        variants = {"before": ("on", args.before.resolve()), "after": ("on", ROOT)}
    names = tuple(variants)
    runs = {(w, s): [] for w in workloads for s in names}
    for repeat in range(args.repeats):
        order = names if repeat % 2 == 0 else names[::-1]
        for workload in workloads:
            for setting in order:
                out = run_one(workload, *variants[setting])
                runs[workload, setting].append(out)
                print(
                    f"{workload:>12} {setting:>3}: XLA {out['xla']:6.2f} s, first "
                    f"{out['first']:6.2f} s, again {out['again']:6.3f} s",
                    flush=True,
                )
    print(
        "\n| workload | variant | XLA (s) | first call (s) | again, compiled (s) "
        "| results, largest relative difference |"
    )
    print("|---|---|---|---|---|---|")
    labels = {"all": "every loop (`all`)", "on": "not Newton's (`on`)"}
    for workload in workloads:
        reference = runs[workload, names[0]][0]["result"]
        for setting in names:
            done = runs[workload, setting]
            cells = [", ".join(f"{r[key]:.2f}" for r in done) for key in ("xla", "first")]
            again = statistics.median(r["again"] for r in done)
            difference = max(_largest_relative_difference(reference, r["result"]) for r in done)
            print(
                f"| {workload} | {labels.get(setting, setting)} | {cells[0]} | {cells[1]} "
                f"| {again:.3f} "
                f"| {difference:.1e} |"
            )


if __name__ == "__main__":
    main()

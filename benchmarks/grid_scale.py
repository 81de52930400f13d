"""A 10^5-trajectory grid through the chunked, sharded, resumable runner, against plain vmap.

    python -m benchmarks.grid_scale [--points 100000] [--grid omega-ic|4d] [--n-transient 16]

Both sides use W9's settings (256 fixed RK4 steps per revolution, the stroboscopic samples
kept) except the trajectory length, an option shortened by default so that the grid takes
minutes, not the ~100 of W9's 364 revolutions; the ratio is fair because both sides use the
same length. The default grid is omega (1000 speeds, 100-900 rad/s) x ic (100 starting
states): fixed parameters, like W9, so the plain reference is W9's 401 speeds in one
vmapped, sharded call, as `benchmarks._worker` runs it (parameters closed over) and with the
parameters passed as an argument, as the runner does. `--grid 4d` runs omega x beta x E1=E2 x
k_s instead, against a plain vmap of 401 points of that grid. The references are timed
before and after the grid. Every measurement runs in a fresh process with forced host
devices; the grid's peak memory is its max RSS.
"""

import argparse
import json
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ._worker import W9, run_on_devices

AXES = {
    "omega-ic": """omega = {{ start = 100.0, stop = 900.0, num = {n} }}
ic = 100
""",
    "4d": """omega = {{ start = 100.0, stop = 900.0, num = {n} }}
beta = {{ start = 0.0, stop = 0.6, num = 4 }}
E_coating = {{ start = 1e9, stop = 210e9, num = 25, log = true }}
k_s = {{ start = 2e6, stop = 200e6, num = 20, log = true }}
""",
}
#: Points per omega value of each grid.
PER_OMEGA = {"omega-ic": 100, "4d": 4 * 25 * 20}

STUDY = """# benchmarks/grid_scale.py
[axes]
{axes}
[solver]
n_transient = {n_transient}
n_record = {n_record}
samples_per_rev = 1
steps_per_rev = {steps}

[outputs]
keep = ["poincare"]

[run]
chunk_size = {chunk_size}
"""


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _study(spec):
    from rotorjax._study import GridStudy

    n = max(1, round(spec["points"] / PER_OMEGA[spec["grid"]]))
    text = STUDY.format(
        axes=AXES[spec["grid"]].format(n=n), n_transient=spec["n_transient"],
        n_record=spec["n_record"], steps=W9["steps"], chunk_size=spec["chunk_size"],
    )  # fmt: skip
    return GridStudy.from_toml(text, "grid_scale")


def _reference(spec):
    """401 points in one vmapped call sharded over the devices, timed `repeats` times.

    omega-ic: W9's speeds, the parameters closed over (as `benchmarks._worker`) and passed
    as an argument (as the runner); 4d: 401 evenly spread points of the 4-D grid."""
    import jax
    import jax.numpy as jnp
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    import rotorjax as rj

    params = rj.RotorParams()
    kwargs = dict(n_transient=spec["n_transient"], n_record=spec["n_record"], samples_per_rev=1,
                  steps_per_rev=W9["steps"])  # fmt: skip
    devices = jax.devices()
    mesh = Mesh(np.array(devices), ("batch",))
    batched, replicated = (
        NamedSharding(mesh, PartitionSpec("batch")),
        NamedSharding(mesh, PartitionSpec()),
    )
    n = W9["n_omega"]
    if spec["grid"] == "omega-ic":
        points = np.linspace(W9["omega_min"], W9["omega_max"], n)[:, None]
    else:
        study = _study(spec)
        index = np.linspace(0, study.n_points - 1, n).astype(int)
        columns = np.unravel_index(index, study.shape)
        points = np.stack(
            [study.axes[d][c] for d, c in zip(study.dims, columns, strict=True)], axis=1
        )
    points = np.concatenate([points, np.repeat(points[-1:], (-n) % len(devices), axis=0)])
    x = jax.device_put(jnp.asarray(points), batched)

    def one(p, x):
        if x.shape[0] > 1:
            p = rj.with_field(rj.with_field(p, "beta", x[1]), "k_s", x[3])
            p = rj.with_coating_modulus(p, x[2])
        return rj.simulate(p, x[0], **kwargs)

    def closed_over(x):
        sol = jax.vmap(lambda xi: one(params, xi))(x)
        return sol.poincare, sol.status

    def argument(p, x):
        sol = jax.vmap(lambda xi: one(p, xi))(x)
        return sol.poincare, sol.status

    p = jax.device_put(params, replicated)
    variants = {"argument": (jax.jit(argument).lower(p, x).compile(), (p, x))}
    if spec["grid"] == "omega-ic":
        variants["closed_over"] = (jax.jit(closed_over).lower(x).compile(), (x,))
    times = {k: [] for k in variants}
    for _ in range(spec["repeats"]):
        for name, (compiled, args) in variants.items():
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            times[name].append(time.perf_counter() - t0)
    rates = {k: n / statistics.median(v) for k, v in times.items()}
    return {"run_s": times, "trajectories": n, "rate": rates, "peak_mb": _peak_mb(),
            "devices": len(devices)}  # fmt: skip


def _grid(spec):
    """The study through `rotorjax.run_grid_study` into a fresh store."""
    from rotorjax._runner import run_grid_study

    study = _study(spec)
    store = Path(spec["store"])
    shutil.rmtree(store, ignore_errors=True)
    t0 = time.perf_counter()
    summary = run_grid_study(study, store, progress=False)
    wall = time.perf_counter() - t0
    loop_s = summary["points"] / summary["trajectories_per_s"]
    store_mb = sum(f.stat().st_size for f in store.rglob("*") if f.is_file()) / 2**20
    return {**summary, "wall_s": wall, "loop_s": loop_s, "rate": summary["trajectories_per_s"],
            "rate_with_compile": summary["points"] / wall, "peak_mb": _peak_mb(),
            "store_mb": store_mb, "dims": list(study.dims), "shape": list(study.shape)}  # fmt: skip


def _run_worker(kind, spec, devices):
    args = ["benchmarks.grid_scale", "--worker", kind, json.dumps(spec)]
    return run_on_devices(args, devices, f"{kind} worker")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.grid_scale")
    parser.add_argument("--points", type=int, default=100_000, help="grid size (about)")
    parser.add_argument("--grid", choices=tuple(AXES), default="omega-ic")
    parser.add_argument("--n-transient", type=int, default=16, help="W9: 300")
    parser.add_argument("--n-record", type=int, default=4, help="W9: 64")
    parser.add_argument("--chunk-size", type=int, default=256)
    parser.add_argument("--devices", type=int, default=2, help="forced host devices")
    parser.add_argument("--repeats", type=int, default=3, help="plain reference repeats")
    parser.add_argument("--store", default=None, help="where the grid's store goes (temp)")
    parser.add_argument("--out", default="benchmarks/results/grid_scale.json")
    parser.add_argument("--worker", nargs=2, metavar=("KIND", "SPEC"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        kind, spec = args.worker[0], json.loads(args.worker[1])
        print(json.dumps({"reference": _reference, "grid": _grid}[kind](spec)))
        return
    tmp = None
    if args.store is None:
        tmp = tempfile.mkdtemp(prefix="grid_scale-")
        args.store = str(Path(tmp) / "grid.zarr")
    spec = dict(grid=args.grid, n_transient=args.n_transient, n_record=args.n_record,
                repeats=args.repeats, points=args.points, chunk_size=args.chunk_size,
                store=args.store)  # fmt: skip
    try:
        print("plain reference ...", file=sys.stderr, flush=True)
        before = _run_worker("reference", spec, args.devices)
        print("grid ...", file=sys.stderr, flush=True)
        grid = _run_worker("grid", spec, args.devices)
        print("plain reference again ...", file=sys.stderr, flush=True)
        after = _run_worker("reference", spec, args.devices)
    finally:
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)
    plain = {k: statistics.mean([before["rate"][k], after["rate"][k]]) for k in before["rate"]}
    report = {"settings": spec, "devices": args.devices, "plain_before": before,
              "plain_after": after, "grid": grid,
              "ratio": {k: grid["rate"] / v for k, v in plain.items()}}  # fmt: skip
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))
    print(_table(report))


def _table(r):
    g, s = r["grid"], r["settings"]
    revs = s["n_transient"] + s["n_record"]
    shape = " × ".join(f"{d} {n}" for d, n in zip(g["dims"], g["shape"], strict=True))
    lines = [
        f"{revs} revolutions per trajectory (W9: 364), {W9['steps']} RK4 steps per revolution, "
        f"{r['devices']} forced host devices",
        "",
        "| run | trajectories | compile (s) | run (s) | trajectories/s | grid vs this "
        "| peak memory (MB) |",
        "|---|---|---|---|---|---|---|",
    ]
    what = {"closed_over": "parameters closed over, as benchmarks._worker",
            "argument": "parameters as an argument, as the runner"}  # fmt: skip
    for when, p in (("before", r["plain_before"]), ("after", r["plain_after"])):
        for k, times in p["run_s"].items():
            lines.append(
                f"| plain vmap, {what[k]}, {when} (median of {len(times)}) | {p['trajectories']} "
                f"| – | {statistics.median(times):.2f} | {p['rate'][k]:.1f} "
                f"| {g['rate'] / p['rate'][k]:.2f}× | {p['peak_mb']:.0f} |"
            )
    lines.append(
        f"| grid {shape}, chunked, sharded, stored (chunk {s['chunk_size']}) | {g['points']} "
        f"| {g['compile_s']:.1f} | {g['loop_s']:.1f} | {g['rate']:.1f} | – | {g['peak_mb']:.0f} |"
    )
    lines.append("")
    ratios = ", ".join(f"{r['ratio'][k]:.2f}× ({k})" for k in r["ratio"])
    lines.append(f"grid rate / mean of the plain rates before and after: {ratios}")
    lines.append(
        f"store: {g['store_mb']:.0f} MB on disk; end to end, with tracing, compile and store "
        f"setup, {g['wall_s']:.1f} s ({g['rate_with_compile']:.1f} trajectories/s); writing the "
        f"store took {g['store_write_s']:.1f} s of the {g['loop_s']:.1f} s loop, overlapped "
        f"with the compute; failures: {g['failures'] or 'none'}"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    main()

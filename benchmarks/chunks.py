"""Points per device and call against speed: `python -m benchmarks.chunks [--quick]`.

Each row is one warm call of `rotorjax.bifurcation` (smooth fixed steps, exponents included,
Table 1 defaults but `n_transient`) with exactly `chunk` points on each local device, timed
after a first call that compiles it; then the README main job's sweep (401 speeds) with the
layout of the command line before session 10 (`batch_size=32`) and with the library's
default; then `rotorjax.grid` over the same 401 speeds (smooth, and exact by located fixed
steps; full revolutions) with at most 64 points a device (the old default) and with the
default. Ratios are within this one run.
"""

import argparse
import json
import time

import jax
import numpy as np

import rotorjax as rj
from rotorjax._batching import chunk_layout

CHUNKS = (56, 200, 201, 208)


def _warm_call(params, omegas, entry=rj.bifurcation, **settings):
    """Seconds of the second of two identical calls (the first compiles)."""
    run = lambda: np.asarray(entry(params, omegas, **settings).max_penetration)  # noqa: E731
    run()
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def _grid(params, omegas, **settings):
    return rj.grid(params, {"omega": omegas}, **settings)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 transient revolutions")
    args = parser.parse_args(argv)
    n_transient = 10 if args.quick else 100
    params, n_devices = rj.RotorParams(), len(jax.local_devices())
    rows = []
    for chunk in CHUNKS:
        omegas = np.linspace(100.0, 900.0, n_devices * chunk)
        seconds = _warm_call(params, omegas, batch_size=chunk, n_transient=n_transient)
        rows.append({"chunk": chunk, "s": round(seconds, 3),
                     "ms_per_point": round(1e3 * seconds / omegas.size, 3)})  # fmt: skip
        print(json.dumps(rows[-1]), flush=True)
    sweep = np.linspace(100.0, 900.0, 401)
    main_job = {}
    for label, batch_size in (("batch_size=32", 32), ("default", None)):
        chunk, n_calls = chunk_layout(sweep.size, n_devices, batch_size)
        seconds = _warm_call(params, sweep, batch_size=batch_size, n_transient=n_transient)
        main_job[label] = {"chunk": chunk, "calls": n_calls, "s": round(seconds, 3)}
        print(json.dumps({label: main_job[label]}), flush=True)
    grid = {}
    for contact, extra in (
        ("smooth", {}),
        ("located exact", {"contact": "exact", "adaptive": False}),
    ):
        for label, chunk_size in (("chunk_size=64", 64), ("default", None)):
            seconds = _warm_call(params, sweep, _grid, chunk_size=chunk_size, **extra)
            grid[contact, label] = round(seconds, 3)
            print(json.dumps({f"grid {contact}, {label}": grid[contact, label]}), flush=True)
    old = main_job["batch_size=32"]
    by_chunk = {row["chunk"]: row["ms_per_point"] for row in rows}
    summary = {
        "devices": n_devices,
        "n_transient": n_transient,
        "per_point_201_over_200": round(by_chunk[201] / by_chunk[200], 2),
        "per_point_56_over_208": round(by_chunk[56] / by_chunk[208], 2),
        "main_job_old_over_new": round(old["s"] / main_job["default"]["s"], 2),
        **{
            f"grid_{c.replace(' ', '_')}_64_over_default": round(
                grid[c, "chunk_size=64"] / grid[c, "default"], 2
            )
            for c in ("smooth", "located exact")
        },
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()

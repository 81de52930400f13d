"""`rotorjax.basins` at scale: 10^4 starts at one speed at W9's settings, and its memory.

    python -m benchmarks.basins [--starts 1000 10000] [--omega 500] [--devices 2]

Each size runs in a fresh process with forced host devices: a warm-up call of one chunk per
device compiles the program (timed apart), then `basins` runs on all the starts (random disc
displacements within ±30 mm, two attractors at 500 rad/s, β = 0). W9's settings: 300
transient and 64 recorded revolutions, 256 RK4 steps per revolution; the features are taken
from `--samples-per-rev` samples a revolution (W9 keeps one: too few for a whirl
frequency), no Lyapunov exponent. The reference in the same run is W9 itself (smooth, 401
speeds, `benchmarks._worker`) on the same devices: the ratio of trajectory rates is the
cost of the features and the grouping. Peak memory is each process's max RSS: with chunks,
only the features and the stroboscopic points of each start stay on the host.
"""

import argparse
import json
import resource
import sys
import time
from pathlib import Path

from ._worker import W9, run_on_devices


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _basins(spec):
    """One size: warm-up (compile) on one chunk per device, then the timed run."""
    import jax

    import rotorjax as rj

    kwargs = dict(n_transient=spec["n_transient"], n_record=spec["n_record"],
                  samples_per_rev=spec["samples_per_rev"], steps_per_rev=W9["steps"],
                  lyapunov=spec["lyapunov"], chunk_size=spec["chunk_size"])  # fmt: skip
    params = rj.RotorParams()
    n_warm = spec["chunk_size"] * len(jax.devices())
    warm = rj.random_disturbances(n_warm, seed=1, disc_position=30e-3)
    t0 = time.perf_counter()
    rj.basins(params, spec["omega"], warm, **kwargs)
    compile_s = time.perf_counter() - t0
    mb_before = _peak_mb()
    starts = rj.random_disturbances(spec["starts"], seed=0, disc_position=30e-3)
    t0 = time.perf_counter()
    ds = rj.basins(params, spec["omega"], starts, **kwargs)
    run_s = time.perf_counter() - t0
    return {"starts": spec["starts"], "devices": len(jax.devices()), "compile_s": compile_s,
            "run_s": run_s, "rate": spec["starts"] / run_s, "peak_mb": _peak_mb(),
            "peak_mb_after_warmup": mb_before, "dataset_mb": ds.nbytes / 2**20,
            "names": list(ds.name.values), "fractions": ds.fraction.values.tolist(),
            "stderr": ds.fraction_stderr.values.tolist()}  # fmt: skip


def _run_worker(spec, devices):
    args = ["benchmarks.basins", "--worker", json.dumps(spec)]
    return run_on_devices(args, devices, f"basins worker {spec}")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks.basins")
    parser.add_argument("--starts", type=int, nargs="+", default=[1000, 10_000])
    parser.add_argument("--omega", type=float, default=500.0, help="rad/s")
    parser.add_argument("--n-transient", type=int, default=W9["n_transient"])
    parser.add_argument("--n-record", type=int, default=W9["n_record"])
    parser.add_argument("--samples-per-rev", type=int, default=32, help="for the features")
    parser.add_argument("--lyapunov", action="store_true", help="with exponents")
    parser.add_argument("--chunk-size", type=int, default=256,
                        help="the most starts per device and call")  # fmt: skip
    parser.add_argument("--devices", type=int, default=2, help="forced host devices")
    parser.add_argument("--no-reference", action="store_true", help="skip the W9 reference")
    parser.add_argument("--out", default="benchmarks/results/basins.json")
    parser.add_argument("--worker", metavar="SPEC", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        print(json.dumps(_basins(json.loads(args.worker))))
        return
    spec = dict(omega=args.omega, n_transient=args.n_transient, n_record=args.n_record,
                samples_per_rev=args.samples_per_rev, lyapunov=args.lyapunov,
                chunk_size=args.chunk_size)  # fmt: skip
    reference = None
    if not args.no_reference:
        from .__main__ import _run_worker as w9_worker

        print("W9 smooth reference ...", file=sys.stderr, flush=True)
        reference = w9_worker("W9", "smooth", args.devices, None, 1)
    runs = []
    for n in args.starts:
        print(f"basins, {n} starts ...", file=sys.stderr, flush=True)
        runs.append(_run_worker({**spec, "starts": n}, args.devices))
    report = {"settings": spec, "devices": args.devices, "reference": reference, "runs": runs}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))
    print(_table(report))


def _table(r):
    s, ref = r["settings"], r["reference"]
    revs = s["n_transient"] + s["n_record"]
    lines = [
        f"basins at {s['omega']} rad/s: {revs} revolutions per start ({s['n_transient']} + "
        f"{s['n_record']} recorded), {W9['steps']} RK4 steps per revolution, "
        f"{s['samples_per_rev']} samples per revolution, lyapunov {s['lyapunov']}, chunks of "
        f"{s['chunk_size']} per device, {r['devices']} forced host devices",
        "",
        "| run | trajectories | compile (s; basins: with one chunk per device) | run (s) "
        "| trajectories/s | vs W9 smooth | peak memory (MB) | fractions |",
        "|---|---|---|---|---|---|---|---|",
    ]
    ref_rate = None
    if ref:
        ref_rate = ref["n_trajectories"] / ref["run_median_s"]
        lines.append(
            f"| W9 smooth (reference) | {ref['n_trajectories']} | {ref['compile_s']:.1f} "
            f"| {ref['run_median_s']:.2f} | {ref_rate:.1f} | 1.00× | {ref['peak_mb']:.0f} | – |"
        )
    for g in r["runs"]:
        ratio = f"{g['rate'] / ref_rate:.2f}×" if ref_rate else "–"
        shares = ", ".join(
            f"{n} {f:.3f} ± {e:.3f}" for n, f, e in zip(g["names"], g["fractions"], g["stderr"],
                                                         strict=True)
        )  # fmt: skip
        lines.append(
            f"| basins | {g['starts']} | {g['compile_s']:.1f} | {g['run_s']:.1f} "
            f"| {g['rate']:.1f} | {ratio} | {g['peak_mb']:.0f} | {shares} |"
        )
    if len(r["runs"]) >= 2:
        a, b = r["runs"][0], r["runs"][-1]
        lines += [
            "",
            f"peak memory {b['starts']} / {a['starts']} starts: {b['peak_mb'] / a['peak_mb']:.2f}× "
            f"({b['peak_mb'] - a['peak_mb']:+.0f} MB for {b['starts'] / a['starts']:.0f}× the "
            f"starts; the datasets: {a['dataset_mb']:.1f} and {b['dataset_mb']:.1f} MB)",
        ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()

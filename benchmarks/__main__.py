"""rotorjax benchmarks: python -m benchmarks [--quick | --w9 | --events | --gpu] [--out FILE]
[--table FILE].

Every measurement runs in a fresh process (so compile time and peak memory are its own);
speeds are compared as ratios within this one run. See BENCHMARKS.md.
"""

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

from ._worker import CHECK_OMEGAS, W9, run_on_devices

#: The check speeds with a periodic response, and the partial-rub one (rad/s).
PERIODIC_CHECKS, PARTIAL_RUB_CHECK = (100.0, 500.0), 140.0

#: (workload, implementation, devices, subset of speeds or None, repeats)
FULL_PLAN = [
    ("W9", "smooth", 1, None, 3),
    ("W9", "smooth", 2, None, 3),
    ("W9", "numba", 1, None, 3),
    ("W9", "paper", 2, None, 3),
    ("W9", "exact", 2, None, 3),
    ("W9", "exact-adaptive", 2, 9, 3),
    ("W9", "scipy", 1, 3, 3),
    ("Wgrid", "smooth", 2, None, 3),
    ("W1", "smooth", 1, None, 3),
    ("W1", "numba", 1, None, 3),
    ("W1", "paper", 1, None, 3),
    ("W1", "exact", 1, None, 3),
    ("W1", "exact-adaptive", 1, None, 3),
]
GPU_PLAN = [
    ("W9", "smooth", 1, None, 3),
    ("W9", "exact", 1, None, 3),
    ("W9", "exact-adaptive", 1, 41, 1),
    ("Wgrid", "smooth", 1, None, 2),
]
#: The W9 rows alone, to compare the engine before and after a change.
W9_PLAN = [i for i in FULL_PLAN if i[0] == "W9" and i[1] in ("smooth", "numba", "exact")]
#: The event-located exact path against numba, W1 in full and W9 on 41 of its speeds.
EVENT_PLAN = [
    ("W1", "exact-adaptive", 1, None, 3),
    ("W1", "numba", 1, None, 3),
    ("W9", "exact-adaptive", 2, 41, 1),
    ("W9", "numba", 1, None, 1),
]
QUICK_PLAN = [
    ("W9", "smooth", 1, 9, 1),
    ("W9", "smooth", 2, 9, 1),
    ("W9", "numba", 1, 9, 1),
    ("W9", "exact", 1, 9, 1),
    ("W9", "scipy", 1, 2, 1),
]


def _run_worker(workload, impl, devices, subset, repeats, gpu=False):
    """One row in a fresh process. On the CPU a one-device row runs on one core, as the
    serial baselines (numba, SciPy) do."""
    spec = dict(workload=workload, impl=impl, devices=devices, subset=subset, repeats=repeats)
    pin = devices == 1 and not gpu
    return run_on_devices(["benchmarks._worker", json.dumps(spec)], devices, f"worker {spec}",
                          pin_one_core=pin)  # fmt: skip


def _reference():
    """Stroboscopic positions at the check speeds: event-located exact solve, rtol 1e-12."""
    import rotorjax as rj

    ref = {}
    for w in CHECK_OMEGAS:
        sol = rj.simulate(
            rj.RotorParams(), w, contact="exact", adaptive=True, n_transient=W9["n_transient"],
            n_record=W9["n_record"], samples_per_rev=1, rtol=1e-12, atol=1e-15, max_events=64,
        )  # fmt: skip
        ref[str(w)] = np.asarray(sol.poincare[:, 1])
    return ref


def _machine():
    import jax

    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "jax": jax.__version__, "platform": platform.platform()}  # fmt: skip


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m benchmarks")
    parser.add_argument("--quick", action="store_true", help="small subsets, one repeat (smoke)")
    parser.add_argument("--w9", action="store_true", help="the W9 smooth, exact and numba rows")
    parser.add_argument("--events", action="store_true", help="the event path against numba")
    parser.add_argument("--gpu", action="store_true", help="W9 and Wgrid on the default device")
    parser.add_argument("--out", default="benchmarks/results/latest.json")
    parser.add_argument("--table", metavar="FILE", help="print the table of a results file")
    args = parser.parse_args(argv)
    if args.table:
        report = json.loads(Path(args.table).read_text())
        print(_table(report["results"], _numba_times(report["results"]), report["machine"]))
        return
    plans = {"quick": QUICK_PLAN, "w9": W9_PLAN, "events": EVENT_PLAN, "gpu": GPU_PLAN}
    plan = next((plans[k] for k in plans if getattr(args, k)), FULL_PLAN)
    results = []
    for item in plan:
        print(f"running {item} ...", file=sys.stderr, flush=True)
        results.append(_run_worker(*item, gpu=args.gpu))
    ref = _reference()
    for r in results:
        errors = {k: float(np.max(np.abs(np.asarray(v) - ref[k]))) for k, v in r["checks"].items()}
        r["errors_m"] = errors
        periodic = [e for k, e in errors.items() if float(k) in PERIODIC_CHECKS]
        r["max_error_m"] = max(periodic) if periodic else float("nan")
        r["partial_rub_error_m"] = errors.get(str(PARTIAL_RUB_CHECK), float("nan"))
        full = {"W9": W9["n_omega"], "W1": 1, "Wgrid": 20_000}[r["workload"]]
        r["extrapolated"] = r["n_trajectories"] < full
        r["w_run_s"] = r["run_median_s"] * full / r["n_trajectories"]
    report = {"machine": _machine(), "results": results}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(report, indent=1))
    print(_table(results, _numba_times(results), report["machine"]))


def _numba_times(results):
    base = {}
    for r in results:
        if r["impl"] == "numba":
            base.setdefault(r["workload"], r["w_run_s"])
    return base


def _table(results, base, machine):
    lines = [
        f"machine: {machine['cpu']}, {machine['cores']} cores, JAX {machine['jax']}",
        "",
        "| work | implementation | devices | trajectories run | compile (s) | run, median (s) "
        "| spread (s) | full-work run (s) | speed vs numba | peak memory (MB) "
        "| strobe error, periodic (m) | strobe error, partial rub (m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        numba = base.get(r["workload"])
        ratio = f"{numba / r['w_run_s']:.2f}×" if numba else "–"
        spread = f"{min(r['run_s']):.2f}–{max(r['run_s']):.2f}"
        seconds = r["w_run_s"]
        label = f"{seconds:.1f}" if seconds >= 1 else f"{seconds:.2f}"
        label += " (extrapolated)" if r["extrapolated"] else ""
        periodic, partial = (
            "–" if np.isnan(e) else f"{e:.1e}" for e in (r["max_error_m"], r["partial_rub_error_m"])
        )
        lines.append(
            f"| {r['workload']} | {r['impl']} | {r['devices']} | {r['n_trajectories']} "
            f"| {r['compile_s']:.1f} | {r['run_median_s']:.2f} | {spread} | {label} "
            f"| {ratio} | {r['peak_mb']:.0f} | {periodic} | {partial} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    main()

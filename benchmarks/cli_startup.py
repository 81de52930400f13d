"""End-to-end time of the README main job, of one `simulate --json` point and of the commands
that write files (`--commands`, from `COMMANDS`), as a new user meets them:
`python -m benchmarks.cli_startup`.

Every run is a fresh process (`python -m rotorjax ...`). "cold" runs on an empty compilation
cache (a new `ROTORJAX_CACHE_DIR`), "warm" is the next run on the same folder. With
`--before DIR` (a source tree, e.g. from `git archive <commit> | tar -x -C DIR`) the same
runs are made on that code too (through `PYTHONPATH`), interleaved with this one's, so the
two are compared on the same machine under the same load. Wall time and the CPU time of
the process (user + system, all threads) are reported, as medians. With `--phases`, JAX's
own log (`JAX_LOG_COMPILES=1`) gives each run's tracing, lowering and XLA compile (or cache
load) times and the number of programs compiled: these are host work, much less sensitive
to other load on the machine than the wall time. With `--numba`, every round starts with one
serial numba W9 run (`benchmarks._worker`, one core, as `python -m benchmarks --w9`'s), and
each cold main job is divided into the numba run just before it: the issue's "2× numba in
the same run", in the same minute of a noisy machine.
"""

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Each command's arguments; "{out}" is a new output folder of the run's.
COMMANDS = {
    "bifurcation": ["bifurcation", "--json", "--out", "{out}"],
    # The main job without the Lyapunov tangent: what the cold run costs with a free tangent.
    "bifurcation_no_lyapunov": ["bifurcation", "--json", "--no-lyapunov", "--out", "{out}"],
    "simulate": ["simulate", "--omega", "110", "--beta", "0.5", "--json"],
    # The commands that write files beside their JSON (session 30's writer process).
    "simulate_plot": ["simulate", "--omega", "110", "--beta", "0.5", "--json", "--plot", "{out}"],
    "continuation": ["continuation", "--start", "100", "--stop", "200", "--max-points", "40",
                     "--json", "--out", "{out}"],
    "basins": ["basins", "--omega", "500", "--grid", "8", "--radius", "0.003", "--n-transient",
               "100", "--json", "--out", "{out}"],
}  # fmt: skip


#: JAX's log line for one XLA compile (`JAX_LOG_COMPILES=1`): the program and its seconds.
XLA_COMPILE_LOG = re.compile(
    r"Finished XLA compilation of (?P<program>\S+) in (?P<seconds>[0-9.]+) sec"
)
#: The start of a child process's code (`python -c`): JAX's log messages kept in `records`,
#: its compile log on, and `XLA_COMPILE_LOG`'s pattern (a child cannot import `benchmarks`).
CHILD_LOG_SETUP = f"""
import logging
XLA_COMPILE_LOG = {XLA_COMPILE_LOG.pattern!r}
records = []
class _Log(logging.Handler):
    def emit(self, record):
        records.append(record.getMessage())
logging.getLogger("jax").addHandler(_Log())
import jax
jax.config.update("jax_log_compiles", True)
"""
_PHASES = {
    "trace": r"Finished tracing .* in ([0-9.]+) sec",
    "lower": r"Finished jaxpr to MLIR .* in ([0-9.]+) sec",
}


def _run(argv, env, cwd):
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    # Run outside the source tree, so that `PYTHONPATH` decides which rotorjax is imported.
    run = subprocess.run([sys.executable, "-m", "rotorjax", *argv], env=env, cwd=cwd,
                         check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    phases = {k: sum(map(float, re.findall(rx, run.stderr))) for k, rx in _PHASES.items()}
    compiles = [float(m["seconds"]) for m in XLA_COMPILE_LOG.finditer(run.stderr)]
    phases.update(xla=sum(compiles), programs=len(compiles))
    return wall, cpu, phases


def numba_w9() -> float:
    """One serial numba W9 run (s), in a fresh process on one core."""
    from ._worker import run_on_devices

    spec = {"workload": "W9", "impl": "numba", "devices": 1, "subset": None, "repeats": 1}
    return run_on_devices(["benchmarks._worker", json.dumps(spec)], 1, "numba W9",
                          pin_one_core=True)["run_median_s"]  # fmt: skip


def measure(trees, commands, repeats, workdir, phases=False, numba=None):
    """{tree: {command: {"cold"/"warm": [(wall, cpu, phases), ...]}}}, runs interleaved; with
    a list `numba`, a numba W9 run (s) is appended to it at the start of every round."""
    results = {tree: {c: {"cold": [], "warm": []} for c in commands} for tree in trees}
    for tree, path in trees.items():  # which code each tree runs
        env = dict(os.environ, **({"PYTHONPATH": str(path)} if path is not None else {}))
        code = "import rotorjax; print(rotorjax.__file__)"
        run = subprocess.run([sys.executable, "-c", code], env=env, cwd=workdir,
                             capture_output=True, text=True, check=True)  # fmt: skip
        print(f"{tree}: {run.stdout.strip()}", flush=True)
    for k in range(repeats):
        if numba is not None:
            numba.append(numba_w9())
            print(f"   numba W9: {numba[-1]:6.2f} s", flush=True)
        for command in commands:
            for tree, path in trees.items():
                env = dict(os.environ)
                if path is not None:
                    env["PYTHONPATH"] = str(path)
                cache = Path(tempfile.mkdtemp(prefix="rotorjax-cache-", dir=workdir))
                env["ROTORJAX_CACHE_DIR"] = str(cache)
                if phases:
                    env["JAX_LOG_COMPILES"] = "1"
                out = Path(workdir) / f"out-{tree}-{command}-{k}"
                argv = [a.replace("{out}", str(out)) for a in COMMANDS[command]]
                for kind in ("cold", "warm"):
                    wall, cpu, phase = _run(argv, env, workdir)
                    results[tree][command][kind].append((wall, cpu, phase))
                    extra = ", ".join(f"{k} {v:.2f}" for k, v in phase.items()) if phases else ""
                    print(f"{tree:>8s} {command:>12s} {kind}: {wall:6.2f} s wall, {cpu:6.2f} s "
                          f"CPU {extra}", flush=True)  # fmt: skip
    return results


def table(results) -> str:
    lines = [
        "| code | command | cold wall (s) | cold CPU (s) | warm wall (s) | warm CPU (s) | runs |",
        "|---|---|---|---|---|---|---|",
    ]
    for tree, per_command in results.items():
        for command, runs in per_command.items():
            cells = []
            for kind in ("cold", "warm"):
                walls = [w for w, _, _ in runs[kind]]
                cpus = [c for _, c, _ in runs[kind]]
                cells += [f"{statistics.median(walls):.1f} ({min(walls):.1f}–{max(walls):.1f})",
                          f"{statistics.median(cpus):.1f}"]  # fmt: skip
            lines.append(f"| {tree} | {command} | {' | '.join(cells)} | {len(runs['cold'])} |")
    return "\n".join(lines)


def phase_table(results) -> str:
    lines = [
        "| code | command | run | tracing (s) | lowering (s) | XLA (s) | programs |",
        "|---|---|---|---|---|---|---|",
    ]
    for tree, per_command in results.items():
        for command, runs in per_command.items():
            for kind in ("cold", "warm"):
                phases = [p for _, _, p in runs[kind]]
                med = {k: statistics.median(p[k] for p in phases) for k in phases[0]}
                lines.append(
                    f"| {tree} | {command} | {kind} | {med['trace']:.2f} | {med['lower']:.2f} | "
                    f"{med['xla']:.2f} | {med['programs']:.0f} |"
                )
    return "\n".join(lines)


def numba_table(results, numba) -> str:
    """Each round's numba W9 run and, per code and command, its cold wall and the ratio."""
    runs = [(tree, c) for tree, per in results.items() for c in per]
    head = " | ".join(f"{tree} {c}: cold (s), × numba" for tree, c in runs)
    lines = [f"| round | numba W9 (s) | {head} |", "|---|---|" + "---|" * len(runs)]
    for k, seconds in enumerate(numba):
        walls = [results[tree][c]["cold"][k][0] for tree, c in runs]
        cells = " | ".join(f"{wall:.2f}, {seconds / wall:.2f}×" for wall in walls)
        lines.append(f"| {k + 1} | {seconds:.2f} | {cells} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--before", type=Path, default=None, help="a source tree to compare")
    parser.add_argument("--commands", default="bifurcation,simulate")
    parser.add_argument("--json-out", type=Path, default=None)
    parser.add_argument("--phases", action="store_true", help="also JAX's log of each phase")
    parser.add_argument("--numba", action="store_true", help="a numba W9 run in every round")
    args = parser.parse_args(argv)
    trees = {"this": None}
    if args.before is not None:
        trees = {"before": args.before.resolve(), "after": None}
    commands = [c for c in args.commands.split(",") if c]
    with tempfile.TemporaryDirectory(prefix="rotorjax-bench-") as workdir:
        numba = [] if args.numba else None
        results = measure(trees, commands, args.repeats, workdir, phases=args.phases,
                          numba=numba)  # fmt: skip
    print(table(results))
    if numba:
        print(numba_table(results, numba))
    if args.phases:
        print(phase_table(results))
    if args.json_out is not None:
        args.json_out.parent.mkdir(parents=True, exist_ok=True)
        args.json_out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()

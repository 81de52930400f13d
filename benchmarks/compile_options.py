"""XLA's CPU compile against the run, under LLVM options and XLA's fusion emitters (sessions
25 and 31; both instruction schedulers skipped, and the LLVM IR emitters, are rotorjax's
defaults since): `python -m benchmarks.compile_options`.

The README main job's cold run spends most of its time in XLA's compile, and most of that in
LLVM (`--timeline`). LLVM's options reach XLA's CPU compiler through
`--xla_backend_extra_options` (an option that starts with `-`). Each variant here is rotorjax's
loop option (every loop one kernel) plus the variant's LLVM options and XLA flags (its fusion
emitters), in fresh processes, interleaved over `--repeats` rounds:

- the README main job in the process (`rotorjax --no-cache bifurcation --json`): its first
  call (with the compile), XLA's compile (JAX's log), the same call twice more (compiled:
  the run and the writing), and a digest of the dataset's values (the same digest, the same
  results to the last bit);
- smooth W9 on the host devices (`bifurcation` without exponents, 401 speeds, 300 + 64
  revolutions at 256 steps): its first call and three compiled runs;
- the located exact W9 (the same, `contact="exact", adaptive=False`) and one event-path
  trajectory, W1 (140 rad/s, `adaptive=True`): three compiled runs each.

A round runs every variant once, in turn first; the table gives each round's compile and the
medians of the compiled runs. The machine is shared: compare variants within one run.

With `--timeline`, one cold main job a variant runs under `perf record` (where `perf` is
installed), and its samples are sorted by phase: HLO passes, fusion emitters, LLVM, the run.
"""

import argparse
import importlib.util
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections import Counter, defaultdict
from pathlib import Path

from ._worker import W9
from .cli_startup import CHILD_LOG_SETUP

ROOT = Path(__file__).parent.parent

_NO_SCHEDULERS = "-enable-misched=false,-post-RA-scheduler=false"
_MLIR_EMITTERS = "--xla_cpu_use_fusion_emitters=true"
_LLVM_IR_EMITTERS = "--xla_cpu_use_fusion_emitters=false"

#: The variants: (LLVM options added to rotorjax's loop option, XLA flags). "no LLVM
#: schedulers" is rotorjax's default since session 25 (`rotorjax._platform.
#: FAST_COMPILE_OPTIONS`), and with it XLA's LLVM IR fusion emitters since session 31
#: (`use_fast_fusion_emitters`). Every variant names its fusion emitters, so that rotorjax
#: leaves them as given.
VARIANTS = {
    "LLVM's defaults": ("", _MLIR_EMITTERS),
    "no LLVM schedulers": (_NO_SCHEDULERS, _MLIR_EMITTERS),
    "no machine scheduler": ("-enable-misched=false", _MLIR_EMITTERS),
    "no post-RA scheduler": ("-post-RA-scheduler=false", _MLIR_EMITTERS),
    "no loop interleaving": ("-force-vector-interleave=1", _MLIR_EMITTERS),
    "no LLVM schedulers + LLVM IR emitters": (_NO_SCHEDULERS, _LLVM_IR_EMITTERS),
}

_MAIN_JOB = """
import contextlib, hashlib, io, json, re, sys, time
from pathlib import Path
import numpy as np
import xarray as xr
from rotorjax._cli._main import main
out = sys.argv[1]
argv = ["--no-cache", "bifurcation", "--json", "--out", out]
runs = []
for _ in range(3):
    start = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        main(argv)
    runs.append(time.perf_counter() - start)
matches = (re.match(XLA_COMPILE_LOG, r) for r in records)
digest = hashlib.sha256()
with xr.open_dataset(next(Path(out).glob("*.nc"))) as ds:
    for name in sorted(ds.data_vars):
        digest.update(np.ascontiguousarray(ds[name].values).tobytes())
print(json.dumps({"first_s": runs[0], "again_s": runs[1:], "digest": digest.hexdigest()[:16],
                  "xla_s": sum(float(m["seconds"]) for m in matches if m)}))
"""

_W9 = """
import json, time
import numpy as np
import rotorjax as rj
omegas = np.linspace(W9["omega_min"], W9["omega_max"], W9["n_omega"])
settings = dict(lyapunov=False, n_transient=W9["n_transient"], n_record=W9["n_record"],
                samples_per_rev=W9["steps"])
runs = []
for _ in range(4):
    start = time.perf_counter()
    rj.bifurcation(rj.RotorParams(), omegas, **settings)
    runs.append(time.perf_counter() - start)
print(json.dumps({"first_s": runs[0], "runs_s": runs[1:]}))
"""


_EXACT = """
import json, time
import jax
import numpy as np
import rotorjax as rj
omegas = np.linspace(W9["omega_min"], W9["omega_max"], W9["n_omega"])
revolutions = dict(n_transient=W9["n_transient"], n_record=W9["n_record"])
located = dict(lyapunov=False, contact="exact", adaptive=False, samples_per_rev=W9["steps"],
               **revolutions)
events = dict(contact="exact", adaptive=True, max_events=64, samples_per_rev=1, **revolutions)
out = {}
for name, call in (("located", lambda: rj.bifurcation(rj.RotorParams(), omegas, **located)),
                   ("w1_events", lambda: rj.simulate(rj.RotorParams(), 140.0, **events).ys)):
    runs = []
    for _ in range(4):
        start = time.perf_counter()
        jax.block_until_ready(call())
        runs.append(time.perf_counter() - start)
    out[name] = runs
print(json.dumps(out))
"""


def _platform():
    """rotorjax's `_platform` module, loaded alone (importing rotorjax would set the flags)."""
    spec = importlib.util.spec_from_file_location("_rotorjax_platform", ROOT / "rotorjax" /
                                                  "_platform.py")  # fmt: skip
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def backend_options(llvm: str) -> str:
    """`--xla_backend_extra_options` with rotorjax's loop option and the LLVM options."""
    platform = _platform()
    options = [f"{platform.LOOP_KERNEL_OPTION}={platform.loop_kernel_bytes({})}"]
    return "--xla_backend_extra_options=" + ",".join(options + ([llvm] if llvm else []))


def _environment(variant: tuple[str, str]) -> dict:
    llvm, xla = variant
    env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false")
    env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {backend_options(llvm)} {xla}".strip()
    return env


def _child(code: str, variant: tuple[str, str], *args) -> dict:
    program = f"{CHILD_LOG_SETUP}W9 = {W9!r}\n{code}"  # the workload, `_worker.W9`
    run = subprocess.run([sys.executable, "-c", program, *args], env=_environment(variant),
                         cwd=ROOT, capture_output=True, text=True)  # fmt: skip
    if run.returncode != 0:
        raise RuntimeError(run.stderr[-3000:])
    return json.loads(run.stdout.strip().splitlines()[-1])


def _phase(frames: str) -> str:
    if "IrCompiler::operator()" in frames:
        return "LLVM"
    if "RunHloPasses" in frames:
        return "HLO passes"
    if "FusionCompiler" in frames or "ParallelFusionEmitter" in frames:
        return "fusion emitters"
    if "ThunkExecutor" in frames:
        return "run"
    return "other"


def timeline(variant: tuple[str, str], rate: int = 499) -> dict:
    """One cold main job under `perf record`: {phase: (CPU s, first s, last s)} and "wall"."""
    with tempfile.TemporaryDirectory() as folder:
        data = Path(folder) / "perf.data"
        command = [sys.executable, "-m", "rotorjax", "--no-cache", "bifurcation", "--json",
                   "--out", folder]  # fmt: skip
        record = ["perf", "record", "-F", str(rate), "-g", "-o", str(data), "--", *command]
        subprocess.run(record, env=_environment(variant), cwd=ROOT, capture_output=True,
                       check=True)  # fmt: skip
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "tid,time,ip,sym"],
                                capture_output=True, text=True, check=True).stdout  # fmt: skip
    samples = []
    for line in script.splitlines():
        head = line.split()
        if len(head) == 2 and head[1].endswith(":") and head[0].isdigit():
            samples.append([float(head[1][:-1]), []])
        elif line.strip() and samples:
            samples[-1][1].append(line.strip())
    start, end = samples[0][0], samples[-1][0]
    counts, times = Counter(), defaultdict(list)
    for at, stack in samples:
        phase = _phase(" ".join(stack))
        counts[phase] += 1
        times[phase].append(at - start)
    out = {p: (counts[p] / rate, min(times[p]), max(times[p])) for p in counts}
    out["wall"] = end - start
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="rounds of every variant")
    parser.add_argument("--variants", default=",".join(VARIANTS),
                        help="comma-separated names of VARIANTS")  # fmt: skip
    parser.add_argument("--timeline", action="store_true", help="a perf timeline of each")
    args = parser.parse_args(argv)
    names = args.variants.split(",")
    rows = {name: {"main": [], "w9": [], "exact": []} for name in names}
    for k in range(args.repeats):
        for name in names if k % 2 == 0 else names[::-1]:  # each variant first in turn
            with tempfile.TemporaryDirectory() as folder:
                rows[name]["main"].append(_child(_MAIN_JOB, VARIANTS[name], folder))
            rows[name]["w9"].append(_child(_W9, VARIANTS[name]))
            rows[name]["exact"].append(_child(_EXACT, VARIANTS[name]))
            print(name, *(rows[name][w][-1] for w in rows[name]), flush=True)
    baseline = rows[names[0]]["main"][0]["digest"]
    print(
        "| variant | main job: XLA (s) | first (s) | compiled (s) | same results "
        "| W9 smooth: first (s) | compiled (s) | located exact W9: compiled (s) "
        "| event path W1: compiled (s) |\n|---|---|---|---|---|---|---|---|---|"
    )
    for name in names:
        main_job, w9 = rows[name]["main"], rows[name]["w9"]
        same = all(r["digest"] == baseline for r in main_job)
        cells = [
            ", ".join(f"{r['xla_s']:.2f}" for r in main_job),
            ", ".join(f"{r['first_s']:.2f}" for r in main_job),
            f"{statistics.median(x for r in main_job for x in r['again_s']):.2f}",
            "yes" if same else "no",
            ", ".join(f"{r['first_s']:.2f}" for r in w9),
            f"{statistics.median(x for r in w9 for x in r['runs_s']):.2f}",
            *(f"{statistics.median(x for r in rows[name]['exact'] for x in r[w][1:]):.3f}"
              for w in ("located", "w1_events")),
        ]  # fmt: skip
        print(f"| {name} | " + " | ".join(cells) + " |")
    if args.timeline and shutil.which("perf"):
        print("\n| variant | phase | CPU (s) | from (s) | to (s) |\n|---|---|---|---|---|")
        for name in names:
            phases = timeline(VARIANTS[name])
            for phase in ("HLO passes", "fusion emitters", "LLVM", "run", "other"):
                if phase in phases:
                    cpu, first, last = phases[phase]
                    print(f"| {name} | {phase} | {cpu:.2f} | {first:.2f} "
                          f"| {last:.2f} |")  # fmt: skip
            print(f"| {name} | (wall) | | 0 | {phases['wall']:.2f} |")


if __name__ == "__main__":
    main()

"""One continued branch against brute force over the same speeds:
python -m benchmarks.continuation [--start 90] [--stop 900] [--beta B] [--out FILE].

Each side runs in a fresh process with an empty compilation cache, so that compile time is
its own: the branch (`rotorjax.continuation`, default settings) first, then `bifurcation`
from rest at as many evenly spaced speeds as the branch has points (`--n-brute` to
override), with exponents and motion types, as the README main job. Reports the wall times,
their ratio, and what each finds. See BENCHMARKS.md.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

_BRANCH = """
import json, sys, time
t0 = time.perf_counter()
import rotorjax as rj
start, stop, beta = (float(x) for x in sys.argv[1:4])
ds = rj.continuation(rj.RotorParams(beta=beta), "omega", start, stop)
points = [dict(type=str(k), value=float(v), stable_before=bool(b), stable_after=bool(a))
          for k, v, b, a in zip(ds.special_type.values, ds.special_value.values,
                                ds.stable_before.values, ds.stable_after.values)]
stable = ds.stable.values
print(json.dumps(dict(seconds=time.perf_counter() - t0, n_points=int(ds.sizes["point"]),
                      stable_share=float(stable.mean()), special_points=points)))
"""

_BRUTE = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import rotorjax as rj
start, stop, beta, n = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
ds = rj.bifurcation(rj.RotorParams(beta=beta), np.linspace(start, stop, n))
print(json.dumps(dict(seconds=time.perf_counter() - t0, n_points=n,
                      motion_counts=rj.class_counts(ds, "motion"),
                      rub_form_counts=rj.class_counts(ds, "rub_form"))))
"""


def _run(script, *argv):
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "ROTORJAX_CACHE_DIR": cache, "JAX_COMPILATION_CACHE_DIR": cache}
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", script, *map(str, argv)], env=env,
                              capture_output=True, text=True, check=True)  # fmt: skip
        result = json.loads(done.stdout.strip().splitlines()[-1])
        result["process_seconds"] = time.perf_counter() - start
        return result


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", type=float, default=90.0)
    parser.add_argument("--stop", type=float, default=900.0)
    parser.add_argument("--beta", type=float, default=0.0)
    parser.add_argument("--n-brute", type=int, default=None, help="speeds of the brute force")
    parser.add_argument("--out", default=None, help="write the JSON here too")
    args = parser.parse_args(argv)
    branch = _run(_BRANCH, args.start, args.stop, args.beta)
    n_brute = args.n_brute or branch["n_points"]
    brute = _run(_BRUTE, args.start, args.stop, args.beta, n_brute)
    report = dict(start=args.start, stop=args.stop, beta=args.beta, continuation=branch,
                  brute_force=brute,
                  ratio=brute["process_seconds"] / branch["process_seconds"])  # fmt: skip
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()

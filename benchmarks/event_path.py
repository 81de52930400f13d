"""The event path's accuracy and restarts at W9's check speeds: python -m benchmarks.event_path.

For each check speed (100, 140, 500 rad/s; from rest, 300 + 64 revolutions, one sample a
revolution), the largest error of the 64 stroboscopic y1 samples of the default event path
(its default tolerances) against the same path at rtol 1e-12, atol 1e-15, with the contact
changes in the window and the integration's starts (`n_solves`). `--json FILE` also writes the
samples, to compare two versions of the code (`--against FILE`).

`--kernels` instead counts what XLA runs in an iteration of the step loop, for W1 alone and
for a chunk of 64 speeds: the kernels of the loop's body (fusions, copies, conditionals,
dots) with their fused operations, and those of each loop nested in it (a stage loop runs
once a stage).
"""

import argparse
import json
import re

import numpy as np

from ._hlo import body_kernels, computations
from ._worker import CHECK_OMEGAS, W9


def measure():
    import jax

    jax.config.update("jax_enable_x64", True)
    import rotorjax as rj

    settings = dict(contact="exact", adaptive=True, n_transient=W9["n_transient"],
                    n_record=W9["n_record"], samples_per_rev=1, max_events=64)  # fmt: skip
    rows = {}
    for omega in CHECK_OMEGAS:
        fast = rj.simulate(rj.RotorParams(), omega, **settings)
        reference = rj.simulate(rj.RotorParams(), omega, rtol=1e-12, atol=1e-15, **settings)
        rows[str(omega)] = dict(
            fast=np.asarray(fast.poincare[:, 1]).tolist(),
            reference=np.asarray(reference.poincare[:, 1]).tolist(),
            changes=int(fast.n_contact_changes),
            starts=int(fast.n_solves),
        )
    return rows


def count_kernels():
    """For 1 and 64 lanes: the step loop's body, and the loops nested in it."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    import rotorjax as rj

    settings = dict(contact="exact", adaptive=True, n_transient=W9["n_transient"],
                    n_record=W9["n_record"], samples_per_rev=1, max_events=64)  # fmt: skip
    rows = []
    for lanes in (1, 64):
        omegas = jnp.linspace(100.0, 900.0, lanes) if lanes > 1 else jnp.asarray(140.0)
        run = lambda w: rj.simulate(rj.RotorParams(), w, **settings).poincare  # noqa: E731
        program = jax.jit(jax.vmap(run) if lanes > 1 else run)
        found = computations(program.lower(omegas).compile().as_text())
        # The step loop: the loop inside the loop over samples (`to_any_target`).
        step_loop = next(
            re.search(r"body=%?([\w.-]+)", line).group(1)
            for lines in found.values() for line in lines
            if " while(" in line and re.search(r'op_name="[^"]*/while/body/while"', line)
        )  # fmt: skip
        kinds, fused, nested = body_kernels(found, step_loop)
        rows.append((lanes, "step loop", kinds, fused))
        for body in nested:
            inner_kinds, inner_fused, _ = body_kernels(found, body)
            rows.append((lanes, "nested loop", inner_kinds, inner_fused))
    print("| lanes | loop | kernels an iteration | of which fusions | fused operations |")
    for lanes, loop, kinds, fused in rows:
        print(f"| {lanes} | {loop} | {sum(kinds.values())} | {kinds['fusion']} | {fused} |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the samples to this file")
    parser.add_argument("--against", help="a --json file of other code: compare the references")
    parser.add_argument("--kernels", action="store_true", help="count the step loop's kernels")
    args = parser.parse_args(argv)
    if args.kernels:
        return count_kernels()
    rows = measure()
    other = json.load(open(args.against)) if args.against else None
    print("| ω (rad/s) | strobe error (m) | changes in the window | starts |"
          + (" references apart (m) |" if other else ""))  # fmt: skip
    for omega, row in rows.items():
        error = np.max(np.abs(np.subtract(row["fast"], row["reference"])))
        line = f"| {float(omega):g} | {error:.1e} | {row['changes']} | {row['starts']} |"
        if other:
            apart = np.max(np.abs(np.subtract(row["reference"], other[omega]["reference"])))
            line += f" {apart:.1e} |"
        print(line)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f)


if __name__ == "__main__":
    main()

"""The event path's accuracy and restarts at W9's check speeds: python -m benchmarks.event_path.

For each check speed (100, 140, 500 rad/s; from rest, 300 + 64 revolutions, one sample a
revolution), the largest error of the 64 stroboscopic y1 samples of the default event path
(rtol 1e-10) against the same path at rtol 1e-12, atol 1e-15, with the contact changes in
the window and the integration's starts (`n_solves`). `--json FILE` also writes the
samples, to compare two versions of the code (`--against FILE`).
"""

import argparse
import json

import numpy as np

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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the samples to this file")
    parser.add_argument("--against", help="a --json file of other code: compare the references")
    args = parser.parse_args(argv)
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

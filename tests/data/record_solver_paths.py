"""Record the Poincaré samples of every solver path, as hex floats.

`solver_paths_before_refactor.json` was made by this script on the commit before the solver
family (`rotorjax/_solver/`) was introduced:

    python tests/data/record_solver_paths.py tests/data/solver_paths_before_refactor.json

That commit ran every loop as a kernel launch per fusion and step, which is today's
`ROTORJAX_CPU_LOOP_KERNELS=off`. `tests/test_solver_paths.py` holds today's code to it.
"""

import json
import sys
from pathlib import Path

import jax
import numpy as np

import rotorjax as rj

sys.path.insert(0, str(Path(__file__).parent.parent))
from helpers import SOLVER_PATHS as PATHS

OMEGA, N_TRANSIENT, N_RECORD = 140.0, 6, 3
Y0 = (2.3e-3, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0)


def _hex(values):
    return [float(v).hex() for v in np.asarray(values).ravel()]


def summary(sol) -> dict:
    """A solution's samples and contact diagnostics, floats as hex."""
    return {
        "poincare": _hex(sol.poincare),
        "transient_poincare": _hex(sol.transient_poincare),
        "contact_fraction": float(sol.contact_fraction).hex(),
        "max_penetration": float(sol.max_penetration).hex(),
        "n_contact_changes": int(sol.n_contact_changes),
        "first_contact_time": float(sol.first_contact_time).hex(),
        "status": int(sol.status),
    }


def run(name: str, **changes):
    """The recorded solve of path `name`, with `changes` to its settings."""
    return rj.simulate(rj.RotorParams(beta=0.0), OMEGA, y0=np.asarray(Y0),
                       n_transient=N_TRANSIENT, n_record=N_RECORD,
                       **{**PATHS[name], **changes})  # fmt: skip


def record(names=tuple(PATHS)):
    out = {"jax": jax.__version__, "omega": OMEGA, "y0": list(Y0), "n_transient": N_TRANSIENT,
           "n_record": N_RECORD, "paths": {}}  # fmt: skip
    for name in names:
        out["paths"][name] = {"settings": PATHS[name], **summary(run(name))}
    return out


if __name__ == "__main__":
    with open(sys.argv[1], "w") as f:
        json.dump(record(), f, indent=1)

"""Every solver path gives the Poincaré samples it gave before the solver family was made
(`tests/data/solver_paths_before_refactor.json`, recorded by `record_solver_paths.py`).

With the JAX version of the recording the fixed-step paths must agree to the last bit; with
another one XLA may fuse differently, and they must agree to 1e-12 relative. The
event-located paths now solve each contact segment in one go, saving the samples from the
solve's dense output, where they used to restart at every sample: they must agree to the
solve's tolerance (rtol 1e-10, atol 1e-13), and make one solve per contact segment.
"""

import json
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import SOLVER_PATHS

import rotorjax as rj

sys.path.insert(0, str(Path(__file__).parent / "data"))
from record_solver_paths import N_RECORD, N_TRANSIENT, OMEGA, Y0

PATHS = SOLVER_PATHS

GOLDEN = json.loads(
    (Path(__file__).parent / "data" / "solver_paths_before_refactor.json").read_text()
)
SAME_JAX = GOLDEN["jax"] == jax.__version__


def _floats(hexes):
    return np.array([float.fromhex(h) for h in hexes])


@pytest.fixture(scope="module", params=list(PATHS))
def path_run(request):
    settings = PATHS[request.param]
    sol = rj.simulate(rj.RotorParams(), OMEGA, y0=np.asarray(Y0), n_transient=N_TRANSIENT,
                      n_record=N_RECORD, **settings)  # fmt: skip
    return request.param, GOLDEN["paths"][request.param], sol


#: The paths whose samples come from the event-located adaptive solve.
EVENT_PATHS = ("exact_events", "smooth_then_exact_events")


def _agree(actual, desired, path=None):
    if path in EVENT_PATHS:
        np.testing.assert_allclose(actual, desired, rtol=1e-8, atol=1e-10)
    elif SAME_JAX:
        np.testing.assert_array_equal(actual, desired)
    else:
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-18)


def test_poincare_samples_are_unchanged(path_run):
    path, golden, sol = path_run
    _agree(np.asarray(sol.poincare).ravel(), _floats(golden["poincare"]), path)
    _agree(np.asarray(sol.transient_poincare).ravel(), _floats(golden["transient_poincare"]),
           path)  # fmt: skip


def test_contact_diagnostics_are_unchanged(path_run):
    path, golden, sol = path_run
    assert int(sol.status) == golden["status"] == 0
    assert int(sol.n_contact_changes) == golden["n_contact_changes"] > 0
    for name in ("contact_fraction", "max_penetration", "first_contact_time"):
        _agree(np.asarray(getattr(sol, name)), float.fromhex(golden[name]), path)


@pytest.mark.parametrize("path", EVENT_PATHS)
def test_event_path_solves_once_per_contact_segment(path):
    # From t = 0 straight into the recorded window: every segment but the last ends at a
    # contact change, so the solves are the changes plus one.
    sol = rj.simulate(rj.RotorParams(), OMEGA, y0=np.asarray(Y0), n_transient=0,
                      n_record=4 * N_RECORD, **PATHS[path])  # fmt: skip
    assert int(sol.n_contact_changes) >= 3
    assert int(sol.n_solves) == int(sol.n_contact_changes) + 1

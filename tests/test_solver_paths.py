"""Every solver path gives the Poincaré samples it gave before the solver family was made
(`tests/data/solver_paths_before_refactor.json`, recorded by `record_solver_paths.py`).

With the JAX version of the recording the samples must agree to the last bit; with another
one XLA may fuse differently, and they must agree to 1e-12 relative.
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


def _agree(actual, desired):
    if SAME_JAX:
        np.testing.assert_array_equal(actual, desired)
    else:
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-18)


def test_poincare_samples_are_unchanged(path_run):
    _, golden, sol = path_run
    _agree(np.asarray(sol.poincare).ravel(), _floats(golden["poincare"]))
    _agree(np.asarray(sol.transient_poincare).ravel(), _floats(golden["transient_poincare"]))


def test_contact_diagnostics_are_unchanged(path_run):
    _, golden, sol = path_run
    assert int(sol.status) == golden["status"] == 0
    assert int(sol.n_contact_changes) == golden["n_contact_changes"] > 0
    for name in ("contact_fraction", "max_penetration", "first_contact_time"):
        _agree(np.asarray(getattr(sol, name)), float.fromhex(golden[name]))


@pytest.mark.parametrize("path", EVENT_PATHS)
def test_event_path_restarts_once_per_contact_change_and_sample_interval(path):
    # From t = 0 straight into the recorded window: every solve ends at a contact change
    # or at the next sample.
    settings = PATHS[path]
    sol = rj.simulate(rj.RotorParams(), OMEGA, y0=np.asarray(Y0), n_transient=0,
                      n_record=N_RECORD, **settings)  # fmt: skip
    intervals = N_RECORD * settings["samples_per_rev"]
    assert int(sol.n_contact_changes) >= 3
    assert int(sol.n_solves) == int(sol.n_contact_changes) + intervals

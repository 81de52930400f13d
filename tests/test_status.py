"""Status codes say what failed, point by point."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import PARTIAL_RUB

import rotorjax as rj
from rotorjax._solution import status_from_diffrax, status_from_optimistix

SHORT = dict(n_transient=2, n_record=2, samples_per_rev=16)
#: The disc displaced into the casing and moving: contact changes within a revolution.
Y_RUB = np.array([2.3e-3, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0])


def test_status_names_cover_every_code():
    assert rj.STATUS_NAMES == (
        "success", "max_steps_reached", "nonfinite_state", "too_many_contact_changes",
        "event_root_failed", "newton_failed", "step_failed",
    )  # fmt: skip


@pytest.mark.parametrize(
    ("result", "name"),
    [
        (diffrax.RESULTS.successful, "success"),
        (diffrax.RESULTS.event_occurred, "success"),
        (diffrax.RESULTS.max_steps_reached, "max_steps_reached"),
        (diffrax.RESULTS.nonfinite, "nonfinite_state"),
        (diffrax.RESULTS.nonlinear_max_steps_reached, "event_root_failed"),
        (diffrax.RESULTS.nonlinear_divergence, "event_root_failed"),
        (diffrax.RESULTS.dt_min_reached, "step_failed"),
        (diffrax.RESULTS.max_steps_rejected, "step_failed"),
    ],
)
def test_diffrax_results_map_to_what_failed(result, name):
    assert rj.STATUS_NAMES[int(status_from_diffrax(result))] == name


def test_adaptive_smooth_out_of_steps_says_max_steps_not_nonfinite():
    sol = rj.simulate(rj.RotorParams(), 140.0, y0=Y_RUB, adaptive=True, max_steps=20, **SHORT)
    assert sol.status_name == "max_steps_reached"


def test_event_path_out_of_steps_per_point():
    sol = jax.vmap(
        lambda w: rj.simulate(rj.RotorParams(), w, contact="exact", max_steps=2, **SHORT)
    )(jnp.array([150.0, 151.0]))
    assert list(sol.status_name) == ["max_steps_reached"] * 2


def test_nonfinite_state_is_reported_not_raised():
    y0 = Y_RUB.copy()
    y0[0] = np.nan
    sol = rj.simulate(rj.RotorParams(), 140.0, y0=y0, steps_per_rev=64, **SHORT)
    assert sol.status_name == "nonfinite_state"


def test_nonfinite_start_is_reported_on_the_event_path():
    y0 = Y_RUB.copy()
    y0[0] = np.nan
    sol = rj.simulate(rj.RotorParams(), 140.0, y0=y0, contact="exact", **SHORT)
    assert sol.status_name == "nonfinite_state"


def test_too_many_contact_changes_in_a_sample_interval():
    params = PARTIAL_RUB.params
    sol = rj.simulate(params, 140.0, y0=Y_RUB, contact="exact", max_events=1,
                      n_transient=2, n_record=2, samples_per_rev=1)  # fmt: skip
    assert sol.status_name == "too_many_contact_changes"


def test_newton_failure_of_shooting():
    # A tolerance that no iterate meets: Newton uses up its steps. (The default steps, so
    # that the program is test_seeds.py's, compiled once.)
    orbit = rj.find_periodic_orbit(rj.RotorParams(), 500.0, Y_RUB, steps_per_rev=64, rtol=0.0,
                                   atol=0.0)  # fmt: skip
    assert not bool(orbit.converged)
    assert rj.STATUS_NAMES[int(orbit.status)] == "newton_failed"
    assert int(status_from_optimistix(optx.RESULTS.successful)) == 0

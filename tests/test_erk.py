"""The event path's written-out step (Dopri8) against diffrax's own `Dopri8.step`."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rotorjax as rj
from rotorjax._solver._erk import erk_step
from rotorjax._solver._events import EVENT_SOLVER
from rotorjax._vector_field import Coefficients, coefficient_field

OMEGA = 140.0
COEFFS = Coefficients.from_params(rj.RotorParams())
# Disc 2.6 mm out at 0.5 rad, the casing 0.05 mm the other way (in contact), and free.
DIRECTION = np.array([np.cos(0.5), np.sin(0.5)])
Y_RUB = np.concatenate([2.6e-3 * DIRECTION, -5e-5 * DIRECTION, [0.1, -0.2, 0.01, 0.03]])
STATES = {"rub": Y_RUB, "free": Y_RUB * np.array([0.5] * 4 + [1.0] * 4)}


SOLVER = EVENT_SOLVER()


def field(t, y):
    return coefficient_field(t, y, COEFFS, OMEGA, rj.ExactContact())


def written_out_step(t0, t1, y0, solver_state, made_jump):
    return erk_step(SOLVER.tableau, field, t0, t1, y0, solver_state, made_jump)


def diffrax_step(t0, t1, y0, solver_state, made_jump):
    term = diffrax.ODETerm(lambda t, y, args: field(t, y))
    return SOLVER.step(term, t0, t1, y0, None, solver_state, made_jump)[:4]


def first_state(y0):
    term = diffrax.ODETerm(lambda t, y, args: field(t, y))
    return SOLVER.init(term, 0.0, 1.0, y0, None)


@pytest.fixture(scope="module")
def steps():
    """Both steps from each state: a first step, then an FSAL step, then one after a jump."""
    mine, theirs = jax.jit(written_out_step), jax.jit(diffrax_step)
    runs = {}
    for name, y in STATES.items():
        y0, t0, dt = jnp.asarray(y), jnp.asarray(0.013), jnp.asarray(2e-5)
        out = {}
        for label, step in (("mine", mine), ("diffrax", theirs)):
            first = step(t0, t0 + dt, y0, first_state(y0), jnp.asarray(False))
            fsal = step(t0 + dt, t0 + 2 * dt, first[0], first[3], jnp.asarray(False))
            # A jump: a state that is not the last step's end, with a stale dy/dt held.
            jumped = step(t0 + dt, t0 + 2 * dt, 0.9 * first[0], first[3], jnp.asarray(True))
            out[label] = (first, fsal, jumped)
        runs[name] = out
    return runs


@pytest.mark.parametrize("state", list(STATES))
@pytest.mark.parametrize("which", ["first", "fsal", "after a jump"])
def test_written_out_step_is_diffraxs_step(steps, state, which):
    i = ("first", "fsal", "after a jump").index(which)
    mine, theirs = steps[state]["mine"][i], steps[state]["diffrax"][i]
    y1, y_error, dense, (flag, f1) = mine
    y1_d, y_error_d, dense_d, (flag_d, f1_d) = theirs
    scale = np.abs(np.asarray(y1_d)) + 1e-12
    np.testing.assert_allclose(y1, y1_d, rtol=1e-14, atol=0)
    np.testing.assert_array_less(np.abs(np.subtract(y_error, y_error_d)), 1e-15 * scale)
    np.testing.assert_allclose(dense["k"], dense_d["k"], rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(f1, f1_d, rtol=1e-13, atol=0)
    assert not bool(flag) and not bool(flag_d)


def test_written_out_step_interpolates_as_diffraxs(steps):
    """The dense output feeds diffrax's interpolant, where events are located."""
    t0, t1 = 0.013 + 2e-5, 0.013 + 4e-5
    mine, theirs = steps["rub"]["mine"][2][2], steps["rub"]["diffrax"][2][2]
    for tau in np.linspace(t0, t1, 7):
        a = SOLVER.interpolation_cls(t0=t0, t1=t1, **mine).evaluate(tau)
        b = SOLVER.interpolation_cls(t0=t0, t1=t1, **theirs).evaluate(tau)
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-20)


def test_written_out_step_under_vmap_is_each_lanes_step():
    """Lanes of a batch take their own steps (the first stage is evaluated for all of
    them where one has jumped, which must not change the others). The jumped lane holds a
    stale dy/dt (1.1 times the true one), which its step must not use."""
    y0 = jnp.stack([jnp.asarray(y) for y in STATES.values()])
    t0 = jnp.asarray([0.013, 0.02])
    t1 = t0 + jnp.asarray([2e-5, 3e-5])
    f0 = jax.vmap(field)(t0, y0) * jnp.asarray([[1.1], [1.0]])
    jump = jnp.asarray([True, False])
    batch = jax.vmap(lambda *a: erk_step(SOLVER.tableau, field, *a))(
        t0, t1, y0, (jnp.zeros(2, bool), f0), jump
    )
    for lane in range(2):
        one = erk_step(
            SOLVER.tableau, field, t0[lane], t1[lane], y0[lane], (False, f0[lane]), jump[lane]
        )
        np.testing.assert_allclose(batch[0][lane], one[0], rtol=1e-15, atol=0)
        np.testing.assert_allclose(batch[1][lane], one[1], rtol=1e-12, atol=1e-22)

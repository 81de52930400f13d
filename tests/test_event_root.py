"""`EventNewton`, the event path's root finder: Newton's iteration on a scalar time."""

import hypothesis
import hypothesis.strategies as st
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from rotorjax._solver._event_root import EventNewton

TOL = 1e-14


def _find(fn, y0, lower, upper, solver=None, max_steps=256):
    solver = EventNewton(rtol=TOL, atol=TOL) if solver is None else solver
    return optx.root_find(fn, solver, jnp.asarray(y0), options=dict(lower=lower, upper=upper),
                          throw=False, max_steps=max_steps)  # fmt: skip


@jax.jit
def _cubic_root(root, curvature, scale):
    def distance(t, args):
        return scale * (t - root) * (1 + curvature * t) ** 2

    return _find(distance, 1.0, 0.0, 1.0)


@hypothesis.settings(max_examples=100, deadline=None)
@hypothesis.given(
    root=st.floats(0.01, 0.99), curvature=st.floats(-0.5, 0.5), scale=st.floats(1e-9, 1e-3)
)
def test_it_finds_the_root_of_a_cubic_from_the_end_of_the_step(root, curvature, scale):
    # p(t) = scale (t − root)(1 + curvature t)² has one root in [0, 1], started from t = 1
    # as diffrax starts it (the step's end).
    sol = _cubic_root(root, curvature, scale)
    assert sol.result == optx.RESULTS.successful
    np.testing.assert_allclose(float(sol.value), root, atol=1e-13)


def test_it_takes_the_iterates_of_optimistix_newton():
    def distance(t, args):
        return jnp.cos(t) - 0.5

    ours = _find(distance, 1.2, 0.9, 1.2)
    newton = _find(distance, 1.2, 0.9, 1.2, optx.Newton(rtol=TOL, atol=TOL))
    assert float(ours.value) == float(newton.value)  # the same division, the same bits
    assert int(ours.stats["num_steps"]) == int(newton.stats["num_steps"])
    np.testing.assert_allclose(float(ours.value), np.pi / 3, rtol=1e-15)


def test_a_pytree_of_distances_is_located_by_their_sum():
    # As diffrax passes several event functions: all but the triggered one are zero.
    def one(t, args):
        return jnp.cos(t) - 0.5

    def pair(t, args):
        return (jnp.zeros(()), jnp.cos(t) - 0.5)

    assert float(_find(pair, 1.2, 0.9, 1.2).value) == float(_find(one, 1.2, 0.9, 1.2).value)


def test_a_flat_distance_fails_instead_of_leaving_the_step():
    def distance(t, args):
        return jnp.ones(()) * 1e-3  # no root, zero slope

    sol = _find(distance, 1.0, 0.5, 1.0, max_steps=8)
    assert sol.result != optx.RESULTS.successful
    assert 0.5 <= float(sol.value) <= 1.0

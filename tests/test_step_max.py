"""`step_max`, the largest value over a step of the cubic through its ends, against the
largest value of a smooth function and of the cubic (numpy's roots of its derivative)."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rotorjax._solver._events import step_max
from rotorjax._solver._located import penetration_rate
from rotorjax._vector_field import penetration


def cubic_max(f0, rate0, f1, rate1, dt):
    """The largest value on [0, 1] of the Hermite cubic through the ends (numpy)."""
    s = np.polynomial.Polynomial([0, 1])
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    cubic = f0 * h00 + rate0 * dt * h10 + f1 * h01 + rate1 * dt * h11
    slope, curvature = cubic.deriv(), cubic.deriv(2)
    inside = []
    for root in slope.roots():
        if abs(root.imag) > 1e-6:
            continue
        # numpy's roots (a companion matrix's eigenvalues) lose digits where the cubic is
        # nearly a quadratic: polish each by Newton's iteration on the slope.
        s = root.real
        for _ in range(4):
            s -= slope(s) / curvature(s) if curvature(s) != 0 else 0.0
        if 0 < s < 1:
            inside.append(s)
    return max(cubic(s) for s in [0.0, 1.0, *inside])


def sine_peak_error(dt, fraction=0.3):
    """|step_max − 1| for sin(t) over a step of `dt` whose peak (π/2) lies at `fraction`."""
    t0 = np.pi / 2 - fraction * dt
    args = (np.sin(t0), np.cos(t0), np.sin(t0 + dt), np.cos(t0 + dt), dt)
    return abs(float(step_max(*map(jnp.asarray, args))) - 1.0)


def test_step_max_of_a_peak_inside_the_step_is_fourth_order():
    errors = [sine_peak_error(dt) for dt in (0.4, 0.2)]
    assert errors[1] < 1e-4
    assert 14 < errors[0] / errors[1] < 18  # 2^4 = 16
    # The step's ends alone are second order: the larger end is 1 − cos(0.3 dt).
    assert errors[1] < 1e-2 * (1 - np.cos(0.3 * 0.2))


def normal(bound):
    """0, or a float of size 1e-100 to `bound`, either sign: XLA's CPU code flushes
    subnormal products to 0, and the cubic's coefficients multiply values and rates."""
    size = st.floats(1e-100, bound)
    return st.one_of(st.just(0.0), size, size.map(lambda x: -x))


values, rates = normal(1e-3), normal(1.0)


@settings(max_examples=200, deadline=None)
@given(values, rates, values, rates, st.floats(1e-6, 1e-2))
def test_step_max_is_the_cubics_largest_value(f0, rate0, f1, rate1, dt):
    found = float(step_max(*map(jnp.asarray, (f0, rate0, f1, rate1, dt))))
    scale = max(abs(f0), abs(f1), abs(rate0 * dt), abs(rate1 * dt), 1e-300)
    assert found >= max(f0, f1)
    np.testing.assert_allclose(found, cubic_max(f0, rate0, f1, rate1, dt), rtol=0,
                               atol=1e-12 * scale)  # fmt: skip


def test_penetration_rate_has_finite_derivatives_at_rest():
    # At rest (the default start) disc and casing are concentric: the distance's square
    # root must not give a NaN derivative to the event path's largest penetration.
    ends = jax.jacfwd(lambda y: jnp.stack([penetration(y, 2.5e-3), penetration_rate(y)]))
    jacobian = ends(jnp.zeros(8))
    assert np.all(np.isfinite(np.asarray(jacobian)))

"""The continuation engine on textbook maps with known special points: the same code the
rotor's stroboscopic map will use (issue 15)."""

import jax.numpy as jnp
import numpy as np
from helpers import CompileLog

from rotorjax._continuation import continue_branch, locate_special_points


def logistic(u, args):
    """Fixed points of x → r x (1 − x): x* = 1 − 1/r, multiplier 2 − r (period doubling at
    r = 3)."""
    x, r = u[:-1], u[-1]
    return r * x * (1 - x) - x


def delayed_logistic(u, args):
    """Fixed points of (x, y) → (a x (1 − y), x): x = y = 1 − 1/a; multipliers solve
    μ² − μ + a − 1 = 0, so |μ|² = a − 1: Neimark–Sacker at a = 2, μ = e^{±iπ/3}."""
    x, y, a = u[0], u[1], u[-1]
    return jnp.stack([a * x * (1 - y) - x, x - y])


def fold_map(u, args):
    """Fixed points of x → x + λ − x²: x = ±√λ, a fold at λ = 0 (multiplier 1 − 2x = +1)."""
    x, lam = u[:-1], u[-1]
    return lam - x**2


def transcritical(u, args):
    """Fixed points of x → x + x (λ − x): x = 0 and x = λ cross at λ = 0 (a branch point)."""
    x, lam = u[:-1], u[-1]
    return x * (lam - x)


def _branch_and_points(residual, u0, direction, stop, **kwargs):
    branch = continue_branch(residual, jnp.asarray(u0), direction, stop, **kwargs)
    assert bool(branch.reached_stop)
    return branch, locate_special_points(residual, branch)


def test_logistic_branch_follows_the_analytic_fixed_point_and_doubles_at_r_3():
    branch, points = _branch_and_points(logistic, [0.6, 2.5], 1, 3.5)
    u = np.asarray(branch.u[: int(branch.n_points)])
    inside = u[:, 1] <= 3.5
    np.testing.assert_allclose(u[inside, 0], 1 - 1 / u[inside, 1], rtol=0, atol=1e-10)
    assert [p.kind for p in points] == ["period_doubling"]
    np.testing.assert_allclose(float(points[0].u[-1]), 3.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), -1.0, atol=1e-6)


def test_delayed_logistic_map_has_a_neimark_sacker_point_at_a_2():
    _, points = _branch_and_points(delayed_logistic, [1 - 1 / 1.5, 1 - 1 / 1.5, 1.5], 1,
                                        2.5)  # fmt: skip
    assert [p.kind for p in points] == ["neimark_sacker"]
    point = points[0]
    np.testing.assert_allclose(float(point.u[-1]), 2.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.asarray(point.multipliers)), 1.0, atol=1e-6)
    np.testing.assert_allclose(float(point.frequency), 1 / 6, atol=1e-6)  # arg μ = π/3


def test_fold_is_passed_and_located_with_a_unit_multiplier():
    # From the upper branch x = √λ down through the fold and back up the lower one.
    branch, points = _branch_and_points(fold_map, [1.0, 1.0], -1, -1.0, ds=0.05)
    u = np.asarray(branch.u[: int(branch.n_points)])
    assert u[:, 0].min() < -0.5  # it went round the fold
    assert [p.kind for p in points] == ["fold"]
    np.testing.assert_allclose(np.asarray(points[0].u), [0.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), 1.0, atol=1e-6)


def test_branch_point_is_told_from_a_fold():
    _, points = _branch_and_points(transcritical, [0.0, -1.0], 1, 1.0)
    assert [p.kind for p in points] == ["branch_point"]
    np.testing.assert_allclose(float(points[0].u[-1]), 0.0, atol=1e-9)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), 1.0, atol=1e-6)


def test_new_values_do_not_recompile(caplog):
    with CompileLog(caplog) as first:
        continue_branch(logistic, jnp.asarray([0.6, 2.5]), 1, 3.2, max_points=40)
    assert "jit(_continue)" in first.names
    with CompileLog(caplog) as later:
        branch = continue_branch(logistic, jnp.asarray([0.55, 2.2]), 1.0, 3.4, ds=0.02,
                                 ds_max=0.2, max_points=40)  # fmt: skip
    assert later.names == []
    assert bool(branch.reached_stop)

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


def test_no_rub_rotor_branch_is_the_analytic_circular_orbit():
    """Without contact the disc whirls on a circle of radius A with
    (m1 e ω²)² = A²[(k_eq + α A² − m1 ω²)² + (c_eq ω)²]; the casing stays at rest."""
    import rotorjax as rj
    from rotorjax._continuation import StroboscopicResidual

    params = rj.RotorParams()
    residual = StroboscopicResidual(steps_per_rev=256)
    omega0 = 80.0
    seed = rj.simulate(params, omega0, n_transient=100, n_record=1, samples_per_rev=256)
    args = (params, jnp.asarray(rj.DEFAULT_EPSILON))
    branch = continue_branch(residual, jnp.append(seed.y_final, omega0), 1, 130.0, args=args,
                             ds=1.0, ds_max=5.0, max_points=60)  # fmt: skip
    assert bool(branch.reached_stop)
    u = np.asarray(branch.u[: int(branch.n_points) - 1])  # the last point is past the stop
    radius, omega = np.hypot(u[:, 0], u[:, 1]), u[:, -1]
    m1, e, k_eq, alpha, c_eq = (float(getattr(params, n)) for n in ("m1", "e", "k_eq", "alpha",
                                                                     "c_eq"))  # fmt: skip
    for a, w in zip(radius, omega, strict=True):
        balance = (k_eq + alpha * a**2 - m1 * w**2) ** 2 + (c_eq * w) ** 2
        # RK4's error, 4th order: 4.4e-7, 2.7e-8 and 1.7e-9 at 128, 256 and 512 steps
        # (largest at the lowest speed, where a step is longest).
        np.testing.assert_allclose(a * np.sqrt(balance), m1 * e * w**2, rtol=3e-8)
    np.testing.assert_allclose(u[:, 2:4], 0.0, atol=1e-12)  # the casing does not move
    assert radius.max() < float(params.delta0)  # no rub on this stretch

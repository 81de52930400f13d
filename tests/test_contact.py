import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import assert_significant
from hypothesis import given, settings
from hypothesis import strategies as st

import rotorjax as rj
from rotorjax import equations as eq
from rotorjax._contact import _smooth_ramp, _smooth_step

K_C = 3e6
E_CASES = {210e9: [2.935306, 29.69737, 298.5902, 2993.445],
           10e9: [2.551492, 27.79592, 289.4886, 2950.586],
           1e9: [1.523702, 21.40492, 255.1492, 2779.592]}  # fmt: skip
PENETRATIONS = jnp.array([1e-6, 1e-5, 1e-4, 1e-3])


def k_h_at(E):
    return rj.with_coating_modulus(rj.RotorParams(), E).k_h


@pytest.mark.parametrize("E", list(E_CASES))
@pytest.mark.parametrize("method", ["robust", "closed_form"])
def test_normal_force_matches_spec_table(E, method):
    force = eq.normal_force(PENETRATIONS, k_h_at(E), K_C, coating_share_method=method)
    assert_significant(force, E_CASES[E])


def test_stage_coefficients_match_spec():
    assert_significant(eq.low_rub_coefficient(), 0.987352)
    assert_significant(eq.rub_coefficient(), 0.204589)


@pytest.fixture(scope="module")
def stages():
    k_h = k_h_at(10e9)
    p1, p2 = eq.stage_thresholds(k_h, K_C)
    return k_h, float(p1), float(p2)


def test_force_on_each_side_of_p1_and_p2_equals_stage_formulas(stages):
    k_h, p1, p2 = stages
    c_low, c_mid = eq.low_rub_coefficient(), eq.rub_coefficient()

    def high(p):  # series springs, δ_h by an independent root (numpy) of the cubic
        s = max(np.roots([k_h / K_C, 1.0, 0.0, -p]).real, key=lambda r: r if r > 0 else -1)
        return K_C * k_h * s / (K_C + k_h * s) * p

    below1, above1 = np.nextafter(p1, 0), p1
    below2, above2 = np.nextafter(p2, 0), p2
    f = lambda p: float(eq.normal_force(p, k_h, K_C))  # noqa: E731
    np.testing.assert_allclose(f(below1), c_low * k_h * below1**1.5, rtol=1e-13)
    np.testing.assert_allclose(f(above1), c_mid * K_C * above1, rtol=1e-13)
    np.testing.assert_allclose(f(below2), c_mid * K_C * below2, rtol=1e-13)
    np.testing.assert_allclose(f(above2), high(above2), rtol=1e-10)
    assert f(-1e-12) == 0.0 and f(0.0) == 0.0
    # The jumps SPEC §2.3 describes: ~10x at p1, ~1.36x at p2.
    assert 9 < f(above1) / f(below1) < 12
    assert 1.3 < f(above2) / f(below2) < 1.4


def test_closed_form_and_robust_coating_share_agree(stages):
    _, _, p2 = stages
    for E in E_CASES:
        k_h = k_h_at(E)
        _, p2 = eq.stage_thresholds(k_h, K_C)
        p = jnp.geomspace(p2, 0.05, 2001)
        robust = eq.coating_share(p, k_h, K_C)
        closed = eq.coating_share_closed_form(p, k_h, K_C)
        np.testing.assert_allclose(robust, closed, rtol=1e-12)


def test_robust_coating_share_solves_the_series_spring_balance():
    k_h = k_h_at(210e9)
    p = jnp.geomspace(1e-18, 0.05, 500)
    d_h = eq.coating_share(p, k_h, K_C)
    # k_h δ_h^{3/2} = k_c δ_c with δ_c = p − δ_h.
    np.testing.assert_allclose(k_h * d_h**1.5, K_C * (p - d_h), rtol=1e-11, atol=1e-30)


@pytest.mark.parametrize("p", [1e-14, 3e-12, 1e-6, 1e-3])
def test_coating_share_derivative_matches_finite_difference(p):
    k_h = k_h_at(10e9)
    for argnum, x in ((0, p), (1, k_h), (2, K_C)):
        args = [p, k_h, K_C]

        def f(v, argnum=argnum, args=args):
            a = list(args)
            a[argnum] = v
            return eq.coating_share(*a)

        h = 1e-5 * x
        fd = (f(x + h) - f(x - h)) / (2 * h)
        np.testing.assert_allclose(jax.grad(f)(x), fd, rtol=1e-7)


def _fd_check(fun, x, rel_step, rtol):
    h = rel_step * abs(x)
    fd = (fun(x + h) - fun(x - h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(fun)(x), fd, rtol=rtol, atol=1e-12 * abs(fd) + 1e-300)


@pytest.mark.parametrize("p", [1e-15, 1e-13, 1e-9, 2e-5, 1e-3])
def test_exact_force_gradients_match_finite_differences(p, stages):
    k_h, _, _ = stages
    _fd_check(lambda x: eq.normal_force(x, k_h, K_C), p, 1e-6, 1e-7)
    _fd_check(lambda x: eq.normal_force(p, x, K_C), k_h, 1e-6, 1e-7)
    _fd_check(lambda x: eq.normal_force(p, k_h, x), K_C, 1e-6, 1e-7)


EPS = 1e-6


@pytest.mark.parametrize("p", [-0.9 * EPS, -0.5 * EPS, 0.0, 0.3 * EPS, 0.99 * EPS, 5 * EPS, 1e-3])
def test_smooth_force_gradients_match_finite_differences_near_contact(p, stages):
    k_h, _, _ = stages
    force = lambda x, kh=k_h, kc=K_C: eq.normal_force(x, kh, kc, epsilon=EPS)  # noqa: E731
    h = 1e-5 * EPS
    fd = (force(p + h) - force(p - h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(force)(p), fd, rtol=1e-6)
    _fd_check(lambda x: force(p, kh=x), k_h, 1e-6, 1e-6)
    _fd_check(lambda x: force(p, kc=x), K_C, 1e-6, 1e-6)


def test_gradients_are_finite_everywhere(stages):
    k_h, p1, p2 = stages
    ps = jnp.array([-1.0, -1e-9, 0.0, p1, p2, 1e-3])
    for eps in (None, EPS):
        g = jax.vmap(jax.grad(lambda x, e=eps: eq.normal_force(x, k_h, K_C, epsilon=e)))(ps)
        assert np.all(np.isfinite(g)), eps


def _errors(k_h, epsilons, p):
    exact = eq.normal_force(p, k_h, K_C)
    sup, l1 = [], []
    for eps in epsilons:
        err = jnp.abs(eq.normal_force(p, k_h, K_C, epsilon=eps) - exact)
        sup.append(float(err.max()))
        l1.append(float(err.sum() * (p[1] - p[0])))
    rate = lambda e: np.polyfit(np.log(epsilons), np.log(e), 1)[0]  # noqa: E731
    return rate(sup), rate(l1)


def test_smooth_force_converges_at_onset_with_rates_one_and_two():
    """For ε ≫ (k_c/k_h)² the law is ≈ k_c p near onset: sup error ∝ ε, L1 error ∝ ε²."""
    k_h = k_h_at(210e9)  # (k_c/k_h)² = 1.05e-11 m
    epsilons = np.array([4e-7, 2e-7, 1e-7, 5e-8, 2.5e-8])
    sup_rate, l1_rate = _errors(k_h, epsilons, jnp.linspace(-2e-6, 2e-6, 100_001))
    assert 0.97 < sup_rate < 1.03
    assert 1.95 < l1_rate < 2.05


def test_smooth_force_converges_across_stage_jumps_with_l1_rate_one(stages):
    """For ε ≪ p1 the jumps at p1 and p2 dominate: L1 error ∝ ε, sup error stays the jump."""
    k_h, p1, p2 = stages
    epsilons = p1 * np.array([0.04, 0.02, 0.01, 0.005])
    # Outside [b − ε, b + ε] around each boundary b the error is exactly zero (tested below),
    # so equal-width windows around 0, p1 and p2 carry the whole L1 error.
    windows = [jnp.linspace(b - 0.1 * p1, b + 0.1 * p1, 100_001) for b in (0.0, p1, p2)]
    _, l1_rate = _errors(k_h, epsilons, jnp.concatenate(windows))
    assert 0.95 < l1_rate < 1.05


def test_smooth_force_equals_exact_away_from_boundaries(stages):
    k_h, p1, p2 = stages
    eps = p1 / 100
    p = jnp.array([-2 * eps, 2 * eps, 0.5 * p1, 0.5 * (p1 + p2), 2 * p2, 1e-6, 1e-3])
    np.testing.assert_allclose(
        eq.normal_force(p, k_h, K_C, epsilon=eps), eq.normal_force(p, k_h, K_C), rtol=1e-14
    )


def test_smooth_step_and_ramp_are_consistent():
    x = jnp.linspace(-1.5, 1.5, 3001)
    np.testing.assert_allclose(jax.vmap(jax.grad(_smooth_ramp))(x), _smooth_step(x), atol=1e-12)
    assert _smooth_ramp(-1.0) == 0 and _smooth_ramp(1.0) == 1.0


coating_moduli = st.floats(1e9, 300e9)
widths = st.floats(1e-16, 1e-4)
penetrations = st.floats(-1e-2, 1e-2)


@settings(max_examples=300, deadline=None)
@given(p=penetrations, dp=st.floats(0, 1e-3), E=coating_moduli, eps=widths)
def test_smooth_force_nonnegative_and_nondecreasing(p, dp, E, eps):
    k_h = k_h_at(E)
    f1 = float(eq.normal_force(p, k_h, K_C, epsilon=eps))
    f2 = float(eq.normal_force(p + dp, k_h, K_C, epsilon=eps))
    assert f1 >= 0
    assert f2 >= f1 * (1 - 1e-13)


@settings(max_examples=200, deadline=None)
@given(depth=st.floats(1.0, 1e6), E=coating_moduli, eps=widths)
def test_smooth_force_zero_well_below_contact(depth, E, eps):
    assert float(eq.normal_force(-depth * eps, k_h_at(E), K_C, epsilon=eps)) == 0.0


@settings(max_examples=200, deadline=None)
@given(p=penetrations, E=coating_moduli, eps=widths)
def test_smooth_force_never_exceeds_exact_force_at_p_plus_eps(p, E, eps):
    # The smoothing only spreads force over [p − ε, p + ε]: exact(p − ε) ≤ smooth(p) ≤ exact(p + ε).
    k_h = k_h_at(E)
    smooth = float(eq.normal_force(p, k_h, K_C, epsilon=eps))
    assert smooth <= float(eq.normal_force(p + 2 * eps, k_h, K_C)) * (1 + 1e-12)
    assert smooth >= float(eq.normal_force(p - 2 * eps, k_h, K_C)) * (1 - 1e-12)


def test_contact_components_on_disc_and_casing_sum_to_zero_and_split_normal_friction():
    dz, dy, normal, mu = 0.0021, -0.0015, 150.0, 0.1
    f_z, f_y = eq.contact_force_components(dz, dy, normal, eq.friction_force(normal, mu))
    casing = -np.array([f_z, f_y])
    np.testing.assert_allclose(np.array([f_z, f_y]) + casing, 0.0, atol=0)
    n = np.array([dz, dy]) / np.hypot(dz, dy)
    t = np.array([-n[1], n[0]])
    np.testing.assert_allclose(np.dot([f_z, f_y], n), -normal, rtol=1e-14)
    np.testing.assert_allclose(np.dot([f_z, f_y], t), -mu * normal, rtol=1e-14)


def test_contact_components_safe_at_zero_distance():
    def total(x):
        f_z, f_y = eq.contact_force_components(x[0], x[1], x[2], 0.1 * x[2])
        return f_z + f_y

    x = jnp.zeros(3)
    assert total(x) == 0.0
    assert np.all(np.isfinite(jax.grad(total)(x)))
    d = jax.grad(lambda v: rj._contact.relative_distance(v[0], v[1]))(jnp.zeros(2))
    np.testing.assert_array_equal(d, 0.0)


def test_smooth_contact_validates_epsilon():
    with pytest.raises(ValueError, match="epsilon"):
        rj.SmoothContact(epsilon=0.0)


@settings(max_examples=200, deadline=None)
@given(
    dz=st.floats(-1e-2, 1e-2), dy=st.floats(-1e-2, 1e-2), normal=st.floats(0, 1e6),
    mu=st.floats(0, 1),
)  # fmt: skip
def test_coulomb_components_equal_general_components_with_tangential_mu_normal(dz, dy, normal, mu):
    expected = eq.contact_force_components(dz, dy, normal, mu * normal)
    per_delta = rj._contact._per_unit_distance(dz, dy)(normal)
    got = rj._contact.coulomb_components(dz, dy, per_delta, mu)
    # Each component is a difference of terms of size F_N, rounded in a different order.
    np.testing.assert_allclose(got, expected, rtol=1e-14, atol=4e-16 * normal)


@settings(max_examples=300, deadline=None)
@given(x=st.floats(1e-100, 1e100))
def test_vectorizable_cube_root_matches_numpy(x):
    got = float(rj._coating_share._cbrt_positive(jnp.asarray(x)))
    np.testing.assert_allclose(got, np.cbrt(x), rtol=1e-14)


# --- F_N/δ and its written derivative ------------------------------------------------------

CLEARANCE = 2.5e-3  # δ0 of Table 1 (m)


def _per_distance(x, epsilon, written):
    """(F_N, F_N/δ) at x = (dz, dy, k_h): by the library (its derivative written by hand)
    or composed of the law and the division (its derivative JAX's own)."""
    dz, dy, k_h = x
    law = rj._contact.ContactLaw.build(k_h, K_C, epsilon=epsilon)
    if written:
        return rj._contact.normal_force_per_distance(law, dz, dy, CLEARANCE)
    normal = law(rj._contact.relative_distance(dz, dy) - CLEARANCE)
    return normal, rj._contact._per_unit_distance(dz, dy)(normal)


@jax.jit
def _per_distance_jvps(x, dx, epsilon):
    """The JVPs of `_per_distance`, written and composed, for the smoothed and exact laws."""
    return [
        jax.jvp(functools.partial(_per_distance, epsilon=eps, written=written), (x,), (dx,))[1]
        for eps in (epsilon, None)
        for written in (True, False)
    ]


@jax.jit
def _per_distance_hessians(x, epsilon):
    """The Hessian of F_N/δ over (dz, dy, k_h), written and composed, smoothed law."""
    return [
        jax.hessian(lambda x, w=written: _per_distance(x, epsilon, w)[1])(x)
        for written in (True, False)
    ]


def _contact_point(penetration, angle, E):
    delta = CLEARANCE + penetration
    return jnp.array([delta * np.cos(angle), delta * np.sin(angle), k_h_at(E)])


contact_points = dict(
    penetration=st.floats(-2e-6, 1e-3), angle=st.floats(0, 2 * np.pi), E=coating_moduli
)


@jax.jit
def _per_distance_values(x, epsilon):
    """`_per_distance`, written and composed, for the smoothed and exact laws."""
    return [_per_distance(x, eps, written) for eps in (epsilon, None) for written in (True, False)]


@settings(max_examples=200, deadline=None)
@given(**contact_points, eps=st.floats(1e-8, 1e-5), scale=st.sampled_from([1.0, 1e-160, 0.0]))
def test_force_per_distance_is_the_law_of_the_distance_and_its_quotient(
    penetration, angle, E, eps, scale
):
    # The written primal takes √r2 unguarded and tests δ > 0; the composed one guards the
    # root by r2 > 0. They must agree to the bit, at δ = 0 and where r2 underflows too.
    x = _contact_point(penetration, angle, E) * jnp.array([scale, scale, 1.0])
    smooth_written, smooth_composed, exact_written, exact_composed = _per_distance_values(x, eps)
    for got, expected in ((smooth_written, smooth_composed), (exact_written, exact_composed)):
        for g, e in zip(got, expected, strict=True):
            np.testing.assert_array_equal(g, e)


#: Tangent components, 0 or of normal size: XLA's CPU code flushes subnormal results to 0
#: (2.5e-3 × 4.9e-306 gives 0, not 1.2e-308), so a tangent of 1e-306 underflows in one
#: order of the products and not in another.
NORMAL_TANGENTS = st.floats(-1, 1).filter(lambda t: t == 0 or abs(t) >= 1e-100)


@settings(max_examples=200, deadline=None)
@given(**contact_points, tangent=st.lists(NORMAL_TANGENTS, min_size=3, max_size=3),
       eps=st.floats(1e-8, 1e-5))  # fmt: skip
def test_written_derivative_of_force_per_distance_equals_autodiff(
    penetration, angle, E, tangent, eps
):
    x = _contact_point(penetration, angle, E)
    dx = jnp.asarray(tangent) * jnp.array([1.0, 1.0, 0.1 * x[2]])  # k_h relative to its size
    smooth_written, smooth_composed, exact_written, exact_composed = _per_distance_jvps(x, dx, eps)
    for got, expected in ((smooth_written, smooth_composed), (exact_written, exact_composed)):
        for g, e in zip(got, expected, strict=True):
            # A sum of a few products, rounded in another order.
            np.testing.assert_allclose(g, e, rtol=1e-12, atol=1e-13 * float(jnp.abs(e)) + 1e-300)


@settings(max_examples=50, deadline=None)
@given(**contact_points)
def test_written_second_derivative_of_force_per_distance_equals_autodiff(penetration, angle, E):
    written, composed = _per_distance_hessians(_contact_point(penetration, angle, E), 1e-6)
    scale = jnp.abs(composed).max()
    np.testing.assert_allclose(written, composed, rtol=1e-11, atol=1e-13 * float(scale))


def test_force_per_distance_and_its_derivative_vanish_at_zero_distance():
    x, dx = jnp.array([0.0, 0.0, k_h_at(10e9)]), jnp.array([1.0, -1.0, 1e8])
    law = lambda x: _per_distance(x, 1e-6, True)  # noqa: E731
    (normal, per_delta), (d_normal, d_per_delta) = jax.jvp(law, (x,), (dx,))
    assert (normal, per_delta, d_normal, d_per_delta) == (0.0, 0.0, 0.0, 0.0)

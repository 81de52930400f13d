import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import rotorjax as rj
from rotorjax import equations as eq

OMEGA = 140.0
# Disc displaced 2.6 mm at 0.5 rad with the casing 0.05 mm the other way: 0.15 mm penetration.
DIRECTION = np.array([np.cos(0.5), np.sin(0.5)])
Y_RUB = jnp.concatenate([2.6e-3 * DIRECTION, -5e-5 * DIRECTION, jnp.array([0.1, -0.2, 0.01, 0.03])])


def reference_field(t, y, p, omega):
    """Eq. (26) transcribed directly from the paper, with NumPy and the exact contact law."""
    z1, y1, z2, y2, vz1, vy1, vz2, vy2 = map(float, y)
    delta = np.hypot(z1 - z2, y1 - y2)
    fn = float(eq.normal_force(delta - float(p.delta0), p.k_h, p.k_c)) if delta > p.delta0 else 0.0
    ft = float(p.mu) * fn
    fz = (ft * (y1 - y2) - fn * (z1 - z2)) / delta
    fy = -(fn * (y1 - y2) + ft * (z1 - z2)) / delta
    m1, m2, e, ceq, keq, al = (float(v) for v in (p.m1, p.m2, p.e, p.c_eq, p.k_eq, p.alpha))
    ks, cs = float(p.k_s), float(p.c_s)
    r2 = z1**2 + y1**2
    return np.array([
        vz1, vy1, vz2, vy2,
        (m1 * e * omega**2 * np.cos(omega * t) - ceq * vz1 - keq * z1 - al * z1 * r2 + fz) / m1,
        (m1 * e * omega**2 * np.sin(omega * t) - ceq * vy1 - keq * y1 - al * y1 * r2 + fy) / m1,
        (-cs * vz2 - ks * z2 - fz) / m2,
        (-cs * vy2 - ks * y2 - fy) / m2,
    ])  # fmt: skip


@pytest.mark.parametrize("beta", [0.0, 0.5])
@pytest.mark.parametrize("y", [Y_RUB, Y_RUB.at[:4].multiply(0.5)], ids=["rub", "free"])
def test_vector_field_matches_direct_transcription(beta, y):
    p = rj.RotorParams(beta=beta)
    got = eq.vector_field(0.013, y, (p, OMEGA, rj.ExactContact()))
    np.testing.assert_allclose(got, reference_field(0.013, y, p, OMEGA), rtol=1e-13, atol=1e-12)


def test_internal_contact_forces_cancel_in_total_momentum(params):
    dy = eq.vector_field(0.0, Y_RUB, (params, OMEGA, rj.SmoothContact()))
    free = eq.vector_field(0.0, Y_RUB, (params.replace(mu=0.0, k_c=1.0), 0.0, rj.SmoothContact()))
    assert not np.allclose(dy[4:], free[4:])  # the contact acts...
    # ...but m1 a1 + m2 a2 sees only external forces (shaft, support, unbalance).
    z1, y1, z2, y2, vz1, vy1, vz2, vy2 = Y_RUB
    p = params
    r2 = z1**2 + y1**2
    ext_z = (
        p.m1 * p.e * OMEGA**2
        - p.c_eq * vz1
        - (p.k_eq + p.alpha * r2) * z1
        - p.c_s * vz2
        - p.k_s * z2
    )
    ext_y = -p.c_eq * vy1 - (p.k_eq + p.alpha * r2) * y1 - p.c_s * vy2 - p.k_s * y2
    np.testing.assert_allclose(p.m1 * dy[4] + p.m2 * dy[6], ext_z, rtol=1e-12)
    np.testing.assert_allclose(p.m1 * dy[5] + p.m2 * dy[7], ext_y, rtol=1e-12)


def test_vector_field_is_a_diffrax_term(params):
    term = diffrax.ODETerm(eq.vector_field)
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Tsit5(),
        0.0,
        0.01,
        1e-4,
        jnp.zeros(8),
        args=(params, OMEGA, rj.SmoothContact()),
    )
    assert sol.ys.shape == (1, 8) and np.all(np.isfinite(sol.ys))


def test_vector_field_vmaps_over_params_and_differentiates(params):
    k_s = jnp.array([2e6, 20e6, 200e6])
    batch = jax.vmap(lambda k: rj.with_field(params, "k_s", k))(k_s)
    out = jax.vmap(lambda p: eq.vector_field(0.0, Y_RUB, (p, OMEGA, rj.SmoothContact())))(batch)
    for i, k in enumerate(k_s):
        single = eq.vector_field(0.0, Y_RUB, (params.replace(k_s=k), OMEGA, rj.SmoothContact()))
        np.testing.assert_allclose(out[i], single, rtol=1e-14)
    g = jax.grad(
        lambda E: eq.vector_field(
            0.0, Y_RUB, (rj.with_coating_modulus(params, E), OMEGA, rj.SmoothContact())
        )[4]
    )(10e9)
    assert np.isfinite(g) and g != 0


def test_vector_field_finite_at_coincident_centres(params):
    y = jnp.zeros(8)
    jac = jax.jacfwd(lambda s: eq.vector_field(0.0, s, (params, OMEGA, rj.SmoothContact())))(y)
    assert np.all(np.isfinite(jac))


@pytest.mark.parametrize("friction", ["paper", "slip"])
@pytest.mark.parametrize(
    "contact", [rj.ExactContact(), rj.SmoothContact()], ids=["exact", "smooth"]
)
def test_field_on_the_whole_state_is_the_field_on_its_components(friction, contact):
    """`coefficient_field` (the adaptive paths') and `field_components` (the fixed-step
    paths') write Eq. (26) in two ways; on a batch of states in and out of contact, with the
    disc whirling either way (the slip law's sign), and at coincident centres they agree."""
    from rotorjax._vector_field import Coefficients, coefficient_field, field_components

    coeffs = Coefficients.from_params(rj.RotorParams(friction=friction))
    rng = np.random.default_rng(7)
    scale = np.array([3e-3] * 4 + [0.4] * 4)
    ys = jnp.asarray(np.vstack([rng.normal(size=(64, 8)) * scale, Y_RUB, np.zeros(8)]))
    ts = jnp.asarray(rng.uniform(0.0, 0.05, size=ys.shape[0]))
    whole = jax.vmap(lambda t, y: coefficient_field(t, y, coeffs, OMEGA, contact))(ts, ys)

    def by_components(t, y):
        forcing = (jnp.cos(OMEGA * t), jnp.sin(OMEGA * t))
        parts = field_components(tuple(y[i] for i in range(8)), coeffs, OMEGA, contact, forcing)
        return jnp.stack(parts)

    parts = jax.vmap(by_components)(ts, ys)
    in_contact = jax.vmap(eq.penetration, (0, None))(ys, coeffs.delta0) > 0
    assert 0.2 < np.mean(in_contact) < 0.8
    np.testing.assert_allclose(whole, parts, rtol=1e-13, atol=1e-9)

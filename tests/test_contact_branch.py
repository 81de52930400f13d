"""The smoothed law's corners at p1 and p2, computed on CPU only when a lane of the batch is
near them (`ContactLaw._corners_where_needed`): the same law, a lane's force independent of
the lanes beside it, compiled once for eager calls."""

import jax
import jax.numpy as jnp
import numpy as np
from helpers import CompileLog
from hypothesis import given, settings
from hypothesis import strategies as st

import rotorjax as rj
from rotorjax._contact import _smooth_max

BATCH = 16


def _law(E, eps):
    params = rj.with_coating_modulus(rj.RotorParams(), E)
    return rj.SmoothContact(eps).law(params.k_h, params.k_c, params.chi)


def _every_lane(law, p):
    """The law with every corner computed on every lane (off CPU)."""
    return law._smooth_sum(*law._corners(_smooth_max(p, 0.0, law.widths[0])))


def _value_and_slopes(force):
    """(F, dF/dp, dF/dE) on a batch of penetrations, one E and ε for all."""

    def one(E, eps, p):
        return force(_law(E, eps), p)

    def batch(E, eps, p):
        value = jax.vmap(one, (None, None, 0))(E, eps, p)
        d_p = jax.vmap(jax.grad(one, 2), (None, None, 0))(E, eps, p)
        d_E = jax.vmap(jax.grad(one, 0), (None, None, 0))(E, eps, p)
        return value, d_p, d_E

    return jax.jit(batch)


branched = _value_and_slopes(lambda law, p: law(p))
every_lane = _value_and_slopes(_every_lane)
unbranched = _value_and_slopes(lambda law, p: law.unbranched(p))


def _in_regions(law, fractions):
    """Penetrations (m) at rest (p ≤ −ε), in the sliver of the rounded onset where ρ is within
    the corners at p1 and p2, across the onset, and in the high stage."""
    eps = float(law.widths[0])
    sliver = -eps * (1 - 0.08 * fractions)  # ρ from about 0 to beyond p2 + ε2 at Table 1
    return np.concatenate([-eps * (1 + fractions), sliver, eps * (2 * fractions - 1),
                           eps + 1e-3 * fractions])  # fmt: skip


regions = st.lists(st.floats(0.0, 1.0), min_size=BATCH // 4, max_size=BATCH // 4)
coating_moduli = st.floats(1e9, 400e9)
widths = st.sampled_from([1e-6, 1e-7])


@settings(max_examples=40, deadline=None)
@given(fractions=regions, E=coating_moduli, eps=widths)
def test_branched_law_equals_the_law_of_every_corner(fractions, E, eps):
    p = jnp.asarray(_in_regions(_law(E, eps), np.asarray(fractions)))
    (value, *slopes), (want_value, *want_slopes) = branched(E, eps, p), every_lane(E, eps, p)
    # Two compiled programs, the same operations: XLA fuses them apart and contracts other
    # multiply-adds, so they round apart. F_N sums nonnegative terms, each a product of a few
    # factors: some ulps. Its slopes are products of some five factors, and dF/dE sums
    # derivatives of the stage offsets that cancel where F_N is small (1e-20 beside 1e-11).
    np.testing.assert_allclose(value, want_value, rtol=2.5e-15, atol=0)
    for got, want in zip(slopes, want_slopes, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-13 * np.max(np.abs(want)))


@settings(max_examples=40, deadline=None)
@given(fractions=regions, E=coating_moduli, eps=widths)
def test_the_law_without_its_branch_is_the_law_of_every_corner(fractions, E, eps):
    p = jnp.asarray(_in_regions(_law(E, eps), np.asarray(fractions)))
    for got, want in zip(unbranched(E, eps, p), every_lane(E, eps, p), strict=True):
        np.testing.assert_array_equal(got, want)  # the same operations, fused alike


@settings(max_examples=40, deadline=None)
@given(fraction=st.floats(0.0, 1.0), region=st.integers(0, 3), E=coating_moduli, eps=widths)
def test_a_lanes_force_does_not_depend_on_the_lanes_beside_it(fraction, region, E, eps):
    law = _law(E, eps)
    lane = _in_regions(law, np.full(1, fraction))[region]
    far = 1e-3  # the high stage: no lane beside it needs the corners
    near = _in_regions(law, np.full(1, 0.5))[1]  # in the sliver: the corners are computed
    alone = branched(E, eps, jnp.asarray([lane] + [far] * (BATCH - 1)))
    beside_near = branched(E, eps, jnp.asarray([lane, near] + [far] * (BATCH - 2)))
    for a, b in zip(alone, beside_near, strict=True):
        assert a[0] == b[0]


def test_regions_reach_the_corners_and_leave_them():
    law = _law(210e9, 1e-6)
    p = _in_regions(law, np.linspace(0.0, 1.0, 5))
    rho = np.asarray(_smooth_max(jnp.asarray(p), 0.0, law.widths[0]))
    p2, eps2 = float(law.p2), float(law.widths[2])
    assert np.any((rho > 0) & (rho < p2 + eps2)) and np.any(rho == 0) and np.any(rho > p2)


def test_the_corners_are_a_branch_for_the_whole_batch_on_cpu_only():
    law = _law(210e9, 1e-6)
    compiled = jax.jit(jax.vmap(law)).lower(jnp.zeros(BATCH)).compile().as_text()
    assert ("conditional(" in compiled) == (jax.default_backend() == "cpu")


def test_the_law_without_its_branch_compiles_no_branch():
    law = _law(210e9, 1e-6)
    compiled = jax.jit(jax.vmap(law.unbranched)).lower(jnp.zeros(BATCH)).compile().as_text()
    assert "conditional(" not in compiled


def test_eager_calls_and_slopes_compile_once(caplog):
    # Eagerly, a branch is compiled as its own program: the law is compiled once for its
    # shapes, not at every call (a notebook's loop over penetrations; a hypothesis test).
    law = _law(210e9, 1e-6)
    eps = float(law.widths[0])
    slope = jax.grad(lambda p: law(p))
    law(jnp.asarray(-0.99 * eps)), slope(jnp.asarray(-0.99 * eps))  # compile
    with CompileLog(caplog) as log:
        for fraction in (0.98, 0.97, 0.5):
            law(jnp.asarray(-fraction * eps)), slope(jnp.asarray(-fraction * eps))
    assert log.names == []

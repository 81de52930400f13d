import dataclasses
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CompileLog, assert_significant

import rotorjax as rj

# SPEC §3, computed from the equations.
SPEC_SHAFT = {
    0.0: dict(P0=1.790441e5, N=0.0, k_eq=1.968609e6, alpha=1.983951e10, wn=183.6611),
    0.5: dict(P0=1.790441e5, N=8.952204e4, k_eq=9.842650e5, alpha=1.985760e10, wn=129.8654),
}


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_shaft_quantities_match_spec_table(beta):
    p = rj.RotorParams(beta=beta)
    want = SPEC_SHAFT[beta]
    assert_significant(p.P0, want["P0"])
    if beta == 0:
        assert p.N == 0.0
    else:
        assert_significant(p.N, want["N"])
    assert_significant(p.k_eq, want["k_eq"])
    assert_significant(p.alpha, want["alpha"])
    assert_significant(p.natural_frequency, want["wn"])


def test_axial_load_given_in_newtons_equals_beta(params_loaded):
    p = rj.RotorParams.from_axial_load(8.952204e4)
    np.testing.assert_allclose(p.beta, 0.5, rtol=1e-6)
    np.testing.assert_allclose(p.k_eq, params_loaded.k_eq, rtol=1e-6)


def test_from_axial_load_refuses_both_forms():
    with pytest.raises(ValueError, match="not both"):
        rj.RotorParams.from_axial_load(1e4, beta=0.1)


def test_fig8_trends_keq_falls_alpha_rises():
    betas = jnp.linspace(0.0, 0.5, 51)
    params = jax.vmap(lambda b: rj.with_field(rj.RotorParams(), "beta", b))(betas)
    assert np.all(np.diff(params.k_eq) < 0)
    assert np.all(np.diff(params.alpha) > 0)


def test_hertz_stiffness_conventions_match_spec():
    np.testing.assert_allclose(rj.RotorParams().k_h, 9.2692e11, rtol=5e-5)
    np.testing.assert_allclose(rj.RotorParams(k_h_convention="external").k_h, 5.9708e10, rtol=5e-5)
    given = rj.RotorParams(k_h_convention="given", k_h_given=1.5e10)
    np.testing.assert_allclose(given.k_h, 1.5e10)


def test_vmap_over_support_stiffness():
    k_s = jnp.array([2e6, 20e6, 200e6])
    out = jax.vmap(lambda k: rj.with_field(rj.RotorParams(), "k_s", k).k_s * 2)(k_s)
    np.testing.assert_array_equal(out, 2 * k_s)


def test_grad_of_k_h_wrt_coating_modulus_matches_finite_difference(params):
    def k_h(E):
        return rj.with_coating_modulus(params, E).k_h

    E, h = 10e9, 1e3
    fd = (k_h(E + h) - k_h(E - h)) / (2 * h)
    np.testing.assert_allclose(jax.grad(k_h)(E), fd, rtol=1e-7)
    # k_h is proportional to E* and so to E when E1 = E2 (analytic).
    np.testing.assert_allclose(jax.grad(k_h)(E), k_h(E) / E, rtol=1e-12)


def test_grad_reaches_every_numeric_field(params):
    grads = jax.grad(lambda p: p.k_eq + p.alpha * 1e-4 + p.k_h * 1e-6)(params)
    assert np.isfinite(grads.E) and grads.E != 0
    assert np.isfinite(grads.beta) and grads.beta < 0


def test_fields_are_float64_arrays(params):
    for name in rj._params.NUMERIC_FIELDS:
        assert getattr(params, name).dtype == jnp.float64, name


def test_host_numbers_become_fields_without_compiling(caplog):
    # An integer batch of a shape no other test uses: jnp.asarray(x, dtype=float) would
    # compile a conversion program for it.
    k_s = np.arange(1, 14) * 1_000_000
    with CompileLog(caplog) as log:
        params = rj.RotorParams(k_s=k_s, E1=3.5e9)
    assert log.names == []
    assert params.k_s.dtype == jnp.float64 and params.E1.dtype == jnp.float64
    np.testing.assert_array_equal(params.k_s, k_s.astype(np.float64))


def test_traced_fields_stay_traced(params):
    # Under jit the converter sees a tracer, and the field is the tracer's value.
    k_eq = jax.jit(lambda E: rj.RotorParams(E=E).k_eq)(params.E)
    assert_significant(k_eq, params.k_eq)
    # A list that holds a tracer, too.
    k_s = jax.jit(lambda k: rj.RotorParams(k_s=[k, 3e6]).k_s)(2e6)
    np.testing.assert_array_equal(k_s, [2e6, 3e6])


def test_replace_validates():
    with pytest.raises(ValueError, match="k_s"):
        rj.RotorParams().replace(k_s=-1.0)


BAD = [
    (dict(m1=0.0), "m1", "> 0"),
    (dict(m2=-1.0), "m2", "> 0"),
    (dict(k_c=0.0), "k_c", "> 0"),
    (dict(k_s=-2e6), "k_s", "> 0"),
    (dict(c_eq=0.0), "c_eq", "> 0"),
    (dict(c_s=-1.0), "c_s", "> 0"),
    (dict(E=0.0), "E", "> 0"),
    (dict(E1=-1.0), "E1", "> 0"),
    (dict(E2=0.0), "E2", "> 0"),
    (dict(r=0.0), "r", "> 0"),
    (dict(l=-0.1), "l", "> 0"),
    (dict(delta0=-1e-3), "delta0", "> 0"),
    (dict(R2=0.29), "R2", "> R1"),
    (dict(R2=0.3), "R2", "> R1"),
    (dict(delta0=2.6e-3), "delta0", "within 1%"),
    (dict(beta=1.0), "beta", r"\[0, 1\)"),
    (dict(beta=-0.1), "beta", r"\[0, 1\)"),
    (dict(mu=-0.1), "mu", ">= 0"),
    (dict(nu1=0.5), "nu1", r"\(-1, 0.5\)"),
    (dict(nu2=-1.0), "nu2", r"\(-1, 0.5\)"),
    (dict(k_h_convention="given"), "k_h_given", "> 0"),
    (dict(k_h_convention="flat"), "k_h_convention", "internal"),
]


@pytest.mark.parametrize(
    ("fields", "name", "allowed"), BAD, ids=[b[1] + "-" + str(i) for i, b in enumerate(BAD)]
)
def test_validation_names_field_value_and_range(fields, name, allowed):
    with pytest.raises(
        ValueError, match=rf"RotorParams\.{name} = .* is not allowed: must be .*{allowed}"
    ):
        rj.RotorParams(**fields)


def test_validation_reports_bad_entry_of_a_batch():
    with pytest.raises(ValueError, match=r"k_s = \[-5\.0\]"):
        rj.RotorParams(k_s=jnp.array([2e6, -5.0, 3e6]))


def test_validation_is_skipped_while_tracing(params):
    # A traced value cannot be checked; construction inside jit must still work.
    out = jax.jit(lambda k: dataclasses.replace(params, k_s=k).k_s)(-1.0)
    assert out == -1.0


def test_import_enables_float64_in_a_fresh_interpreter():
    code = (
        "import rotorjax, jax.numpy as jnp;"
        "print(jnp.zeros(()).dtype, rotorjax.RotorParams().k_s.dtype)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["float64", "float64"]

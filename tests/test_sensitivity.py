"""Sensitivities: implicit (periodic) derivatives against finite differences and forward-mode
derivatives through the solve."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CompileLog

import rotorjax as rj
from rotorjax._sensitivity import ChaoticResponseWarning, _Options, _periodic_jit

# Every test uses the same solver settings, so the compiled functions are shared.
SETTINGS = dict(n_transient=300, n_record=16, steps_per_rev=128)
RESPONSE = "max_normal_force"
WRT = ("E_coating", "k_s")

# Two stable synchronous full annular rubs (found by shooting; |multiplier| 0.92 and 0.98,
# penetrations 75 µm and 32 µm), reached from the β = 0, ω = 500 rad/s orbit.
PERIODIC_RUBS = [(0.0, 500.0), (0.25, 460.0)]

# A partial rub with a stiff casing (k_c = 70 MN/m): largest Lyapunov exponent ≈ 30 1/s at
# 256 and 512 steps per revolution and over 100 and 400 revolutions, against a finite-time
# resolution of 1.2–4.8 1/s. Chaotic.
CHAOTIC = dict(params=dict(e=2e-3, mu=0.2, k_c=7e7, c_eq=100.0), omega=600.0)


@pytest.fixture(scope="module")
def orbit_seed():
    """A point on the β = 0, ω = 500 rad/s period-1 full annular rub."""
    sol = rj.simulate(rj.RotorParams(), 500.0, n_transient=600, n_record=2, samples_per_rev=128)
    return sol.poincare[-1]


def _response_at(params, omega, seed):
    """R at the periodic orbit found by shooting from `seed` (value only)."""
    # The same options and dtypes as `sensitivity` uses, so the compiled function is shared.
    opts = _Options(WRT, RESPONSE, 1, SETTINGS["steps_per_rev"], 0, 0, 50, 1e-12, 1e-15,
                    jnp.asarray(rj.DEFAULT_EPSILON, dtype=float), None)  # fmt: skip
    return float(_periodic_jit(params, jnp.asarray(omega, dtype=float), seed, opts)[0])


@pytest.mark.parametrize(
    ("beta", "omega", "friction"),
    [(beta, omega, "paper") for beta, omega in PERIODIC_RUBS] + [(0.0, 500.0, "slip")],
)
def test_periodic_sensitivity_matches_central_differences(orbit_seed, beta, omega, friction):
    params = rj.RotorParams(beta=beta, friction=friction)
    sens = rj.sensitivity(params, omega, response=RESPONSE, wrt=WRT, method="periodic",
                          y0=orbit_seed, **SETTINGS)  # fmt: skip
    assert bool(sens.converged) and float(sens.max_multiplier) < 1
    assert float(sens.value) > 0  # rubbing
    h = 1e-3  # relative step: truncation error ~h² ≈ 1e-6 (measured 1e-7), roundoff ~1e-9
    for i, name in enumerate(WRT):
        theta = float(sens.parameters[i])
        up = _response_at(rj.with_field(params, name, theta * (1 + h)), omega, sens.state)
        down = _response_at(rj.with_field(params, name, theta * (1 - h)), omega, sens.state)
        fd = (up - down) / (2 * h * theta)
        np.testing.assert_allclose(float(sens.gradient[i]), fd, rtol=1e-4)
        log_fd = (np.log(up) - np.log(down)) / (np.log1p(h) - np.log1p(-h))
        np.testing.assert_allclose(float(sens.log_gradient[i]), log_fd, rtol=1e-4)


def test_periodic_and_trajectory_sensitivities_agree(orbit_seed):
    # Forward mode through 300 revolutions from a fixed state: the tangent dy_n/dθ reaches
    # dy*/dθ as ρ^n (ρ = 0.92, so ~1e-11), and the responses are the same functional.
    params = rj.RotorParams()
    periodic = rj.sensitivity(params, 500.0, response=RESPONSE, method="periodic",
                              y0=orbit_seed, **SETTINGS)  # fmt: skip
    trajectory = rj.sensitivity(params, 500.0, response=RESPONSE, method="trajectory",
                                y0=orbit_seed, **SETTINGS)  # fmt: skip
    assert float(trajectory.lyapunov) < 0
    np.testing.assert_allclose(trajectory.value, periodic.value, rtol=1e-9)
    np.testing.assert_allclose(trajectory.gradient, periodic.gradient, rtol=1e-6)


def test_trajectory_sensitivity_of_a_chaotic_response_warns_and_is_nan():
    params = rj.RotorParams(**CHAOTIC["params"])
    with pytest.warns(ChaoticResponseWarning, match="chaotic"):
        sens = rj.sensitivity(params, CHAOTIC["omega"], response=RESPONSE, method="trajectory",
                              **SETTINGS)  # fmt: skip
    assert float(sens.lyapunov) > float(rj.chaos_threshold(CHAOTIC["omega"], 100))
    assert np.all(np.isnan(sens.gradient))
    assert np.isfinite(float(sens.value))


def test_sensitivity_map_matches_pointwise_sensitivities(orbit_seed):
    params = rj.RotorParams()
    axes = {"omega": [480.0, 500.0], "k_s": [18e6, 20e6]}
    ds = rj.sensitivity_map(params, axes, response=RESPONSE, wrt=WRT, y0=orbit_seed,
                            **SETTINGS)  # fmt: skip
    assert ds.value.dims == ("omega", "k_s")
    assert bool(ds.converged.all()) and bool(ds.stable.all())
    for omega, k_s in [(480.0, 18e6), (500.0, 20e6)]:
        point = rj.sensitivity(params.replace(k_s=k_s), omega, response=RESPONSE, wrt=WRT,
                               method="periodic", y0=orbit_seed, **SETTINGS)  # fmt: skip
        here = ds.sel(omega=omega, k_s=k_s)
        np.testing.assert_allclose(float(here.value), float(point.value), rtol=1e-10)
        for i, name in enumerate(WRT):
            np.testing.assert_allclose(float(here[f"d_{name}"]), point.gradient[i], rtol=1e-7)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(response="peak"), "response = 'peak' is not allowed"),
        (dict(wrt=("E_coat",)), "wrt = 'E_coat' is not allowed"),
        (dict(wrt=()), "wrt is empty"),
        (dict(method="adjoint"), "method = 'adjoint' is not allowed"),
        (dict(period=0), "period = 0 is not allowed"),
    ],
)
def test_bad_sensitivity_input_is_refused_before_compute(kwargs, message):
    with pytest.raises(ValueError, match=message):
        rj.sensitivity(rj.RotorParams(), 500.0, **kwargs)


def test_coating_sensitivity_needs_equal_coating_moduli():
    with pytest.raises(ValueError, match="E1 == E2"):
        rj.sensitivity(rj.RotorParams(E1=1e9), 500.0, wrt=("E_coating",))


def test_cli_sensitivity_json_from_rest(capsys):
    import json

    from rotorjax._cli import main

    argv = ["sensitivity", "--omega", "500", "--response", RESPONSE, "--json", "--method"]
    argv += ["periodic", "--n-transient", "300", "--n-record", "16", "--steps-per-rev", "128"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "periodic" and out["converged"] and out["period"] == 1
    # d ln F_N / d ln k_s at this full annular rub, as in the finite-difference test above.
    assert out["dlog_k_s"] == pytest.approx(0.22028, rel=1e-3)
    assert 0 < out["dlog_E_coating"] < out["dlog_k_s"]


def test_sensitivity_does_not_recompile_for_a_new_speed_or_tolerance(orbit_seed, caplog):
    params = rj.RotorParams()
    kwargs = dict(response=RESPONSE, wrt=WRT, method="periodic", y0=orbit_seed, **SETTINGS)
    rj.sensitivity(params, 500.0, **kwargs)
    omega_array = jnp.asarray(499.0, dtype=float)
    with CompileLog(caplog) as log:
        rj.sensitivity(params, 501.0, rtol=2e-12, **kwargs)
        rj.sensitivity(params, omega_array, **kwargs)
    assert log.names == []

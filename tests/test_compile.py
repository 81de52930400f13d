"""Compiles: every solver path and every public jitted function compiles once, whatever the
numbers it is given (Python floats or arrays), and works under `jax.vmap`."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import SCHEMES, SOLVER_PATHS, CompileLog, assert_agree_to_scale

import rotorjax as rj
from rotorjax._solver import SolverConfig, scheme_for

#: Short runs from a state near the clearance, so that every path rubs (sizes used nowhere
#: else in the suite, so that the first call below really compiles).
SHORT = dict(n_transient=5, n_record=2)
Y0 = np.array([2.3e-3, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0])


@pytest.mark.parametrize("path", list(SOLVER_PATHS))
def test_each_path_runs_the_scheme_it_names(path):
    scheme = scheme_for(SolverConfig(**SOLVER_PATHS[path]))
    assert type(scheme).__name__ == SCHEMES[path]


@pytest.mark.parametrize("path", list(SOLVER_PATHS))
def test_simulate_compiles_once_for_new_floats_and_arrays(path, caplog):
    settings = {**SOLVER_PATHS[path], **SHORT}
    params = rj.RotorParams()
    with CompileLog(caplog) as first:
        rj.simulate(params, 140.0, y0=Y0, **settings)
    assert "jit(run_simulation)" in first.names  # the log sees a compile when there is one
    omega_array = jnp.asarray(139.0, dtype=float)
    with CompileLog(caplog) as later:
        rj.simulate(params, 141.5, y0=Y0, **{**settings, "epsilon": 2e-6, "rtol": 1e-9})
        rj.simulate(params.replace(k_s=1e7, beta=0.2), omega_array, y0=Y0, **settings)
    assert later.names == []


@pytest.mark.parametrize("path", list(SOLVER_PATHS))
def test_the_contact_fraction_is_in_0_1_on_every_path_in_full_contact(path):
    # Here, after the compile test, to reuse its programs. 1e9 rad/s: a 0.1 m orbit in
    # contact all the time; summed step times over n_record T gave 1 + 4e-15 on the
    # fixed-step paths (1 + 6e-12 with the default settings).
    sol = rj.simulate(rj.RotorParams(), 1e9, y0=Y0, **{**SOLVER_PATHS[path], **SHORT})
    fraction = float(sol.contact_fraction)
    assert 0.0 <= fraction <= 1.0 and fraction == pytest.approx(1.0, abs=1e-12)
    assert "contact_fraction" not in sol.violation_names


@pytest.mark.parametrize("path", list(SOLVER_PATHS))
def test_simulate_under_vmap_equals_single_runs(path):
    settings = {**SOLVER_PATHS[path], **SHORT}
    # A batch and a single run are two programs, which XLA may round differently in the
    # last bits (what shares a kernel decides where a*b + c becomes one FMA). Fixed steps
    # then agree to rounding: 1e-12 of the trajectory's scale (up to 5e-15 seen). Adaptive
    # steps are chosen from error estimates, so the two take different steps and agree to
    # the solve's tolerance (rtol 5e-11 or 1e-10): 1e-9 of the scale (up to 2.4e-12 seen). Each
    # relative to the scale of displacements and of velocities, not of each element: a
    # velocity of 2e-5 m/s near a turning point carries the whole trajectory's error.
    adaptive = rj.SolverConfig(**settings).is_adaptive
    rtol = 1e-9 if adaptive else 1e-12
    params = rj.RotorParams()
    omegas = jnp.array([138.0, 142.0])
    batch = jax.vmap(lambda w: rj.simulate(params, w, y0=Y0, **settings))(omegas)
    for i, omega in enumerate(omegas):
        single = rj.simulate(params, omega, y0=Y0, **settings)
        assert_agree_to_scale(batch.poincare[i], single.poincare, rtol=rtol)
        assert int(batch.n_contact_changes[i]) == int(single.n_contact_changes)
        assert float(single.max_penetration) > 0  # it rubs


@pytest.fixture(scope="module")
def orbit_seed():
    return rj.simulate(rj.RotorParams(), 100.0, n_transient=50, n_record=1,
                       samples_per_rev=64).y_final  # fmt: skip


@pytest.mark.parametrize("contact", rj.MAP_CONTACTS)
def test_lyapunov_exponent_compiles_once(contact, orbit_seed, caplog):
    kwargs = dict(n_rev=3, n_discard=1, steps_per_rev=64, contact=contact)
    with CompileLog(caplog) as first:
        rj.lyapunov_exponent(rj.RotorParams(), 100.0, orbit_seed, **kwargs)
    assert "jit(_lyapunov_exponent)" in first.names
    omega_array = jnp.asarray(102.0, dtype=float)
    with CompileLog(caplog) as later:
        rj.lyapunov_exponent(rj.RotorParams(), 101.0, orbit_seed, epsilon=2e-6, **kwargs)
        rj.lyapunov_exponent(rj.RotorParams(), omega_array, orbit_seed, **kwargs)
    assert later.names == []


def test_find_periodic_orbit_compiles_once(orbit_seed, caplog):
    kwargs = dict(steps_per_rev=64, max_steps=3)
    with CompileLog(caplog) as first:
        rj.find_periodic_orbit(rj.RotorParams(), 100.0, orbit_seed, **kwargs)
    assert "jit(_find_periodic_orbit)" in first.names
    omega_array = jnp.asarray(99.0, dtype=float)
    with CompileLog(caplog) as later:
        rj.find_periodic_orbit(rj.RotorParams(), 100.5, orbit_seed, rtol=1e-11, **kwargs)
        rj.find_periodic_orbit(rj.RotorParams(), omega_array, orbit_seed, epsilon=3e-6,
                               **kwargs)  # fmt: skip
    assert later.names == []


def test_classify_compiles_once(caplog):
    cfg = SolverConfig(n_transient=5, n_record=3, samples_per_rev=64).resolved()
    sols = [rj.simulate(rj.RotorParams(), w, n_transient=5, n_record=3, samples_per_rev=64)
            for w in (100.0, 120.0)]  # fmt: skip
    with CompileLog(caplog) as first:
        rj.classify(sols[0], rj.RotorParams(), cfg, n_lyapunov=3)
    assert "jit(classify)" in first.names
    with CompileLog(caplog) as later:
        rj.classify(sols[1], rj.RotorParams(k_s=3e7), cfg, n_lyapunov=3)
    assert later.names == []


def test_fe_curve_compiles_once_for_new_tolerances(caplog):
    displacement = jnp.linspace(0.0, 0.004, 3)
    kwargs = dict(n_elements=4, max_steps=20)
    with CompileLog(caplog) as first:
        rj.fe_force_displacement(rj.RotorParams(), displacement, rtol=1e-9, **kwargs)
    assert "jit(_curve)" in first.names
    with CompileLog(caplog) as later:
        rj.fe_force_displacement(rj.RotorParams(beta=0.3), displacement, rtol=2e-9, atol=1e-9,
                                 **kwargs)  # fmt: skip
    assert later.names == []


def test_calibrate_compiles_once_for_a_new_tolerance(caplog):
    params = rj.RotorParams()
    displacement = jnp.linspace(0.0, 0.01, 5)
    force = rj.equations.restoring_force(displacement, 1.1 * params.k_eq, 0.7 * params.alpha)
    curve = rj.ForceDisplacementCurve(displacement, force)
    with CompileLog(caplog) as first:
        rj.calibrate(curve, params, gtol=1e-8)
    assert "jit(_fit)" in first.names
    with CompileLog(caplog) as later:
        rj.calibrate(curve, params.replace(beta=0.1), gtol=2e-8)
    assert later.names == []


def test_classify_with_one_sample_gives_an_exponent_but_no_motion():
    cfg = SolverConfig(n_transient=5, n_record=1, samples_per_rev=64).resolved()
    sol = rj.simulate(rj.RotorParams(), 100.0, n_transient=5, n_record=1, samples_per_rev=64)
    classes = rj.classify(sol, rj.RotorParams(), cfg, n_lyapunov=3)
    assert np.isfinite(float(classes.lyapunov)) and int(classes.motion) == -1

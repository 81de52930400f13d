"""The simulation engine: accuracy against analytic and reference solutions, modes, vmap, grad."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import FULL_ANNULAR_RUB, PARTIAL_RUB
from hypothesis import given, settings
from hypothesis import strategies as st

import rotorjax as rj
from rotorjax._simulate import min_steps_per_rev
from rotorjax._solver import hermite_crossing as _hermite_crossing
from rotorjax._solver import small_angle_cos_sin as _small_angle_cos_sin
from rotorjax._vector_field import Coefficients, coefficient_field

# --- no-rub linear response ------------------------------------------------------------------


@pytest.mark.parametrize("adaptive", [False, True], ids=["rk4", "tsit5"])
def test_no_rub_linear_response_matches_analytic_amplitude(adaptive):
    # e = 10 µm keeps the orbit far inside the clearance and α r² / k_eq below 1e-6.
    p = rj.RotorParams(e=1e-5)
    omegas = jnp.array([100.0, 150.0, 400.0])
    sol = jax.vmap(
        lambda w: rj.simulate(
            p, w, n_transient=300, n_record=2, samples_per_rev=128, adaptive=adaptive
        )
    )(omegas)
    assert np.all(sol.succeeded)
    amplitude = jnp.mean(jnp.hypot(sol.ys[..., 0], sol.ys[..., 1]), axis=-1)
    wn, two_zeta_wn = np.sqrt(p.k_eq / p.m1), p.c_eq / p.m1
    analytic = p.e * omegas**2 / np.sqrt((wn**2 - omegas**2) ** 2 + (two_zeta_wn * omegas) ** 2)
    np.testing.assert_allclose(amplitude, analytic, rtol=1e-4)
    assert np.all(sol.max_penetration < 0) and np.all(sol.contact_fraction == 0)
    np.testing.assert_array_equal(sol.ys[..., 2:4], 0.0)  # the casing never moves


# --- contact onset: exact events against a fine reference -------------------------------------


def reference_first_onset(params, omega, steps_per_rev=8192, n_rev=2):
    """First onset by fine RK4 of the contact-free motion and cubic Hermite root finding.

    Before the first onset the exact contact force is zero, so this needs no contact model.
    """
    coeffs, dt = Coefficients.from_params(params), 2 * np.pi / omega / steps_per_rev

    def step(y, n):
        f = lambda t, s: coefficient_field(t, s, coeffs, omega, rj.ExactContact())  # noqa: E731
        t = n * dt
        k1 = f(t, y)
        k2 = f(t + dt / 2, y + dt / 2 * k1)
        k3 = f(t + dt / 2, y + dt / 2 * k2)
        k4 = f(t + dt, y + dt * k3)
        return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), y

    _, ys = jax.lax.scan(step, jnp.zeros(8), jnp.arange(steps_per_rev * n_rev))
    ys = np.asarray(ys)
    dz, dy = ys[:, 0] - ys[:, 2], ys[:, 1] - ys[:, 3]
    delta = np.hypot(dz, dy)
    pen = delta - float(params.delta0)
    pen_rate = (dz * (ys[:, 4] - ys[:, 6]) + dy * (ys[:, 5] - ys[:, 7])) / np.maximum(delta, 1e-300)
    k = int(np.argmax(pen > 0)) - 1
    s = np.polynomial.Polynomial([0, 1])
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    hermite = pen[k] * h00 + pen_rate[k] * dt * h10 + pen[k + 1] * h01 + pen_rate[k + 1] * dt * h11
    root = next(r.real for r in hermite.roots() if abs(r.imag) < 1e-12 and 0 <= r.real <= 1)
    return (k + root) * dt


@pytest.fixture(scope="module")
def onset_times():
    params = PARTIAL_RUB.params
    omega = PARTIAL_RUB.omega
    ref = reference_first_onset(params, omega)
    out = {"reference": ref}
    for mode in ("exact", "paper"):
        sol = rj.simulate(params, omega, contact=mode, n_transient=1, n_record=1)
        out[mode] = float(sol.first_contact_time)
    located = rj.simulate(params, omega, contact="exact", adaptive=False, n_transient=1, n_record=1)
    out["located"] = float(located.first_contact_time)
    return out


def test_reference_onset_is_converged():
    params = PARTIAL_RUB.params
    a = reference_first_onset(params, PARTIAL_RUB.omega, steps_per_rev=8192)
    b = reference_first_onset(params, PARTIAL_RUB.omega, steps_per_rev=4096)
    assert abs(a - b) < 1e-12


def test_exact_first_onset_agrees_with_reference_to_1e_9_s(onset_times):
    assert abs(onset_times["exact"] - onset_times["reference"]) < 1e-9


def test_located_fixed_step_first_onset_agrees_with_reference_to_1e_9_s(onset_times):
    assert abs(onset_times["located"] - onset_times["reference"]) < 1e-9


def test_paper_scheme_onset_error_is_reported_and_larger_than_events(onset_times):
    paper_error = abs(onset_times["paper"] - onset_times["reference"])
    exact_error = abs(onset_times["exact"] - onset_times["reference"])
    print(f"first-onset error: exact {exact_error:.2e} s, paper (gamma = 1 nm) {paper_error:.2e} s")
    # The paper's interpolation stops once |p| <= gamma = 1e-9 m; at dp/dt ~ 0.08 m/s that
    # is ~1e-8 s at most, while the events are located to root_tol.
    assert paper_error < 1.3e-8
    assert exact_error < paper_error


# --- smooth against exact ------------------------------------------------------------------


def test_smooth_converges_to_exact_through_repeated_rub_at_rate_two():
    """Four revolutions from rest at a partial-rub point: 7 onsets and losses."""
    params = PARTIAL_RUB.params
    kwargs = dict(n_transient=0, n_record=4, samples_per_rev=64)
    exact = rj.simulate(
        params, PARTIAL_RUB.omega, contact="exact", rtol=1e-12, atol=1e-15, **kwargs
    )
    assert int(exact.n_contact_changes) >= 6
    epsilons = jnp.array([4e-5, 2e-5, 1e-5, 5e-6])
    smooth = jax.vmap(
        lambda eps: rj.simulate(
            params, PARTIAL_RUB.omega, epsilon=eps, steps_per_rev=4096, **kwargs
        )
    )(epsilons)
    errors = np.max(np.abs(smooth.ys[:, -1, :4] - exact.ys[-1, :4]), axis=-1)
    rates = np.diff(np.log(errors)) / np.diff(np.log(epsilons))
    np.testing.assert_allclose(rates, 2.0, atol=0.03)
    print("smooth-exact state error (m) at eps =", np.asarray(epsilons), ":", errors)


# --- exact contact by fixed RK4 steps, each crossing located ---------------------------------

LOCATED_STEPS = (128, 256, 512)


@pytest.fixture(scope="module")
def located_runs():
    """Four revolutions from rest at the partial-rub point (7 onsets and losses): located
    fixed steps, plain RK4 of the exact law (the paper scheme with γ = 1 m never corrects)
    and a tight event-located adaptive reference."""
    params, omega = PARTIAL_RUB.params, PARTIAL_RUB.omega
    kwargs = dict(n_transient=0, n_record=4, samples_per_rev=64)
    reference = rj.simulate(
        params, omega, contact="exact", adaptive=True, rtol=1e-12, atol=1e-15, **kwargs
    )

    def error(sol):
        return float(np.max(np.abs(sol.ys[:, :4] - reference.ys[:, :4])))

    located = {
        n: rj.simulate(params, omega, contact="exact", adaptive=False, steps_per_rev=n, **kwargs)
        for n in LOCATED_STEPS
    }
    plain = rj.simulate(
        params, omega, contact="paper", paper_tolerance=1.0, steps_per_rev=512, **kwargs
    )
    return dict(
        reference=reference, located=located, located_error={n: error(located[n]) for n in located},
        plain_error=error(plain),
    )  # fmt: skip


def test_located_exact_converges_at_fourth_order_through_repeated_rub(located_runs):
    errors = np.array([located_runs["located_error"][n] for n in LOCATED_STEPS])
    print("located exact state error (m) at", LOCATED_STEPS, "steps/rev:", errors)
    np.testing.assert_allclose(np.log2(errors[:-1] / errors[1:]), 4.0, atol=0.15)


def test_located_exact_sees_every_contact_change(located_runs):
    changes = int(located_runs["reference"].n_contact_changes)
    assert changes == 7
    for sol in located_runs["located"].values():
        assert int(sol.n_contact_changes) == changes and sol.status_name == "success"


def test_locating_crossings_beats_plain_rk4_of_the_exact_law(located_runs):
    # Through the kink at p = 0 plain RK4 drops to about 2nd order.
    located, plain = located_runs["located_error"][512], located_runs["plain_error"]
    print(f"at 512 steps/rev: located {located:.2e} m, plain RK4 {plain:.2e} m")
    assert located < plain / 20


@settings(max_examples=100, deadline=None)
@given(root=st.floats(0.01, 0.99), curvature=st.floats(-0.5, 0.5), scale=st.floats(1e-9, 1e-3))
def test_hermite_crossing_recovers_the_root_of_a_cubic(root, curvature, scale):
    # p(θ) = scale (θ − root)(1 + curvature θ)² has one root in [0, 1]; its cubic Hermite
    # interpolant is p itself, so the located crossing must be that root. Its slope varies
    # up to 9× over the step; in a real RK4 step (dt = T/256) it varies by a few per cent.
    h = 1e-4
    p = lambda x: scale * (x - root) * (1 + curvature * x) ** 2  # noqa: E731
    dp = jax.grad(p)
    theta = _hermite_crossing(p(0.0), dp(0.0) / h, p(1.0), dp(1.0) / h, h)
    np.testing.assert_allclose(float(theta), root, atol=1e-12)


@functools.cache
def _located_step_program():
    from rotorjax._contact import ExactContact
    from rotorjax._solver import located_stepper, stack_state, unstack_state

    coeffs = Coefficients.from_params(rj.RotorParams())
    step, _ = located_stepper(coeffs, jnp.asarray(500.0), ExactContact(), 256)

    def one(y):
        y_new, _, crossed = step(jnp.asarray(0), unstack_state(y))
        return stack_state(y_new), crossed

    return jax.jit(jax.vmap(one))


def _located_steps(states):
    """One located exact step (ω = 500 rad/s, 256 a revolution) of each state, vmapped:
    (y_new (batch, 8), crossed (batch,)); one compiled program for every call."""
    return _located_step_program()(jnp.asarray(states))


def _state(z1, dz1):
    return np.array([z1, 0, 0, 0, dz1, 0, 0, 0], dtype=float)


DELTA0 = float(rj.RotorParams().delta0)
FREE, CROSSING, FREE_TOO = _state(0.5 * DELTA0, 0.0), _state(DELTA0 - 1e-6, 0.5), _state(0.0, 0.1)


def test_located_step_of_a_lane_does_not_depend_on_the_lanes_beside_it():
    # Beside a lane that crosses the split branch runs; beside one that does not it is
    # skipped (eqxi.unvmap_any). The free lane must get the same bits either way.
    with_crossing, crossed = _located_steps([FREE, CROSSING])
    without_crossing, none_crossed = _located_steps([FREE, FREE_TOO])
    assert crossed.tolist() == [False, True] and none_crossed.tolist() == [False, False]
    np.testing.assert_array_equal(with_crossing[0], without_crossing[0])


def test_located_step_splits_a_crossing_lane_at_the_contact():
    # The crossing lane's step against the same step converged (RK4 of the exact law in
    # 65536 substeps, which agree with 4096 to 2e-13), in units of δ0 and m/s: the split
    # step must be far closer to it than the plain RK4 step through the kink.
    from rotorjax._contact import ExactContact
    from rotorjax._solver import rk4_stepper, stack_state, unstack_state

    y_split = _located_steps([FREE, CROSSING])[0][1]
    coeffs, omega = Coefficients.from_params(rj.RotorParams()), jnp.asarray(500.0)
    plain, dt = rk4_stepper(coeffs, omega, ExactContact(), 256)
    y_plain = stack_state(plain(jnp.asarray(0), unstack_state(jnp.asarray(CROSSING))))
    h = dt / 65536

    def substep(k, y):
        field = lambda t, y: coefficient_field(t, y, coeffs, omega, ExactContact())  # noqa: E731
        k1 = field(k * h, y)
        k2 = field(k * h + h / 2, y + h / 2 * k1)
        k3 = field(k * h + h / 2, y + h / 2 * k2)
        k4 = field(k * h + h, y + h * k3)
        return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    converged = jax.jit(lambda y: jax.lax.fori_loop(0, 65536, substep, y))(jnp.asarray(CROSSING))
    scale = np.array([DELTA0] * 4 + [1.0] * 4)
    split_error = np.max(np.abs(np.asarray(y_split - converged)) / scale)
    plain_error = np.max(np.abs(np.asarray(y_plain - converged)) / scale)
    assert float(jnp.hypot(y_split[0] - y_split[2], y_split[1] - y_split[3])) > DELTA0
    assert plain_error > 1e-6 and split_error < plain_error / 30  # here 2.8e-8 and 1.8e-6


@pytest.fixture(scope="module")
def full_rub_exact():
    params = FULL_ANNULAR_RUB.params
    return rj.simulate(params, FULL_ANNULAR_RUB.omega, contact="exact", n_transient=300, n_record=2,
                       samples_per_rev=128)  # fmt: skip


def test_full_annular_rub_point_is_converged_period_one(full_rub_exact):
    sol = full_rub_exact
    assert sol.succeeded and float(sol.contact_fraction) == pytest.approx(1.0, abs=1e-9)
    assert int(sol.n_contact_changes) == 0
    np.testing.assert_allclose(sol.poincare[-1, :4], sol.poincare[-2, :4], atol=1e-10)


def test_smooth_default_epsilon_matches_exact_at_converged_full_rub(full_rub_exact):
    params = FULL_ANNULAR_RUB.params
    smooth = rj.simulate(
        params, FULL_ANNULAR_RUB.omega, n_transient=300, n_record=2, samples_per_rev=256
    )
    # Here p ≫ ε, so the laws coincide and the RK4 error (∝ dt⁴) is all that is left.
    np.testing.assert_allclose(smooth.poincare[-1, :4], full_rub_exact.poincare[-1, :4], atol=3e-11)


# --- RK4's stages as a loop (the revolution maps) --------------------------------------------


def _rk4_step_both_ways(field, y, h, start, half, end):
    from rotorjax._solver._rk4 import rk4_phased, rk4_stage_loop

    run = lambda rk4: jax.jit(lambda y: rk4(field, y, h, start, half, end))(y)  # noqa: E731
    return np.array(run(rk4_phased)), np.array(run(rk4_stage_loop))


def test_rk4_stage_loop_is_the_rk4_polynomial_on_a_linear_system():
    # On y' = A y one RK4 step is (I + hA + (hA)²/2 + (hA)³/6 + (hA)⁴/24) y, exactly.
    rng = np.random.default_rng(7)
    a, y0, h = rng.normal(size=(8, 8)), rng.normal(size=8), 0.3
    field = lambda y, _: tuple(a @ jnp.stack(y))  # noqa: E731
    written_out, loop = _rk4_step_both_ways(field, tuple(y0), h, 0.0, 0.5, 1.0)
    ha, term, polynomial = h * a, y0, y0.copy()
    for k in range(1, 5):
        term = ha @ term / k
        polynomial += term
    np.testing.assert_allclose(loop, polynomial, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(written_out, polynomial, rtol=1e-14, atol=1e-14)


def test_rk4_stage_loop_reads_the_phases_in_order():
    # On y' = cos t, RK4 is Simpson's rule over [t0, t0 + h]: the stages' times in order.
    t0, h = 0.7, 0.4
    field = lambda y, t: (jnp.cos(t),)  # noqa: E731
    _, loop = _rk4_step_both_ways(field, (jnp.asarray(1.0),), h, t0, t0 + h / 2, t0 + h)
    simpson = 1.0 + h / 6 * (np.cos(t0) + 4 * np.cos(t0 + h / 2) + np.cos(t0 + h))
    assert loop[0] == pytest.approx(simpson, rel=1e-15)


def test_the_revolution_map_takes_the_solves_steps_to_rounding():
    from rotorjax._analysis import smooth_revolution_map

    # One revolution of a partial rub from phase 0, in and out of contact: the map against
    # the solve, in units of δ0 (and δ0 ω): here 1.1e-15, where 128 steps differ by 1.6e-3.
    params, omega = PARTIAL_RUB.params, PARTIAL_RUB.omega
    start = rj.simulate(params, omega, n_transient=200, n_record=1, samples_per_rev=256).y_final
    sol = rj.simulate(params, omega, y0=start, n_transient=0, n_record=1, samples_per_rev=256)
    assert 0 < float(sol.contact_fraction) < 1
    strobe = jax.jit(smooth_revolution_map(params, omega, 256, rj.DEFAULT_EPSILON))
    scale = np.array([DELTA0] * 4 + [DELTA0 * omega] * 4)
    mapped = np.asarray(strobe(start))
    assert np.max(np.abs(mapped - np.asarray(sol.y_final)) / scale) < 1e-12


# --- first rub speeds ----------------------------------------------------------------------


@pytest.mark.parametrize(("beta", "omegas", "expected"), [
    (0.0, np.arange(134.0, 146.0), (139, 141)),
    (0.5, np.arange(95.0, 107.0), (100, 102)),
])  # fmt: skip
def test_first_rub_speed_from_rest(beta, omegas, expected):
    speed, ds = rj.first_rub_speed(rj.RotorParams(beta=beta), omegas, n_transient=300, n_record=8)
    assert expected[0] <= speed <= expected[1]
    below = ds.max_penetration.sel(omega=omegas[omegas < speed])
    assert np.all(below < 0)


# --- gradients -----------------------------------------------------------------------------


def _mean_radial_amplitude(E_coating, k_s):
    params = rj.with_field(rj.with_coating_modulus(rj.RotorParams(), E_coating), "k_s", k_s)
    sol = rj.simulate(
        params, FULL_ANNULAR_RUB.omega, n_transient=300, n_record=2, samples_per_rev=128
    )
    return jnp.mean(jnp.hypot(sol.ys[:, 0], sol.ys[:, 1]))


def test_grad_wrt_coating_modulus_and_support_stiffness_matches_finite_differences():
    E0, k0 = 210e9, 20e6
    grad = jax.jit(jax.grad(_mean_radial_amplitude, argnums=(0, 1)))(E0, k0)
    response = jax.jit(_mean_radial_amplitude)
    h = 1e-4
    fd_E = (response(E0 * (1 + h), k0) - response(E0 * (1 - h), k0)) / (2 * h * E0)
    fd_k = (response(E0, k0 * (1 + h)) - response(E0, k0 * (1 - h))) / (2 * h * k0)
    np.testing.assert_allclose(grad[0], fd_E, rtol=1e-4)
    np.testing.assert_allclose(grad[1], fd_k, rtol=1e-4)
    assert grad[0] != 0 and grad[1] != 0


# --- vmap, grids and failures --------------------------------------------------------------

SMALL = dict(n_transient=20, n_record=2, samples_per_rev=64)


def test_vmapped_grid_equals_single_runs():
    omegas, k_s = [120.0, 139.0, 150.0], [2e6, 200e6]
    settings = {**SMALL, "samples_per_rev": 128}  # k_s = 200 MN/m needs >= 87 RK4 steps
    ds = rj.grid(rj.RotorParams(), {"omega": omegas, "k_s": k_s}, **settings)
    assert ds.poincare.dims == ("omega", "k_s", "revolution", "state")
    assert np.all(ds.status == 0)
    for w in omegas:
        for k in k_s:
            single = rj.simulate(rj.RotorParams(k_s=k), w, **settings)
            point = ds.sel(omega=w, k_s=k)
            np.testing.assert_allclose(point.poincare, single.poincare, rtol=1e-9, atol=1e-15)
            np.testing.assert_allclose(point.max_penetration, single.max_penetration, rtol=1e-9)


def test_vmap_over_initial_states():
    y0 = jnp.zeros((3, 8)).at[:, 0].set(jnp.array([0.0, 1e-3, -1e-3]))
    batch = jax.vmap(lambda y: rj.simulate(rj.RotorParams(), 120.0, y0=y, **SMALL))(y0)
    single = rj.simulate(rj.RotorParams(), 120.0, y0=y0[1], **SMALL)
    np.testing.assert_allclose(batch.poincare[1], single.poincare, rtol=1e-9, atol=1e-15)


def test_failed_grid_point_is_reported_and_others_complete():
    # One contact change per quarter revolution at most: the rubbing point (150 rad/s) fails,
    # the points that never touch complete.
    settings = dict(n_transient=4, n_record=2, samples_per_rev=4, contact="exact", max_events=1)
    ds = rj.grid(rj.RotorParams(), {"omega": [100.0, 150.0, 90.0]}, **settings)
    assert list(ds.status.values) == [0, rj.STATUS_NAMES.index("too_many_contact_changes"), 0]
    assert np.all(np.isfinite(ds.poincare.values[[0, 2]]))


def test_unstable_fixed_step_grid_is_refused_before_compute():
    with pytest.raises(ValueError, match="too few for fixed-step RK4"):
        rj.grid(rj.RotorParams(), {"omega": [120.0], "k_s": [20e6, 1e13]}, **SMALL)


def test_exact_mode_reports_max_steps_per_point():
    params = rj.RotorParams()
    sol = jax.vmap(lambda m: rj.simulate(params, 150.0, contact="exact", max_steps=2, **SMALL))(
        jnp.arange(2)
    )
    assert list(sol.status_name) == ["max_steps_reached"] * 2


# --- input checking ------------------------------------------------------------------------


@pytest.mark.parametrize(("kwargs", "match"), [
    (dict(omega=-1.0), "omega"),
    (dict(contact="magic"), "contact"),
    (dict(n_record=0), "n_record"),
    (dict(samples_per_rev=64, steps_per_rev=100), "steps_per_rev"),
    (dict(epsilon=0.0), "epsilon"),
    (dict(y0=jnp.zeros(4)), "y0"),
    (dict(contact="paper", adaptive=True), "adaptive"),
    (dict(contact="exact", adaptive=False, samples_per_rev=4), "steps_per_rev"),
])  # fmt: skip
def test_simulate_rejects_bad_input(kwargs, match):
    kwargs = {"omega": 100.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        rj.simulate(rj.RotorParams(), **kwargs)


def test_grid_rejects_bad_axes_before_compute():
    with pytest.raises(ValueError, match="unknown grid axis 'k_z'"):
        rj.grid(rj.RotorParams(), {"omega": [100.0], "k_z": [1.0]})
    with pytest.raises(ValueError, match="'k_s' is empty"):
        rj.grid(rj.RotorParams(), {"omega": [100.0], "k_s": []})
    with pytest.raises(ValueError, match="numeric"):
        rj.grid(rj.RotorParams(), {"omega": ["fast"]})
    with pytest.raises(ValueError, match=r"RotorParams\.beta"):
        rj.grid(rj.RotorParams(), {"omega": [100.0], "beta": [0.2, 1.5]})


def test_too_few_rk4_steps_for_a_stiff_support_is_refused_before_compute():
    params = rj.RotorParams(beta=0.5, k_s=200e6)
    # √(203e6/11.67) = 4171 rad/s; 2π · 4171 / (2.5 · 100) = 104.8.
    assert min_steps_per_rev(params, 100.0) == 105
    with pytest.raises(ValueError, match=r"steps_per_rev = 64 is too few .* must be >= 105"):
        rj.simulate(params, 100.0, samples_per_rev=64)


def test_small_angle_rotation_matches_cos_and_sin_up_to_an_eighth_turn():
    x = jnp.linspace(-jnp.pi / 4, jnp.pi / 4, 10001)
    cos, sin = _small_angle_cos_sin(x)
    np.testing.assert_allclose(cos, jnp.cos(x), rtol=0, atol=3e-16)
    np.testing.assert_allclose(sin, jnp.sin(x), rtol=0, atol=3e-16)

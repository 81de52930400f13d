"""`rotorjax.continuation` on the Table 1 rotor, against truths that do not continue: the
analytic no-rub orbit, a rotating-frame steady state of the full annular rub, finite-difference
monodromy matrices and brute-force simulation."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest
from helpers import CompileLog

import rotorjax as rj
from rotorjax._continuation import continuation
from rotorjax._vector_field import vector_field

PARAMS = rj.RotorParams()
_NAMES = ("m1", "e", "k_eq", "alpha", "c_eq", "delta0")
M1, E, K_EQ, ALPHA, C_EQ, DELTA0 = (float(getattr(PARAMS, name)) for name in _NAMES)


def no_rub_balance(radius, omega, params=PARAMS):
    """(m1 e ω²)² − A²[(k_eq + α A² − m1 ω²)² + (c_eq ω)²]: zero on the no-rub circle."""
    k_eq, alpha = float(params.k_eq), float(params.alpha)
    stiffness = k_eq + alpha * radius**2 - M1 * omega**2
    return (M1 * E * omega**2) ** 2 - radius**2 * (stiffness**2 + (C_EQ * omega) ** 2)


def analytic_grazing_speed(params=PARAMS):
    """The ω at which the no-rub circle's radius A reaches δ0 (bisection on the balance)."""
    low, high = 50.0, 200.0
    for _ in range(200):
        mid = (low + high) / 2
        low, high = (low, mid) if no_rub_balance(DELTA0, mid, params) > 0 else (mid, high)
    return (low + high) / 2


def smoothing_explains(omega_g, params=PARAMS, steps_per_rev=256):
    """How far the smoothed law's touch may lie from the analytic one, in ω: the law pushes
    from p = −ε on, and RK4's stages lie outside the step-end circle by r (π/N)²/2, so the
    touch moves by that much in A, hence in ω by it over dA/dω (from the balance
    B(A, ω) = 0: dA/dω = −B_ω / B_A)."""
    h, k = 1e-4, 1e-9
    b_omega = (no_rub_balance(DELTA0, omega_g + h, params)
               - no_rub_balance(DELTA0, omega_g - h, params)) / (2 * h)  # fmt: skip
    b_radius = (no_rub_balance(DELTA0 + k, omega_g, params)
                - no_rub_balance(DELTA0 - k, omega_g, params)) / (2 * k)  # fmt: skip
    shift = rj.DEFAULT_EPSILON + DELTA0 * (np.pi / steps_per_rev) ** 2 / 2
    return shift / (-b_omega / b_radius)


@pytest.fixture(scope="module")
def branch():
    """The synchronous branch of the smoothed law from 90 to 450 rad/s, at the defaults."""
    return continuation(PARAMS, "omega", 90.0, 450.0)


def special(ds, kind):
    return ds.isel(special_point=np.flatnonzero(ds.special_type.values == kind))


def test_branch_reaches_stop_with_many_points(branch):
    assert branch.attrs["reached_stop"] == 1
    assert branch.sizes["point"] >= 200
    assert branch.omega.values[0] == 90.0 and branch.omega.values[-1] > 450.0


def test_no_rub_part_is_the_analytic_circle(branch):
    no_rub = branch.where(branch.max_penetration < -1e-5, drop=True)
    assert no_rub.sizes["point"] >= 15  # 20 at the default steps
    radius = np.hypot(no_rub.poincare.values[:, 0], no_rub.poincare.values[:, 1])
    omega = no_rub.omega.values
    balance = (K_EQ + ALPHA * radius**2 - M1 * omega**2) ** 2 + (C_EQ * omega) ** 2
    # RK4 at 256 steps a revolution: 2.7e-8 relative (4th order; see the core tests).
    np.testing.assert_allclose(radius * np.sqrt(balance), M1 * E * omega**2, rtol=3e-8)
    np.testing.assert_allclose(no_rub.poincare.values[:, 2:4], 0.0, atol=1e-12)  # casing at rest


def test_smoothed_grazing_is_within_what_smoothing_explains(branch):
    grazing = special(branch, "grazing")
    assert grazing.sizes["special_point"] == 1
    omega_g = analytic_grazing_speed()
    explained = smoothing_explains(omega_g)
    value = float(grazing.special_value[0])
    assert abs(value - omega_g) < explained
    # The smoothed law's Neimark–Sacker pair leaves 2 mrad/s before: unstable at the touch.
    ns = float(special(branch, "neimark_sacker").special_value[0])
    assert value - 0.01 < ns < value and not bool(grazing.stable_before[0])


def test_exact_grazing_matches_the_analytic_speed():
    # RK4's stages lie outside the step-end circle by r (π/N)²/2, where the exact law
    # already pushes: 1.9e-7 m at N = 256 (2.3e-5 in ω), 3e-9 m at N = 2048 (3.6e-7).
    ds = continuation(PARAMS, "omega", 136.0, 140.0, contact="exact", steps_per_rev=2048,
                      ds_max=0.1)  # fmt: skip
    grazing = special(ds, "grazing")
    assert grazing.sizes["special_point"] == 1
    omega_g = analytic_grazing_speed()
    np.testing.assert_allclose(float(grazing.special_value[0]), omega_g, rtol=1e-6)
    # The exact law destabilises the orbit at the touch itself (a grazing bifurcation).
    assert bool(grazing.stable_before[0]) and not bool(grazing.stable_after[0])


# --- the full annular rub against a steady state that does not integrate -----------------

_PAIRS = ((0, 1), (2, 3), (4, 5), (6, 7))


def _rotation_generator():
    """Ĵ: d/dt of the rotation R(ωt) of every (z, y) pair is ω Ĵ R."""
    generator = np.zeros((8, 8))
    for z, y in _PAIRS:
        generator[y, z], generator[z, y] = 1.0, -1.0
    return jnp.asarray(generator)


def rotating_frame_orbit(omega, q_guess):
    """The synchronous orbit as an equilibrium of the rotating frame: the model is
    isotropic, so y(t) = R(ωt) y0 with velocities ω Ĵ q and accelerations −ω² q. Solves
    the 4 equations f_acc(0, y0) + ω² q = 0 by Newton (optimistix), then the multipliers
    exp(λ T) from the eigenvalues λ of A = f_y(0, y0) − ω Ĵ."""
    contact = rj.SmoothContact()
    generator = _rotation_generator()

    def state(q):
        return jnp.concatenate([q, omega * (generator[:4, :4] @ q)])

    def balance(x, _):  # x = q / δ0; the balance in units of m1 ω² δ0
        q = x * DELTA0
        acceleration = vector_field(0.0, state(q), (PARAMS, omega, contact))[4:]
        return (acceleration + omega**2 * q) / (omega**2 * DELTA0)

    newton = optx.Newton(rtol=1e-12, atol=1e-14)
    q = optx.root_find(balance, newton, q_guess / DELTA0, max_steps=50).value * DELTA0
    y0 = state(q)
    jac = jax.jacfwd(lambda y: vector_field(0.0, y, (PARAMS, omega, contact)))(y0)
    eigenvalues = np.linalg.eigvals(np.asarray(jac - omega * generator))
    multipliers = np.exp(eigenvalues * 2 * np.pi / omega)
    return np.asarray(y0), multipliers[np.argsort(-np.abs(multipliers))]


def test_full_annular_rub_matches_the_rotating_frame_steady_state(branch):
    ns = special(branch, "neimark_sacker")
    omega_ns = float(ns.special_value[-1])  # where the full annular rub regains stability
    rub = branch.where(branch.min_penetration > 1e-5, drop=True)
    picks = [int(np.argmin(np.abs(rub.omega.values - w)))
             for w in (200.0, omega_ns - 5, omega_ns + 5, 440.0)]  # fmt: skip
    for k in picks:
        point = rub.isel(point=k)
        omega = float(point.omega)
        y0, multipliers = rotating_frame_orbit(omega, jnp.asarray(point.poincare.values[:4]))
        penetration = np.hypot(y0[0] - y0[2], y0[1] - y0[3]) - DELTA0
        np.testing.assert_allclose(float(point.max_penetration), penetration, rtol=1e-6)
        np.testing.assert_allclose(point.poincare.values[:4], y0[:4], rtol=0, atol=1e-9)
        # The multipliers agree to RK4's error at 256 steps a revolution: 1.6e-8 for the
        # leading pairs, 3.5e-6 for the damped ones (3.2e-7 at 512, 2.3e-8 at 1024: 4th
        # order), and so does stability on each side of the NS.
        modulus = np.abs(point.multipliers.values)
        np.testing.assert_allclose(modulus[:4], np.abs(multipliers[:4]), atol=1e-7)
        np.testing.assert_allclose(modulus[4:], np.abs(multipliers[4:]), atol=1e-5)
        assert bool(point.stable) == bool(np.abs(multipliers).max() < 1) == (omega > omega_ns)


# --- multipliers -------------------------------------------------------------------------


def _fd_monodromy(y0, omega, h=1e-7):
    """Central differences of the one-revolution map (the same RK4 steps), column by column."""
    from rotorjax._analysis import smooth_revolution_map

    strobe = jax.jit(smooth_revolution_map(PARAMS, omega, 256, rj.DEFAULT_EPSILON))
    scale = np.array([DELTA0] * 4 + [DELTA0 * omega] * 4)
    columns = []
    for i in range(8):
        step = np.zeros(8)
        step[i] = h * scale[i]
        columns.append((np.asarray(strobe(y0 + step)) - np.asarray(strobe(y0 - step)))
                       / (2 * step[i]))  # fmt: skip
    return np.stack(columns, axis=1)


@pytest.mark.parametrize("omega", [120.0, 300.0, 430.0])  # stable, unstable, stable
def test_multipliers_match_finite_difference_monodromy(branch, omega):
    point = branch.isel(point=int(np.argmin(np.abs(branch.omega.values - omega))))
    monodromy = _fd_monodromy(point.poincare.values, float(point.omega))
    fd = np.linalg.eigvals(monodromy)
    fd = fd[np.argsort(-np.abs(fd))]
    np.testing.assert_allclose(np.abs(point.multipliers.values), np.abs(fd), atol=1e-6)
    assert bool(point.stable) == (omega != 300.0)


def test_neimark_sacker_points_have_a_pair_on_the_unit_circle(branch):
    ns = special(branch, "neimark_sacker")
    assert ns.sizes["special_point"] == 2
    for multipliers in ns.special_multipliers.values:
        np.testing.assert_allclose(np.abs(multipliers[:2]), 1.0, atol=1e-6)
        assert abs(multipliers[0].imag) > 1e-3 and np.isclose(multipliers[0], multipliers[1].conj())
    # Unstable between the two, stable outside.
    assert list(ns.stable_before.values) == [True, False]
    assert list(ns.stable_after.values) == [False, True]
    assert np.all((ns.frequency_ratio.values > 0) & (ns.frequency_ratio.values < 0.5))


# --- brute force -------------------------------------------------------------------------


@pytest.mark.parametrize("omega, stays", [(430.0, True), (300.0, False)])
def test_brute_force_from_the_branch_stays_where_it_is_stable(branch, omega, stays):
    point = branch.isel(point=int(np.argmin(np.abs(branch.omega.values - omega))))
    omega = float(point.omega)
    start = point.poincare.values + 1e-9  # a nanometre off the orbit
    ds = rj.bifurcation(PARAMS, [omega], ics=start[None], n_transient=300, n_record=8,
                        lyapunov=False)  # fmt: skip
    distance = np.abs(ds.strobe.values.ravel() - point.poincare.values[1])
    if stays:
        assert distance.max() < 1e-9
    else:  # a thousand times the start's distance, and growing
        assert distance.max() > 1e-6


# --- compiles and bad input --------------------------------------------------------------


def test_new_values_do_not_recompile(branch, caplog):
    with CompileLog(caplog) as log, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        continuation(PARAMS.replace(c_eq=300.0), "omega", 95.0, 97.5)
    assert [name for name in log.names if "continue" in name or "seed" in name] == []


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(param="speed", start=1.0, stop=2.0), "param = 'speed'"),
        (dict(start=100.0, stop=100.0), "must differ"),
        (dict(start=100.0, stop=200.0, period=0), "period = 0"),
        (dict(start=100.0, stop=200.0, contact="events"), "contact = 'events'"),
        (dict(param="k_s", start=1e6, stop=2e6), "omega is required"),
        (dict(param="k_s", start=-1e6, stop=2e6, omega=100.0), "start = -1000000.0 for 'k_s'"),
        (dict(start=-5.0, stop=200.0), "omega"),
        (dict(start=100.0, stop=200.0, y_seed=np.zeros(3)), "y_seed"),
    ],
)
def test_bad_input_is_refused_before_any_compute(kwargs, match, caplog):
    with CompileLog(caplog) as log, pytest.raises(ValueError, match=match):
        continuation(PARAMS, **kwargs)
    assert log.names == []


def test_a_seed_that_does_not_converge_names_its_residual():
    # Half a metre off: Newton's iterates leave for non-finite states.
    far = np.full(8, 0.5)
    with pytest.raises(ValueError, match=r"did not converge: max \|Pⁿ\(y\) − y\| / scale"):
        continuation(PARAMS, "omega", 250.0, 260.0, y_seed=far)


# --- derivatives of special points, branch switching, plots ------------------------------


def test_grazing_speed_gradient_matches_finite_differences_of_the_relocated_point(branch):
    import equinox as eqx

    from rotorjax._continuation import special_point_value

    index = int(np.flatnonzero(branch.special_type.values == "grazing")[0])

    def grazing_speed(beta):
        return special_point_value(eqx.tree_at(lambda p: p.beta, PARAMS, beta), branch, index)

    # The differences take their values from the gradient's own program (its primal
    # output): the same Newton solve, and no second compile.
    speed_and_gradient = jax.value_and_grad(grazing_speed)
    beta, h = jnp.asarray(0.1), 1e-4
    gradient = float(speed_and_gradient(beta)[1])
    up, down = (float(speed_and_gradient(beta + sign * h)[0]) for sign in (1, -1))
    central = (up - down) / (2 * h)
    np.testing.assert_allclose(gradient, central, rtol=1e-5)
    assert gradient < 0  # axial load softens the shaft: it touches at a lower speed


def test_grazing_test_derivative_does_not_depend_on_which_tied_step_rounds_highest(branch):
    # The synchronous orbit is a circle: every step's penetration is the largest to the last
    # bits. Forward and reverse mode round otherwise; both must give the test's derivative.
    from rotorjax._continuation._points import MapArgs, _defining_system, residual_from_attrs

    index = int(np.flatnonzero(branch.special_type.values == "grazing")[0])
    args = MapArgs.from_attrs(PARAMS, branch.attrs)
    u = args.scale(jnp.asarray(branch.special_state.values[index]),
                   float(branch.special_value.values[index]))  # fmt: skip
    grazing = lambda u: _defining_system(residual_from_attrs(branch.attrs), "grazing")(u, args)[-1]  # noqa: E731
    direction = jnp.linspace(-1.0, 1.0, u.shape[0])
    forward = jax.jvp(grazing, (u,), (direction,))[1]
    reverse = jnp.dot(jax.grad(grazing)(u), direction)
    np.testing.assert_allclose(forward, reverse, rtol=1e-9)


def test_special_point_value_refuses_a_branch_point_kind(branch):
    from rotorjax._continuation import special_point_value, switch_branch

    grazing = int(np.flatnonzero(branch.special_type.values == "grazing")[0])
    with pytest.raises(ValueError, match="must be a 'period_doubling'"):
        switch_branch(PARAMS, branch, grazing, 500.0)
    relabelled = branch.copy()
    relabelled["special_type"] = relabelled.special_type.copy(data=["branch_point"] * 3)
    with pytest.raises(ValueError, match="is a 'branch_point': must be one of"):
        special_point_value(PARAMS, relabelled, grazing)


def test_plot_branch_draws_stable_solid_unstable_dashed_and_keeps_the_legend_off(branch):
    import matplotlib

    matplotlib.use("Agg")
    fig, ax = rj.plot_branch(branch)
    curves = [line for line in ax.lines if line.get_linestyle() != "None"]
    assert {line.get_linestyle() for line in curves if line.get_xdata().size > 1} == {"-", "--"}
    drawn = sum(line.get_xdata().size for line in curves)
    assert drawn >= branch.sizes["point"]  # every point, each run joined to the next
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert {"stable", "unstable", "neimark sacker", "grazing"} <= set(labels)
    fig.canvas.draw()
    legend_box = ax.get_legend().get_window_extent()
    assert legend_box.x0 >= ax.get_window_extent().x1  # outside the axes, off the data
    with pytest.raises(ValueError, match="y = 'radius'"):
        rj.plot_branch(branch, y="radius")


def test_cli_prints_the_special_points_and_writes_the_dataset(tmp_path, capsys):
    import json

    from rotorjax._cli import main

    status = main(["continuation", "--start", "130", "--stop", "145", "--json",
                   "--out", str(tmp_path)])  # fmt: skip
    assert status == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    kinds = [point["type"] for point in summary["special_points"]]
    assert kinds == ["neimark_sacker", "grazing"]
    for point in summary["special_points"]:
        assert set(point) >= {"type", "param", "value", "multipliers", "stable_before",
                              "stable_after"}  # fmt: skip
        assert len(point["multipliers"]) == 8 and point["param"] == "omega"
    assert summary["special_points"][0]["stable_before"] is True
    import xarray as xr

    stored = xr.open_dataset(summary["dataset"], engine="h5netcdf")
    assert {"multipliers_real", "multipliers_imag", "stable", "max_penetration"} <= set(stored)
    assert (tmp_path / "continuation_omega_beta0.png").exists()


def test_cli_refuses_bad_input_with_status_2(capsys):
    from rotorjax._cli import main

    assert main(["continuation", "--start", "100", "--stop", "100"]) == 2
    assert "must differ" in capsys.readouterr().err


def test_two_parameter_grazing_curve_follows_the_analytic_first_touch(branch):
    from rotorjax._continuation._points import continue_special_point

    index = int(np.flatnonzero(branch.special_type.values == "grazing")[0])
    curve = continue_special_point(PARAMS, branch, index, "beta", 0.0, 0.5)
    assert curve.attrs["reached_stop"] == 1
    inside = curve.where(curve.beta <= 0.5, drop=True)
    assert inside.sizes["point"] >= 5
    for beta, omega in zip(inside.beta.values, inside.omega.values, strict=True):
        loaded = rj.RotorParams(beta=float(beta))
        omega_g = analytic_grazing_speed(loaded)
        assert abs(omega - omega_g) < smoothing_explains(omega_g, loaded)
    assert np.all(np.diff(inside.omega.values) < 0)  # axial load lowers the first touch
    # A first touch is inside every limit: 2.5 mm of deflection, 314–505 MPa of stress.
    assert bool(curve.valid.all()) and int(curve.violations.max()) == 0


@pytest.mark.parametrize("omega", [120.0, 430.0])  # no contact; a stable full annular rub
def test_exact_and_smoothed_laws_give_the_same_multipliers_away_from_grazing(branch, omega):
    point = branch.isel(point=int(np.argmin(np.abs(branch.omega.values - omega))))
    # Newton to 1e-10 relative: at 430 rad/s the state holds velocities of 6 m/s, and the
    # default 1e-12 is below the map's rounding there (residual 2e-14 m/s).
    exact = rj.find_periodic_orbit(PARAMS, float(point.omega), point.poincare.values,
                                   contact="exact", rtol=1e-10, atol=1e-13)  # fmt: skip
    assert bool(exact.converged)
    # The smoothed law differs from the exact one only within ε = 1 µm of the contact's
    # stage boundaries, which these orbits do not come near.
    np.testing.assert_allclose(np.asarray(exact.y0), point.poincare.values, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.asarray(exact.multipliers)),
                               np.abs(point.multipliers.values), atol=1e-6)  # fmt: skip


def test_folds_of_the_soft_support_branch_are_passed_with_a_unit_multiplier(branch):
    # k_s = 2 MN/m: the synchronous rub turns back at 453.19 rad/s and again at 292.40
    # (REPRODUCTION.md row 19); the same compiled programs as the fixture's branch.
    soft = continuation(PARAMS.replace(k_s=2e6), "omega", 200.0, 500.0)
    folds = special(soft, "fold")
    assert folds.sizes["special_point"] == 2
    np.testing.assert_allclose(folds.special_value.values, [453.19, 292.40], atol=0.01)
    for multipliers in folds.special_multipliers.values:
        closest = multipliers[np.argmin(np.abs(multipliers - 1))]
        np.testing.assert_allclose(complex(closest), 1.0, atol=1e-6)
    assert list(folds.stable_before.values) == [True, False]
    assert list(folds.stable_after.values) == [False, True]
    assert np.ptp(soft.omega.values) > 0 and soft.omega.values.max() > 453.0  # went round

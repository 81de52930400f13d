"""Basins of attraction: starting sets, features, grouping into named attractors."""

import warnings

import numpy as np
import pytest
from helpers import CompileLog

import rotorjax as rj
from rotorjax._basins import (
    FAILED,
    UNSETTLED,
    attractor_name,
    basins,
    disc_displacement_grid,
    random_disturbances,
)
from rotorjax._classify import CHAOTIC, QUASI_PERIODIC

PARAMS = rj.RotorParams()  # β = 0
#: One cheap setting shared by the no-rub and the two-attractor runs (one compile).
CHEAP = dict(n_transient=200, n_record=16, samples_per_rev=128, lyapunov=False)
NO_RUB_SPEED, TWO_ATTRACTOR_SPEED = 120.0, 500.0  # rad/s
GRID = disc_displacement_grid(3, 30e-3)  # rest in the centre, eight 30–42 mm displacements
SMALL = disc_displacement_grid(3, 0.3e-3)  # far from the clearance (2.5 mm)


@pytest.fixture(scope="module")
def two_attractors():
    return basins(PARAMS, TWO_ATTRACTOR_SPEED, GRID, **CHEAP)


@pytest.fixture(scope="module")
def no_rub():
    return basins(PARAMS, NO_RUB_SPEED, SMALL, **CHEAP)


def _direct_name(y0, omega):
    """A start's attractor name from one `rj.simulate`, its features computed in NumPy."""
    solver = {k: v for k, v in CHEAP.items() if k != "lyapunov"}
    sol = rj.simulate(PARAMS, omega, y0=y0, **solver)
    cfg = rj.SolverConfig(**solver)
    classes = rj.classify(sol, PARAMS, cfg, lyapunov=False)
    period = int(classes.period) or int(classes.settling_period)
    freq, amplitude = rj.full_spectrum(sol.ts, sol.ys[:, 0], sol.ys[:, 1], omega)
    ratio = freq[np.argmax(amplitude)]
    whirl = 1 if rj.whirl_direction(freq, amplitude) == "forward" else 0
    name = attractor_name(period - 1, period, int(classes.rub_form), whirl, ratio)
    radius = np.mean(np.hypot(np.asarray(sol.ys[:, 0]), np.asarray(sol.ys[:, 1])))
    return name, ratio, radius


def test_grid_shape_ordering_and_extent():
    states = np.asarray(disc_displacement_grid(4, 2e-3))
    assert states.shape == (16, 8)
    image = states.reshape(4, 4, 8)
    values = np.linspace(-2e-3, 2e-3, 4)
    np.testing.assert_array_equal(image[:, :, rj.STATE_NAMES.index("z1")], np.tile(values, (4, 1)))
    np.testing.assert_array_equal(
        image[:, :, rj.STATE_NAMES.index("y1")], np.tile(values, (4, 1)).T
    )
    np.testing.assert_array_equal(states[:, 2:], 0.0)
    np.testing.assert_array_equal(np.asarray(disc_displacement_grid(1, 1e-3)), np.zeros((1, 8)))


def test_random_set_is_reproducible_and_within_scales():
    scales = dict(disc_position=1e-3, casing_position=2e-4, disc_velocity=0.5)
    a = np.asarray(random_disturbances(500, seed=7, **scales))
    np.testing.assert_array_equal(a, np.asarray(random_disturbances(500, seed=7, **scales)))
    assert not np.array_equal(a, np.asarray(random_disturbances(500, seed=8, **scales)))
    bound = np.array([1e-3, 1e-3, 2e-4, 2e-4, 0.5, 0.5, 0.0, 0.0])
    assert a.shape == (500, 8)
    assert np.all(np.abs(a) <= bound)
    assert np.all(np.max(np.abs(a), axis=0) >= 0.9 * bound)  # fills [−scale, scale]
    np.testing.assert_array_equal(a[:, 6:], 0.0)


def test_no_contact_speed_is_one_no_rub_attractor_on_the_analytic_circle(no_rub):
    assert list(no_rub.name.values) == ["no_rub"]
    assert no_rub.fraction.item() == 1.0 and np.all(no_rub.label.values == 0)
    # The synchronous circle of Eq. (26) without contact: A (k_eq + α A² − m1 ω²) and c ω A
    # balance m1 e ω², solved by fixed-point iteration.
    m, e, w = float(PARAMS.m1), float(PARAMS.e), NO_RUB_SPEED
    k, alpha, c = float(PARAMS.k_eq), float(PARAMS.alpha), float(PARAMS.c_eq)
    radius = 1e-3
    for _ in range(200):
        radius = m * e * w**2 / np.hypot(k + alpha * radius**2 - m * w**2, c * w)
    np.testing.assert_allclose(no_rub.start_mean_radius.values, radius, rtol=1e-6)
    np.testing.assert_allclose(no_rub.whirl_frequency_ratio.item(), 1.0, atol=1e-9)


def test_two_attractor_speed_agrees_start_by_start_with_direct_solves(two_attractors):
    ds = two_attractors
    assert set(ds.name.values) == {"dry_whip", "synchronous_full_annular_rub"}
    for start in range(ds.sizes["start"]):
        name, ratio, radius = _direct_name(np.asarray(GRID[start]), TWO_ATTRACTOR_SPEED)
        assert ds.name.sel(attractor=ds.label[start]).item() == name
        np.testing.assert_allclose(ds.start_mean_radius[start], radius, rtol=1e-9)
        # within one spectral bin (1/n_record) of the direct spectrum's largest bin
        assert abs(ds.start_whirl_frequency_ratio[start] - ratio) <= 1 / CHEAP["n_record"]


def test_fractions_sum_to_one_with_binomial_stderr(two_attractors):
    ds = two_attractors
    n = ds.sizes["start"]
    np.testing.assert_allclose(ds.fraction.sum(), 1.0, rtol=1e-15)
    np.testing.assert_array_equal(
        ds["count"], [np.sum(ds.label.values == a) for a in ds.attractor.values]
    )
    f = ds["count"].values / n
    np.testing.assert_allclose(ds.fraction_stderr, np.sqrt(f * (1 - f) / n), rtol=1e-15)
    assert list(ds["count"].values) == sorted(ds["count"].values, reverse=True)


def test_unsettled_starts_form_their_own_class():
    states = random_disturbances(9, seed=0, disc_position=3e-3)
    settings = dict(CHEAP, n_transient=0)  # free vibration still decaying in the window
    ds = basins(PARAMS, NO_RUB_SPEED, states, **settings)
    unsettled = ds.label.values == UNSETTLED
    assert ds.name.sel(attractor=UNSETTLED).item() == "unsettled"
    assert ds["count"].sel(attractor=UNSETTLED).item() == unsettled.sum()
    assert not np.any(ds.settled.values[unsettled])
    # The truth, from direct solves, clear of the 5% boundary: halves whose mean radii
    # differ by over 7.5% or whose largest spectral peaks whirl in opposite directions are
    # unsettled; halves within 2.5% at the same peak frequency are settled.
    drifting, steady = [], []
    solver = {k: v for k, v in settings.items() if k != "lyapunov"}
    for y0 in np.asarray(states):
        sol = rj.simulate(PARAMS, NO_RUB_SPEED, y0=y0, **solver)
        ys, ts, half = np.asarray(sol.ys), np.asarray(sol.ts), sol.ys.shape[0] // 2
        peaks, radii = [], []
        for part in (slice(0, half), slice(half, None)):
            freq, amplitude = rj.full_spectrum(ts[part], ys[part, 0], ys[part, 1], NO_RUB_SPEED)
            peaks.append(freq[np.argmax(amplitude)])
            radii.append(np.mean(np.hypot(ys[part, 0], ys[part, 1])))
        change = abs(radii[0] - radii[1]) / max(radii)
        drifting.append(change > 0.075 or np.sign(peaks[0]) != np.sign(peaks[1]))
        steady.append(change < 0.025 and abs(peaks[0] - peaks[1]) < 1e-9)
    drifting, steady = np.array(drifting), np.array(steady)
    assert drifting.any() and steady.any()
    assert np.all(unsettled[drifting]) and not np.any(unsettled[steady])


def test_a_failed_solve_is_its_own_class_and_does_not_stop_the_others():
    states = np.zeros((2, 8))
    states[1, 0] = 30e-3  # deep contact: more adaptive steps than allowed
    settings = dict(n_transient=2, n_record=2, samples_per_rev=16, contact="smooth", adaptive=True,
                    max_steps=1000, rtol=1e-6, atol=1e-9, lyapunov=False)  # fmt: skip
    ds = basins(PARAMS, NO_RUB_SPEED, states, **settings)
    assert ds.label.values[1] == FAILED and ds.status.values[1] != 0
    assert ds.label.values[0] != FAILED and ds.status.values[0] == 0
    assert ds.name.sel(attractor=FAILED).item() == "failed"


@pytest.mark.parametrize(
    "features, name",
    [
        ((0, 1, 0, 1, 1.0), "no_rub"),
        ((0, 1, 1, 1, 1.0), "synchronous_partial_rub"),
        ((0, 1, 2, 1, 1.01), "synchronous_full_annular_rub"),
        ((QUASI_PERIODIC, 0, 2, 0, -1.27), "dry_whip"),
        ((0, 1, 2, 0, -3.19), "dry_whip"),  # a period-1 backward whip is still a whip
        ((QUASI_PERIODIC, 0, 2, 0, -1.0), "quasi_periodic"),  # backward synchronous
        ((1, 2, 2, 1, 1.0), "period_2"),
        ((0, 1, 2, 1, 2.0), "period_1"),  # period-1 but not at ω
        ((QUASI_PERIODIC, 0, 1, 1, 0.4), "quasi_periodic"),
        ((CHAOTIC, 0, 1, 0, -0.4), "chaotic"),
        ((-1, 0, 1, 1, 0.4), "aperiodic"),
    ],
)
def test_naming_rules(features, name):
    assert attractor_name(*features) == name


def test_naming_tolerance_decides_synchronous():
    assert attractor_name(0, 1, 2, 1, 1.05, frequency_atol=0.1) == "synchronous_full_annular_rub"
    assert attractor_name(0, 1, 2, 1, 1.05, frequency_atol=0.02) == "period_1"


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 7))), "initial_states has shape"),
        (lambda: basins(PARAMS, 500.0, np.zeros(8)), "initial_states has shape"),
        (lambda: basins(PARAMS, 0.0, np.zeros((3, 8))), "omega = 0.0"),
        (lambda: basins(PARAMS, -5.0, np.zeros((3, 8))), "omega = -5.0"),
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 8)), frequency_atol=-0.1), "frequency_atol"),
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 8)), radius_rtol=-1.0), "radius_rtol"),
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 8)), n_record=1), "n_record = 1"),
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 8)), chunk_size=0), "chunk_size = 0"),
        (lambda: basins(PARAMS, 500.0, np.zeros((3, 8)), n_transiant=3), "n_transiant"),
        (lambda: disc_displacement_grid(0, 1e-3), "n = 0"),
        (lambda: disc_displacement_grid(3, 0.0), "radius = 0.0"),
        (lambda: disc_displacement_grid(3, -1e-3), "radius = -0.001"),
        (lambda: random_disturbances(0, seed=1, disc_position=1e-3), "n = 0"),
        (lambda: random_disturbances(3, seed=1, disc_position=-1e-3), "disc_position"),
        (lambda: random_disturbances(3, seed=-1, disc_position=1e-3), "seed = -1"),
    ],
)
def test_bad_input_is_refused_before_any_compute(call, match, caplog):
    with CompileLog(caplog) as log, pytest.raises(ValueError, match=match):
        call()
    assert log.names == []


def test_new_omega_does_not_recompile(no_rub, caplog):
    with CompileLog(caplog) as log, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = basins(PARAMS, NO_RUB_SPEED + 1.5, SMALL, **CHEAP)
    assert ds.attrs["omega"] == NO_RUB_SPEED + 1.5
    assert log.names == []

"""Basins along a parameter (matched attractors), run-up/run-down hysteresis and their plots."""

import warnings

import numpy as np
import pytest
import xarray as xr
from helpers import CompileLog

import rotorjax as rj
from rotorjax._basins import (
    UNSETTLED,
    basin_fractions,
    basins,
    disc_displacement_grid,
    hysteresis,
    hysteresis_labels,
    match_attractors,
)
from rotorjax._plots import plot_basin_fractions, plot_basin_image

PARAMS = rj.RotorParams()  # β = 0
CHEAP = dict(n_transient=200, n_record=16, samples_per_rev=128, lyapunov=False)
SOLVER = {k: v for k, v in CHEAP.items() if k != "lyapunov"}
SPEEDS = [500.0, 510.0]  # rad/s: dry whip at both; the rest start changes attractor
GRID = disc_displacement_grid(3, 30e-3)
REST = 4  # the grid's centre start: z1 = y1 = 0, rest
CONTINUOUS = ("whirl_frequency_ratio", "mean_radius", "max_penetration")
DISCRETE = ("motion", "period", "rub_form", "whirl")


@pytest.fixture(scope="module")
def sweep():
    return basin_fractions(PARAMS, "omega", SPEEDS, GRID, **CHEAP)


@pytest.fixture(scope="module")
def separate():
    return [basins(PARAMS, w, GRID, **CHEAP) for w in SPEEDS]


@pytest.fixture(scope="module")
def hyst():
    return hysteresis(PARAMS, "omega", SPEEDS, **CHEAP)


def _global_of(sweep, i, ds):
    """Local label (of a separate `basins` call at value i) -> global id, one to one."""
    pairs = set(zip(ds.label.values.tolist(), sweep.label.values[i].tolist(), strict=True))
    local, global_ = zip(*pairs, strict=True)
    assert len(set(local)) == len(pairs) == len(set(global_))  # a bijection
    return dict(pairs)


# --- basin_fractions ---------------------------------------------------------------------------


def test_each_value_equals_a_separate_basins_call(sweep, separate):
    for i, ds in enumerate(separate):
        mapping = _global_of(sweep, i, ds)
        row = sweep.isel(omega=i)
        for a in ds.attractor.values:
            one = ds.sel(attractor=a)
            if a < 0:
                special = {-1: "unsettled_fraction", -2: "failed_fraction"}[int(a)]
                assert row[special].item() == one.fraction.item()
                continue
            g = row.sel(attractor=mapping[int(a)])
            assert g.name.item() == one.name.item()
            assert g.fraction.item() == one.fraction.item()
            assert g["count"].item() == one["count"].item()
            assert g.fraction_stderr.item() == pytest.approx(one.fraction_stderr.item(), rel=1e-15)
            for key in DISCRETE:
                assert g[key].item() == one[key].item()
            for key in CONTINUOUS:
                np.testing.assert_allclose(g[key], one[key], rtol=1e-9)
            np.testing.assert_allclose(g.poincare, one.poincare, rtol=1e-9, atol=1e-15)
        absent = [g for g in sweep.attractor.values if g not in mapping.values()]
        assert np.all(row.fraction.sel(attractor=absent).values == 0)
        assert np.all(np.isnan(row.mean_radius.sel(attractor=absent).values))
        assert np.all(row.name.sel(attractor=absent).values == "")


def test_fractions_with_unsettled_and_failed_sum_to_one(sweep):
    total = sweep.fraction.sum("attractor") + sweep.unsettled_fraction + sweep.failed_fraction
    np.testing.assert_allclose(total, 1.0, rtol=1e-15)
    for i in range(sweep.sizes["omega"]):
        labels = sweep.label.values[i]
        np.testing.assert_array_equal(
            sweep["count"].values[i], [np.sum(labels == g) for g in sweep.attractor.values]
        )


def test_the_dry_whip_keeps_its_id_and_a_new_attractor_gets_a_new_one(sweep, separate):
    whip = [ds.attractor.values[ds.name.values == "dry_whip"] for ds in separate]
    assert [w.size for w in whip] == [1, 1]  # the truth: one dry whip at each speed
    ids = {_global_of(sweep, i, ds)[int(whip[i][0])] for i, ds in enumerate(separate)}
    assert len(ids) == 1
    (g,) = ids
    assert sweep.attractor_name.sel(attractor=g).item() == "dry_whip"
    ratio = sweep.whirl_frequency_ratio.sel(attractor=g).values
    radius = sweep.mean_radius.sel(attractor=g).values
    assert abs(ratio[1] - ratio[0]) < 0.05 * abs(ratio[0]) and ratio[0] < -1.1
    np.testing.assert_allclose(radius[1], radius[0], rtol=0.01)
    # The rest start: the separate calls give attractors of different periods, so no match.
    rest = [ds.sel(attractor=ds.label.values[REST]) for ds in separate]
    assert rest[0].period.item() != rest[1].period.item()
    assert sweep.label.values[0, REST] != sweep.label.values[1, REST]
    assert set(sweep.attractor.values) == {0, 1, 2}


def _fake(features):
    """A `basins`-like dataset of attractors given as (discrete..., ratio, radius) rows."""
    rows = np.array(features, dtype=float).reshape(-1, 6)
    data = {k: ("attractor", rows[:, j].astype(int)) for j, k in enumerate(DISCRETE)}
    data.update(whirl_frequency_ratio=("attractor", rows[:, 4]),
                mean_radius=("attractor", rows[:, 5]))  # fmt: skip
    return xr.Dataset(data, coords={"attractor": np.arange(len(rows))})


def test_matching_rule_on_hand_made_attractors():
    whip, sync = (-1, 0, 2, 0, -1.30, 30e-3), (0, 1, 2, 1, 1.0, 2.6e-3)
    per_value = [
        _fake([whip, sync]),
        _fake([(*sync[:5], 2.7e-3), (*whip[:4], -1.25, 30.5e-3)]),  # order swapped: same ids
        _fake([(*whip[:4], -1.2, 31e-3), (1, 2, 2, 1, 1.0, 2.6e-3)]),  # period 2: new id
        _fake([(*whip[:4], -1.2, 80e-3)]),  # the radius more than doubled: new id
        _fake([sync]),  # absent at the last two values, then back: its old id
    ]
    mapping = match_attractors(per_value, range(5), tolerance=0.25)
    assert mapping == [{0: 0, 1: 1}, {0: 1, 1: 0}, {0: 0, 1: 2}, {0: 3}, {0: 1}]
    # Matched in the order given (here: increasing values), not in the list's order.
    assert match_attractors(per_value[:2][::-1], [1, 0], 0.25) == [{0: 1, 1: 0}, {0: 0, 1: 1}]


def test_a_coating_modulus_sweep_equals_basins_at_each_modulus():
    moduli = [150e9, 250e9]
    ds = basin_fractions(PARAMS, "E_coating", moduli, np.asarray(GRID)[:4], omega=500.0, **CHEAP)
    assert ds.attrs["param"] == "E_coating" and ds.attrs["omega"] == 500.0
    for i, modulus in enumerate(moduli):
        truth = basins(PARAMS.replace(E1=modulus, E2=modulus), 500.0, np.asarray(GRID)[:4], **CHEAP)
        mapping = _global_of(ds, i, truth)
        for a, g in mapping.items():
            if a >= 0:
                np.testing.assert_allclose(
                    ds.mean_radius.isel(E_coating=i).sel(attractor=g),
                    truth.mean_radius.sel(attractor=a), rtol=1e-9,
                )  # fmt: skip


def test_new_values_do_not_recompile(sweep, hyst, caplog):
    with CompileLog(caplog) as log, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = basin_fractions(PARAMS, "omega", [505.0, 515.0], GRID, **CHEAP)
        h = hysteresis(PARAMS, "omega", [505.0, 515.0], **CHEAP)
    assert list(ds.omega.values) == [505.0, 515.0] and list(h.omega.values) == [505.0, 515.0]
    assert log.names == []


# --- hysteresis --------------------------------------------------------------------------------


def test_hysteresis_chains_end_states_like_direct_solves(hyst, separate):
    rest = np.zeros(8)
    for direction, speeds in (("up", SPEEDS), ("down", SPEEDS[::-1])):
        y = rest
        for k, w in enumerate(speeds):
            sol = rj.simulate(PARAMS, w, y0=y, **SOLVER)
            point = hyst.sel(direction=direction, omega=w)
            # the previous end state, to round-off (another compiled program than simulate's)
            np.testing.assert_allclose(point.y_start, y, rtol=1e-9, atol=1e-15)
            np.testing.assert_allclose(point.y_final, sol.y_final, rtol=1e-9, atol=1e-15)
            radius = np.mean(np.hypot(np.asarray(sol.ys[:, 0]), np.asarray(sol.ys[:, 1])))
            np.testing.assert_allclose(point.mean_radius, radius, rtol=1e-9)
            if k == 0:  # from rest: the grid's rest start of a separate basins call
                ds = separate[SPEEDS.index(w)]
                assert point.name.item() == ds.name.sel(attractor=ds.label.values[REST]).item()
                for key in (*DISCRETE, *CONTINUOUS):
                    np.testing.assert_allclose(point[key], ds[f"start_{key}"][REST], rtol=1e-9)
            y = np.asarray(sol.y_final)


def test_hysteresis_states_match_the_sweeps_attractors(sweep, hyst):
    labels = hysteresis_labels(sweep, hyst)
    # The first state of each sweep is the rest start's trajectory of the basins sweep.
    assert labels.sel(direction="up", omega=SPEEDS[0]).item() == sweep.label.values[0, REST]
    assert labels.sel(direction="down", omega=SPEEDS[1]).item() == sweep.label.values[1, REST]
    assert labels.dtype.kind == "i" and np.all(labels.values >= -3)


def test_hysteresis_labels_use_each_attractor_where_it_is_nearest_present():
    # Attractor 1 is present only at ω = 1 (count 0 at 2 and 3), attractor 0 everywhere.
    count = np.array([[5, 4], [9, 0], [9, 0]])
    ratio, radius = np.array([[-1.3, 1.0]] * 3), np.array([[30e-3, 2.6e-3]] * 3)
    fractions = xr.Dataset(
        {"count": (("omega", "attractor"), count),
         "whirl_frequency_ratio": (("omega", "attractor"), ratio),
         "mean_radius": (("omega", "attractor"), radius),
         **{k: (("omega", "attractor"), np.array([[v0, v1]] * 3))
            for k, v0, v1 in zip(DISCRETE, (-1, 0, 2, 0), (0, 1, 2, 1), strict=True)}},
        coords={"omega": [1.0, 2.0, 3.0], "attractor": [0, 1]},
        attrs={"param": "omega", "match_tolerance": 0.25},
    )  # fmt: skip
    states = {  # (name, motion, period, rub form, whirl, ratio, radius) at ω = 3
        "sync": ("synchronous_full_annular_rub", 0, 1, 2, 1, 1.0, 2.7e-3),
        "period_2": ("period_2", 1, 2, 2, 1, 1.0, 2.7e-3),
        "unsettled": ("unsettled", -1, 0, 2, 1, 1.0, 2.7e-3),
    }
    rows = np.array([v[1:] for v in states.values()], dtype=float)
    hyst = xr.Dataset(
        {"name": (("direction", "omega"), [[v[0]] for v in states.values()]),
         **{k: (("direction", "omega"), rows[:, [j]].astype(int))
            for j, k in enumerate(DISCRETE)},
         "whirl_frequency_ratio": (("direction", "omega"), rows[:, [4]]),
         "mean_radius": (("direction", "omega"), rows[:, [5]])},
        coords={"direction": list(states), "omega": [3.0]},
    )  # fmt: skip
    np.testing.assert_array_equal(hysteresis_labels(fractions, hyst).values, [[1], [-3], [-1]])


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: basin_fractions(PARAMS, "speed", SPEEDS, GRID), "param = 'speed'"),
        (lambda: basin_fractions(PARAMS, "omega", [], GRID), "is empty"),
        (lambda: basin_fractions(PARAMS, "omega", [500.0, np.nan], GRID), "must be finite"),
        (lambda: basin_fractions(PARAMS, "omega", [-5.0], GRID), "must be > 0"),
        (lambda: basin_fractions(PARAMS, "mu", [0.1], GRID), "omega is required"),
        (lambda: basin_fractions(PARAMS, "omega", SPEEDS, GRID, omega=5.0), "swept parameter"),
        (lambda: basin_fractions(PARAMS, "beta", [1.5], GRID, omega=500.0), "beta"),
        (lambda: basin_fractions(PARAMS, "omega", SPEEDS, np.ones((9, 7))), "initial_states"),
        (lambda: basin_fractions(PARAMS, "omega", SPEEDS, GRID, match_tolerance=-1), "match_"),
        (lambda: basin_fractions(PARAMS, "omega", SPEEDS, GRID, n_record=1), "n_record = 1"),
        (lambda: basin_fractions(PARAMS, "omega", SPEEDS, GRID, n_transiant=3), "n_transiant"),
        (lambda: hysteresis(PARAMS, "speed", SPEEDS), "param = 'speed'"),
        (lambda: hysteresis(PARAMS, "k_s", [1e6, 2e6]), "omega is required"),
        (lambda: hysteresis(PARAMS, "omega", [np.inf]), "must be finite"),
        (lambda: hysteresis(PARAMS, "omega", SPEEDS, y0=np.zeros(7)), "y0 has shape"),
        (lambda: hysteresis(PARAMS, "omega", SPEEDS, y0=np.full(8, np.nan)), "inf or NaN"),
        (lambda: hysteresis(PARAMS, "omega", SPEEDS, chunk_size=4), "chunk_size"),
    ],
)
def test_bad_input_is_refused_before_any_compute(call, match, caplog):
    with CompileLog(caplog) as log, pytest.raises(ValueError, match=match):
        call()
    assert log.names == []


# --- plots -------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    yield plt
    plt.close("all")


def _colour(label):
    import matplotlib.pyplot as plt

    return np.array(plt.get_cmap("tab10")(label % 10))


def test_fractions_plot_has_one_band_per_attractor_and_the_hysteresis_strips(plt, sweep, hyst):
    from matplotlib.collections import PathCollection, PolyCollection

    _, ax = plot_basin_fractions(sweep)
    bands = [c for c in ax.collections if isinstance(c, PolyCollection)]
    assert len(bands) == sweep.sizes["attractor"]  # nothing unsettled or failed here
    names = zip(sweep.attractor.values, sweep.attractor_name.values, strict=True)
    assert [c.get_label() for c in bands] == [f"{g}: {n}" for g, n in names]
    np.testing.assert_allclose(bands[1].get_facecolor()[0], _colour(1))
    assert ax.get_legend() is not None
    _, ax = plot_basin_fractions(sweep, hysteresis=hyst)
    strips = [c for c in ax.collections if isinstance(c, PathCollection)]
    assert [c.get_label() for c in strips] == ["run-up state", "run-down state"]
    up = strips[0]
    np.testing.assert_allclose(up.get_offsets()[:, 1], 1.05)
    np.testing.assert_allclose(up.get_offsets()[:, 0], SPEEDS)
    first_up = sweep.label.values[0, REST]  # the state from rest at the first speed
    np.testing.assert_allclose(up.get_facecolor()[0], _colour(first_up))


def test_basin_image_shows_the_labels_and_marks_the_branch_state(plt, separate):
    from matplotlib.lines import Line2D

    ds = separate[0]
    fake_branch = xr.Dataset(
        {"poincare": (("point", "state"), np.arange(24.0).reshape(3, 8) * 1e-4)},
        coords={"omega": ("point", [300.0, 490.0, 700.0])}, attrs={"param": "omega"},
    )  # fmt: skip
    _, ax = plot_basin_image(ds, 3, branch=fake_branch)
    (image,) = ax.get_images()
    shown = np.asarray(image.get_array())
    assert shown.shape == (3, 3)
    codes = np.sort(ds.attractor.values)
    np.testing.assert_array_equal(codes[shown], ds.label.values.reshape(3, 3))
    # rows along y1: the start at z1 = +30 mm, y1 = −30 mm (start 2) is row 0, column 2
    assert image.get_extent()[1] == pytest.approx(45.0)
    stars = [line for line in ax.lines if isinstance(line, Line2D) and line.get_marker() == "*"]
    assert len(stars) == 1
    np.testing.assert_allclose(stars[0].get_xydata(), [[8e-4 * 1e3, 9e-4 * 1e3]])  # point 1
    names = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(n.startswith("0: dry_whip") for n in names)
    _, ax = plot_basin_image(ds, 3, branch=np.r_[1e-3, -2e-3, np.zeros(6)])
    np.testing.assert_allclose(ax.lines[-1].get_xydata(), [[1.0, -2.0]])
    with pytest.raises(ValueError, match="n = 4"):
        plot_basin_image(ds, 4)
    assert UNSETTLED not in ds.label.values  # every start settled: no grey in the image

"""`continuation_seeds` and per-point seeds of `sensitivity_map`, on the β = 0 full annular
rub continued from ω = 500 rad/s, against truths that do not continue: Newton shooting
(`find_periodic_orbit`) at each grid point, the one-seed map, and a branch run alone."""

import jax
import numpy as np
import pytest
import xarray as xr
from helpers import FULL_ANNULAR_RUB, CompileLog

import rotorjax as rj
from rotorjax import _batching, _sensitivity_map
from rotorjax._continuation import _seeds
from rotorjax._continuation._arclength import continue_branch
from rotorjax._continuation._seeds import continuation_seeds

PARAMS = FULL_ANNULAR_RUB.params
OMEGA_SEED = FULL_ANNULAR_RUB.omega  # rad/s
STEPS = 64  # per revolution: RK4 needs 9 here
# The rub orbit loses stability in a Neimark–Sacker bifurcation near 435 rad/s: below it a
# simulation from the ω = 500 orbit drifts off, and the one-seed map finds nothing.
AXES = {"omega": [420.0, 460.0, 500.0, 540.0], "E_coating": [100e9, 210e9]}
MAP = dict(response="max_normal_force", wrt=("E_coating", "k_s"), n_transient=300, n_record=16,
           steps_per_rev=STEPS)  # fmt: skip


def scale(omega):
    """The continuation's state scale: positions in δ0, velocities in δ0 ω (m, m/s)."""
    delta0 = float(PARAMS.delta0)
    return np.array([delta0] * 4 + [delta0 * omega] * 4)


#: What XLA compiled for the one-seed map, and then for the seeded map.
COMPILED = {}


@pytest.fixture(scope="module")
def seeds():
    return continuation_seeds(PARAMS, AXES, omega=OMEGA_SEED, steps_per_rev=STEPS)


@pytest.fixture(scope="module")
def one_seed_map(seeds):
    y0 = seeds.sel(omega=OMEGA_SEED, E_coating=float(PARAMS.E1)).values
    with CompileLog() as log:
        ds = rj.sensitivity_map(PARAMS, AXES, y0=y0, **MAP)
    COMPILED["one_seed_map"] = log.names
    return ds


@pytest.fixture(scope="module")
def seeded_map(seeds, one_seed_map):
    with CompileLog() as log:
        ds = rj.sensitivity_map(PARAMS, AXES, y0=seeds, **MAP)
    COMPILED["seeded_map"] = log.names
    return ds


def test_one_seed_and_per_point_seeds_share_the_programs(seeded_map):
    # The map's two programs: its simulations (sharded) and its shooting (one device, its
    # loops XLA's thunks). The choice of start is data, not a static setting.
    for program in ("jit(_sharded_call)", "jit(_one_device_newton_call)"):
        assert program in COMPILED["one_seed_map"]
        assert program not in COMPILED["seeded_map"]


def test_the_maps_simulations_shard_and_its_shooting_runs_on_one_device(
    seeds, seeded_map, monkeypatch
):
    calls = []

    def spy(point, shared, batched, **options):
        calls.append((options.get("shard", True), options.get("loop_kernels", True)))
        return _batching.map_in_chunks(point, shared, batched, **options)

    monkeypatch.setattr(_sensitivity_map, "map_in_chunks", spy)
    ds = rj.sensitivity_map(PARAMS, AXES, y0=seeds, **MAP)
    # (shard, loop kernels): the simulations over every device, the shooting on one.
    assert calls == [(True, True), (False, False)]
    xr.testing.assert_identical(ds, seeded_map)


def orbit(omega, modulus, y_seed):
    params = rj.with_coating_modulus(PARAMS, modulus)
    return rj.find_periodic_orbit(params, omega, y_seed, steps_per_rev=STEPS,
                                  epsilon=rj.DEFAULT_EPSILON)  # fmt: skip


def test_seeds_are_labelled_in_the_axes_order(seeds):
    assert seeds.dims == ("omega", "E_coating", "state")
    np.testing.assert_array_equal(seeds.omega.values, AXES["omega"])
    np.testing.assert_array_equal(seeds.E_coating.values, AXES["E_coating"])
    swapped = {"E_coating": AXES["E_coating"], "omega": [500.0]}
    flipped = continuation_seeds(PARAMS, swapped, omega=OMEGA_SEED, steps_per_rev=STEPS)
    assert flipped.dims == ("E_coating", "omega", "state")


def test_every_seed_is_near_a_fixed_point_of_the_map(seeds):
    """Linear interpolation between branch points (Δs ≤ 0.1 in scaled units) leaves the
    seed within O(Δs²) of the orbit: 5e-4 δ0 at most here."""
    for omega in AXES["omega"]:
        for modulus in AXES["E_coating"]:
            y = seeds.sel(omega=omega, E_coating=modulus).values
            found = orbit(omega, modulus, y)
            assert bool(found.converged)
            distance = np.max(np.abs(np.asarray(found.y0) - y) / scale(omega))
            assert distance < 1e-3, (omega, modulus, distance)


def test_at_the_seed_speed_the_seeds_are_the_orbits_themselves(seeds):
    rest = rj.simulate(PARAMS, OMEGA_SEED, n_transient=600, n_record=2, samples_per_rev=128)
    for modulus in AXES["E_coating"]:
        truth = orbit(OMEGA_SEED, modulus, rest.poincare[-1])
        assert bool(truth.converged)
        y = seeds.sel(omega=OMEGA_SEED, E_coating=modulus).values
        np.testing.assert_allclose(y / scale(OMEGA_SEED), truth.y0 / scale(OMEGA_SEED),
                                   rtol=0, atol=1e-10)  # fmt: skip


def test_seeded_map_finds_every_orbit_of_the_one_seed_map_and_more(one_seed_map, seeded_map):
    one, seeded = one_seed_map, seeded_map
    found = one.converged.values
    assert np.all(seeded.converged.values[found])
    same = found & np.isclose(seeded.value.values, one.value.values, rtol=1e-8, atol=0)
    # Where the two differ, the simulation from the one seed has settled on another orbit,
    # a stable one beside the unstable continued one (at 420 rad/s, 100 GPa: a 43 kN rub).
    other = found & ~same
    assert other.sum() <= 1
    assert np.all(one.stable.values[other]) and not np.any(seeded.stable.values[other])
    for name in ("value", "d_E_coating", "d_k_s", "max_multiplier"):
        np.testing.assert_allclose(seeded[name].values[same], one[name].values[same], rtol=1e-8)
    # The orbits only the seeds find: the unstable rub below the Neimark–Sacker speed.
    extra = seeded.converged.values & ~found
    assert extra.sum() >= 1
    assert np.all(seeded.max_multiplier.values[extra] > 1)
    assert not np.any(seeded.settled.values[extra])  # a simulation drifts off them
    assert np.all(np.isfinite(seeded.d_E_coating.values[seeded.converged.values]))


def test_a_nan_seed_fails_its_point_only(seeds, seeded_map):
    y = seeds.values.copy()
    y[1, 0] = np.nan
    ds = rj.sensitivity_map(PARAMS, AXES, y0=y, **MAP)
    others = np.ones(ds.converged.shape, bool)
    others[1, 0] = False
    assert not bool(ds.converged[1, 0]) and np.isnan(float(ds.d_k_s[1, 0]))
    for name in ("converged", "value", "d_E_coating", "d_k_s", "settled"):
        np.testing.assert_array_equal(ds[name].values[others], seeded_map[name].values[others])


def test_branches_in_one_call_are_the_branches_run_alone(monkeypatch):
    """Each lane of the vmapped call against `continue_branch` on that lane alone."""
    calls = []
    branches = _seeds._branches

    def record(residual, lanes, u0, ds_max, max_points):
        out = branches(residual, lanes, u0, ds_max, max_points)
        calls.append((residual, lanes, u0, ds_max, max_points, out))
        return out

    monkeypatch.setattr(_seeds, "_branches", record)
    continuation_seeds(PARAMS, {"omega": [480.0, 520.0]}, omega=OMEGA_SEED, steps_per_rev=STEPS)
    ((residual, lanes, u0, ds_max, max_points, out),) = calls
    assert u0.shape[0] == 2  # both directions
    for k in range(2):
        lane = jax.tree.map(lambda x, k=k: x[k], lanes)
        alone = continue_branch(_seeds._OrbitOnly(residual), u0[k], 1.0, 1.0, args=lane,
                                ds=_seeds._DS, ds_min=_seeds._DS_MIN, ds_max=ds_max,
                                max_points=max_points, rtol=_seeds._RTOL, atol=_seeds._ATOL,
                                max_newton=_seeds._MAX_NEWTON)  # fmt: skip
        n = int(alone.n_points)
        assert n == int(out.n_points[k]) and n > 2
        # Batched and unbatched XLA programs round differently: the last bits only.
        np.testing.assert_allclose(out.u[k, :n], alone.u[:n], rtol=0, atol=1e-14)


def test_interpolation_takes_the_first_passage_past_a_fold():
    """A branch x = 10 λ that folds back at λ = 0.8 (x jumps to 100 after it): each λ from
    the first segment that brackets it; NaN beyond the branch's last point."""
    lam = np.array([0.0, 0.5, 0.8, 0.6, 1.1, 7.0])  # the last row is past n_points
    x = np.where(np.arange(lam.size) < 3, 10 * lam, 100.0)
    us = np.stack([x, lam], axis=-1)[None]
    out = _seeds._interpolate(us, np.array([5]), np.array([[0.0, 0.25, 0.7, 0.9, 1.0, 1.2]]))
    np.testing.assert_allclose(out[0, :5, 0], [0.0, 2.5, 7.0, 100.0, 100.0])
    assert np.isnan(out[0, 5, 0])


@pytest.mark.parametrize(
    ("axes", "match"),
    [
        ({"omega": [480.0], "E_coating": [1e9], "k_s": [2e7]}, "at most one"),
        ({"E_coating": [1e9, 2e9]}, "'omega'"),
        ({"omega": [480.0], "bogus": [1.0]}, "'bogus' is not allowed"),
        ({"omega": [-480.0]}, "> 0 rad/s"),
    ],
)
def test_bad_axes_are_refused_before_any_compute(monkeypatch, axes, match):
    def must_not_run(*args, **kwargs):
        raise AssertionError("computed")

    monkeypatch.setattr(_seeds, "_branches", must_not_run)
    monkeypatch.setattr(_seeds, "_transient", must_not_run)
    with pytest.raises(ValueError, match=match):
        continuation_seeds(PARAMS, axes, omega=OMEGA_SEED)


def test_bad_seeds_are_refused_before_any_compute(monkeypatch, seeds):
    def must_not_run(*args, **kwargs):
        raise AssertionError("computed")

    monkeypatch.setattr(_sensitivity_map, "map_in_chunks", must_not_run)
    with pytest.raises(ValueError, match=r"\(4, 2, 8\)"):
        rj.sensitivity_map(PARAMS, AXES, y0=np.zeros((2, 4, 8)), **MAP)
    other = seeds.assign_coords(omega=seeds.omega.values + 1.0)
    with pytest.raises(ValueError, match="'omega' coordinate"):
        rj.sensitivity_map(PARAMS, AXES, y0=other, **MAP)
    with pytest.raises(ValueError, match="omega"):
        continuation_seeds(PARAMS, AXES, omega=None)

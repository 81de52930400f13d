"""Basins against independent truths: a textbook double well, the 1/√n convergence of
fractions, shooting at the two-attractor speed, and independence of chunks and devices."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import run_on_host_devices

import rotorjax as rj
from rotorjax._basins import basins, disc_displacement_grid
from rotorjax._basins._attractors import attractor_shares, group_starts
from rotorjax._solution import SUCCESS

PARAMS = rj.RotorParams()  # β = 0
CHEAP = dict(n_transient=200, n_record=16, samples_per_rev=128, lyapunov=False)
TWO_ATTRACTOR_SPEED = 500.0  # rad/s: dry whip and the synchronous full annular rub
GRID = disc_displacement_grid(3, 30e-3)

#: The Duffing double well x'' + δ x' − x + x³ = 0: damping δ (1/s), RK4 step (s), steps
#: before and inside the averaging window. Near x = ±1 the decay rate is δ/2, so after the
#: transient (35 s) a start is within e^(−8.75) ≈ 2e-4 of its well.
DELTA, DT, N_TRANSIENT, N_WINDOW = 0.5, 0.05, 700, 100
TOLERANCES = dict(frequency_atol=0.02, radius_rtol=0.05)


@jax.jit
def _duffing_features(x0, v0):
    """The mean of x and of |x| over the window after the transient, for every start."""

    def field(x, v):
        return v, -DELTA * v + x - x * x * x

    def step(state, _):
        x, v = state
        k1 = field(x, v)
        k2 = field(x + 0.5 * DT * k1[0], v + 0.5 * DT * k1[1])
        k3 = field(x + 0.5 * DT * k2[0], v + 0.5 * DT * k2[1])
        k4 = field(x + DT * k3[0], v + DT * k3[1])
        x = x + DT / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + DT / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return (x, v), x

    state, _ = jax.lax.scan(step, (x0, v0), None, length=N_TRANSIENT)
    _, xs = jax.lax.scan(step, state, None, length=N_WINDOW)
    return jnp.mean(xs, axis=0), jnp.mean(jnp.abs(xs), axis=0)


def _duffing_labels(x0, v0):
    """Labels by `group_starts` from the Duffing features, and the mean positions."""
    mean_x, mean_abs = (np.asarray(a) for a in _duffing_features(jnp.asarray(x0), jnp.asarray(v0)))
    features = dict(discrete=np.sign(mean_x)[:, None].astype(int),
                    whirl_frequency_ratio=np.zeros_like(mean_x), mean_radius=mean_abs)  # fmt: skip
    return group_starts(features, **TOLERANCES), mean_x


def _positive_share(labels, mean_x):
    """(fraction, fraction_stderr) of the attractor at x = +1."""
    present, _, fraction, stderr = attractor_shares(labels)
    (index,) = [i for i, c in enumerate(present) if np.mean(mean_x[labels == c]) > 0]
    return fraction[index], stderr[index]


def test_duffing_double_well_splits_a_symmetric_grid_in_halves():
    half = 0.2 + 0.4 * np.arange(5)  # 0.2 … 1.8
    values = np.concatenate([-half[::-1], half])  # exactly symmetric, no start at the saddle
    x0, v0 = (a.ravel() for a in np.meshgrid(values, values))
    labels, mean_x = _duffing_labels(x0, v0)
    present, count, fraction, stderr = attractor_shares(labels)
    assert list(present) == [0, 1]  # two attractors, every start settled
    # x = ±1: the wells of the potential −x²/2 + x⁴/4
    for c in present:
        np.testing.assert_allclose(np.abs(mean_x[labels == c]), 1.0, atol=1e-3)
    assert np.all(np.abs(fraction - 0.5) <= stderr) and count[0] == count[1]
    # start by start: (x, v) and (−x, −v) reach opposite wells; rows are ordered so that
    # start k and start n − 1 − k are each other's mirror image
    np.testing.assert_array_equal(x0[::-1], -x0)
    assert np.all(labels != labels[::-1])


#: Start-set sizes and seeds of the convergence study: the spread of the fraction over 40
#: seeds at each size, uniform starts in the symmetric box [−2, 2]², whose true fraction is 1/2.
SIZES, SEEDS = (32, 128, 512, 2048), range(40)


@pytest.fixture(scope="module")
def duffing_random_fractions():
    """fraction and fraction_stderr of x = +1, shape (sizes, seeds)."""
    rng = [np.random.default_rng(seed) for seed in SEEDS]
    starts = [[r.uniform(-2.0, 2.0, size=(2, n)) for r in rng] for n in SIZES]
    x0 = np.concatenate([s[0] for row in starts for s in row])
    v0 = np.concatenate([s[1] for row in starts for s in row])
    labels, mean_x = _duffing_labels(x0, v0)
    shares, end = [], 0
    for n in SIZES:
        for _ in SEEDS:
            part = slice(end, end + n)
            shares.append(_positive_share(labels[part], mean_x[part]))
            end += n
    return np.array(shares).reshape(len(SIZES), len(SEEDS), 2).transpose(2, 0, 1)


def test_fractions_converge_at_the_inverse_square_root_rate(duffing_random_fractions):
    fraction, _ = duffing_random_fractions
    rms_error = np.sqrt(np.mean((fraction - 0.5) ** 2, axis=1))  # the truth: 1/2 by symmetry
    slope = np.polyfit(np.log(SIZES), np.log(rms_error), 1)[0]
    # Over 40 seeds the RMS error has a relative spread of about 1/√(2·40) = 11%, so the
    # fitted slope over a 64× range of n has a standard deviation of about 0.04; ±0.2 is 5σ.
    assert abs(slope + 0.5) <= 0.2, slope


def test_reported_stderr_matches_the_spread_over_seeds(duffing_random_fractions):
    fraction, stderr = duffing_random_fractions
    rms_error = np.sqrt(np.mean((fraction - 0.5) ** 2, axis=1))
    # √(f(1−f)/n) against the measured spread, each within ±3 × its 11% relative spread
    np.testing.assert_allclose(rms_error / np.mean(stderr, axis=1), 1.0, atol=0.35)


@pytest.fixture(scope="module")
def two_attractors():
    return basins(PARAMS, TWO_ATTRACTOR_SPEED, GRID, **CHEAP)


def test_synchronous_rub_found_by_basins_is_stable_by_shooting(two_attractors):
    ds = two_attractors
    assert set(ds.name.values) == {"dry_whip", "synchronous_full_annular_rub"}
    np.testing.assert_allclose(ds.fraction.sum(), 1.0, rtol=1e-15)
    rub = ds.attractor.values[list(ds.name.values).index("synchronous_full_annular_rub")]
    points = np.asarray(ds.poincare.sel(attractor=rub))  # its stroboscopic points
    orbit = rj.find_periodic_orbit(PARAMS, TWO_ATTRACTOR_SPEED, points[-1],
                                   steps_per_rev=CHEAP["samples_per_rev"])  # fmt: skip
    assert bool(orbit.converged) and int(orbit.status) == SUCCESS
    largest = float(np.max(np.abs(orbit.multipliers)))
    assert largest < 1  # stable: basins could settle on it
    # It is the orbit the simulation was settling on (same model, same RK4 steps): by the
    # contraction estimate, the last point is within |P(x) − x| / (1 − |λ|max) of it.
    last_step = np.max(np.abs(points[-1] - points[-2]))
    assert np.max(np.abs(orbit.y0 - points[-1])) <= last_step / (1 - largest)


#: basins on the 3 × 3 grid less one corner, in chunks of 2 and of 64 starts, as hex floats.
#: Eight starts: each call's batch (2, or all 8) is a whole number of the CPU's vector lanes.
#: A batch with a remainder (e.g. all 9 starts) computes its last start in XLA's scalar
#: remainder loop, whose rounding differs in the last bits (1e-11 m after 216 revolutions);
#: labels and fractions agree even then.
SCRIPT = """
import json
import jax, numpy as np
import rotorjax as rj
from rotorjax._basins import basins, disc_displacement_grid
KEYS = ("label", "count", "fraction", "fraction_stderr", "start_whirl_frequency_ratio",
        "start_mean_radius", "start_max_penetration", "start_poincare", "status")
hexes = lambda a: [float(v).hex() for v in np.asarray(a, dtype=float).ravel()]
runs = {str(c): basins(rj.RotorParams(), 500.0, disc_displacement_grid(3, 30e-3)[:8],
                       n_transient=200, n_record=16, samples_per_rev=128, lyapunov=False,
                       chunk_size=c) for c in (2, 64)}
print(json.dumps({"devices": len(jax.devices()),
                  **{c: {k: hexes(ds[k]) for k in KEYS} | {"name": list(ds.name.values)}
                     for c, ds in runs.items()}}))
"""


def _run(devices):
    return run_on_host_devices(SCRIPT, devices)


@pytest.fixture(scope="module")
def one_and_two_devices():
    return _run(1), _run(2)


def test_basins_do_not_depend_on_the_chunk_size(one_and_two_devices):
    for run in one_and_two_devices:
        assert set(run["2"]["name"]) == {"dry_whip", "synchronous_full_annular_rub"}
        assert run["2"] == run["64"]  # to the last bit


def test_basins_do_not_depend_on_the_number_of_devices(one_and_two_devices):
    one, two = one_and_two_devices
    assert (one["devices"], two["devices"]) == (1, 2)
    assert one["2"] == two["2"] and one["64"] == two["64"]  # to the last bit

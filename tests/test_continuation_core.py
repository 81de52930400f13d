"""The continuation engine on textbook maps with known special points: the same code the
rotor's stroboscopic map will use (issue 15)."""

import jax
import jax.numpy as jnp
import numpy as np
from helpers import CompileLog

from rotorjax._continuation import continue_branch, locate_special_points


def logistic(u, args):
    """Fixed points of x → r x (1 − x): x* = 1 − 1/r, multiplier 2 − r (period doubling at
    r = 3)."""
    x, r = u[:-1], u[-1]
    return r * x * (1 - x) - x


def delayed_logistic(u, args):
    """Fixed points of (x, y) → (a x (1 − y), x): x = y = 1 − 1/a; multipliers solve
    μ² − μ + a − 1 = 0, so |μ|² = a − 1: Neimark–Sacker at a = 2, μ = e^{±iπ/3}."""
    x, y, a = u[0], u[1], u[-1]
    return jnp.stack([a * x * (1 - y) - x, x - y])


def fold_map(u, args):
    """Fixed points of x → x + λ − x²: x = ±√λ, a fold at λ = 0 (multiplier 1 − 2x = +1)."""
    x, lam = u[:-1], u[-1]
    return lam - x**2


def transcritical(u, args):
    """Fixed points of x → x + x (λ − x): x = 0 and x = λ cross at λ = 0 (a branch point)."""
    x, lam = u[:-1], u[-1]
    return x * (lam - x)


def _branch_and_points(residual, u0, direction, stop, corrected=False, **kwargs):
    branch = continue_branch(residual, jnp.asarray(u0), direction, stop, **kwargs)
    assert bool(branch.reached_stop)
    return branch, locate_special_points(residual, branch)


def test_logistic_branch_follows_the_analytic_fixed_point_and_doubles_at_r_3():
    branch, points = _branch_and_points(logistic, [0.6, 2.5], 1, 3.5)
    u = np.asarray(branch.u[: int(branch.n_points)])
    inside = u[:, 1] <= 3.5
    np.testing.assert_allclose(u[inside, 0], 1 - 1 / u[inside, 1], rtol=0, atol=1e-10)
    assert [p.kind for p in points] == ["period_doubling"]
    np.testing.assert_allclose(float(points[0].u[-1]), 3.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), -1.0, atol=1e-6)


def test_delayed_logistic_map_has_a_neimark_sacker_point_at_a_2():
    _, points = _branch_and_points(delayed_logistic, [1 - 1 / 1.5, 1 - 1 / 1.5, 1.5], 1,
                                        2.5)  # fmt: skip
    assert [p.kind for p in points] == ["neimark_sacker"]
    point = points[0]
    np.testing.assert_allclose(float(point.u[-1]), 2.0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(np.asarray(point.multipliers)), 1.0, atol=1e-6)
    np.testing.assert_allclose(float(point.frequency), 1 / 6, atol=1e-6)  # arg μ = π/3


def test_fold_is_passed_and_located_with_a_unit_multiplier():
    # From the upper branch x = √λ down through the fold and back up the lower one.
    branch, points = _branch_and_points(fold_map, [1.0, 1.0], -1, -1.0, ds=0.05)
    u = np.asarray(branch.u[: int(branch.n_points)])
    assert u[:, 0].min() < -0.5  # it went round the fold
    assert [p.kind for p in points] == ["fold"]
    np.testing.assert_allclose(np.asarray(points[0].u), [0.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), 1.0, atol=1e-6)


def test_branch_point_is_told_from_a_fold():
    _, points = _branch_and_points(transcritical, [0.0, -1.0], 1, 1.0)
    assert [p.kind for p in points] == ["branch_point"]
    np.testing.assert_allclose(float(points[0].u[-1]), 0.0, atol=1e-9)
    np.testing.assert_allclose(complex(points[0].multipliers[0]), 1.0, atol=1e-6)


def test_new_values_do_not_recompile(caplog):
    with CompileLog(caplog) as first:
        continue_branch(logistic, jnp.asarray([0.6, 2.5]), 1, 3.2, max_points=40)
    assert "jit(_continue)" in first.names
    with CompileLog(caplog) as later:
        branch = continue_branch(logistic, jnp.asarray([0.55, 2.2]), 1.0, 3.4, ds=0.02,
                                 ds_max=0.2, max_points=40)  # fmt: skip
    assert later.names == []
    assert bool(branch.reached_stop)


def logistic_twice(u, args):
    """Fixed points of the logistic map iterated twice: the period-2 orbit
    x± = [(r + 1) ± √((r + 1)(r − 3))] / (2r), which doubles again at r = 1 + √6."""
    x, r = u[:-1], u[-1]
    once = r * x * (1 - x)
    return r * once * (1 - once) - x


def test_branch_switching_at_period_doubling_follows_the_period_2_orbit():
    from rotorjax._continuation._detect import period_doubled_start

    _, points = _branch_and_points(logistic, [0.6, 2.5], 1, 3.2)
    doubling = points[0]
    m = jnp.asarray([[float(doubling.multipliers[0].real)]])
    u, converged = period_doubled_start(logistic_twice, doubling.u, m, 0.01, None, 1e-12, 1e-14,
                                        20)  # fmt: skip
    assert bool(converged)
    branch, again = _branch_and_points(logistic_twice, u, 1, 3.5, ds=0.01, corrected=True)
    rows = np.asarray(branch.u[: int(branch.n_points) - 1])
    x, r = rows[:, 0], rows[:, 1]
    upper = ((r + 1) + np.sqrt((r + 1) * (r - 3))) / (2 * r)
    lower = ((r + 1) - np.sqrt((r + 1) * (r - 3))) / (2 * r)
    np.testing.assert_allclose(np.minimum(abs(x - upper), abs(x - lower)), 0.0, atol=1e-10)
    assert [p.kind for p in again] == ["period_doubling"]
    np.testing.assert_allclose(float(again[0].u[-1]), 1 + np.sqrt(6), rtol=0, atol=1e-9)


# --- a forced Duffing oscillator's fold, against harmonic balance -------------------------

ZETA, GAMMA, FORCE, DUFFING_STEPS = 0.05, 1.0, 0.1, 256


def duffing_map(u, args):
    """Fixed points of the stroboscopic map of x'' + 2ζx' + x + γx³ = F cos Ωt over one
    forcing period, by RK4 (`DUFFING_STEPS` steps)."""
    state, omega = u[:-1], u[-1]
    dt = 2 * jnp.pi / omega / DUFFING_STEPS

    def field(t, y):
        x, v = y
        return jnp.stack([v, FORCE * jnp.cos(omega * t) - 2 * ZETA * v - x - GAMMA * x**3])

    def step(n, y):
        t = n * dt
        k1 = field(t, y)
        k2 = field(t + dt / 2, y + dt / 2 * k1)
        k3 = field(t + dt / 2, y + dt / 2 * k2)
        k4 = field(t + dt, y + dt * k3)
        return y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    return jax.lax.fori_loop(0, DUFFING_STEPS, step, state) - state


def harmonic_balance_fold(omega_guess, x0, v0, harmonics=(1, 3, 5, 7), samples=64):
    """The fold of the Duffing response by harmonic balance with odd harmonics, an
    independent method: Newton (jax.jacfwd) on [R(c, Ω); det R_c] = 0, where R is the
    Galerkin residual of x(τ) = Σ a_k cos kτ + b_k sin kτ, τ = Ωt, from the first
    harmonic through (x, x') = (x0, v0) at t = 0."""
    tau = jnp.linspace(0, 2 * jnp.pi, samples, endpoint=False)
    k = jnp.asarray(harmonics, dtype=float)
    cos, sin = jnp.cos(jnp.outer(tau, k)), jnp.sin(jnp.outer(tau, k))

    def balance(c, omega):
        a, b = c[: k.size], c[k.size :]
        x = cos @ a + sin @ b
        v = omega * (-sin @ (k * a) + cos @ (k * b))
        acc = -(omega**2) * (cos @ (k**2 * a) + sin @ (k**2 * b))
        r = acc + 2 * ZETA * v + x + GAMMA * x**3 - FORCE * jnp.cos(tau)
        return jnp.concatenate([cos.T @ r, sin.T @ r]) * 2 / samples

    def defining(z):
        c, omega = z[:-1], z[-1]
        return jnp.append(balance(c, omega), jnp.linalg.det(jax.jacfwd(balance)(c, omega)))

    z = jnp.zeros(2 * k.size + 1).at[0].set(x0).at[k.size].set(v0 / omega_guess)
    z = z.at[-1].set(omega_guess)
    for _ in range(40):
        z = z - jnp.linalg.solve(jax.jacfwd(defining)(z), defining(z))
    return float(z[-1])


def test_forced_duffing_folds_match_harmonic_balance():
    """The hardening response bends right: from Ω = 0.8 up, the branch turns back at the
    upper fold (the jump down) and again at the lower one (the jump up)."""
    x0 = jnp.asarray([0.1, 0.0, 0.8])
    _, points = _branch_and_points(duffing_map, x0, 1, 2.0, ds=0.02, ds_max=0.05,
                                        max_points=800)  # fmt: skip
    folds = [p for p in points if p.kind == "fold"]
    assert len(folds) == 2
    for fold in folds:
        x, v, omega = (float(c) for c in fold.u)
        truth = harmonic_balance_fold(omega, x, v)
        np.testing.assert_allclose(float(fold.u[-1]), truth, rtol=1e-6)
        np.testing.assert_allclose(complex(fold.multipliers[0]), 1.0, atol=1e-6)

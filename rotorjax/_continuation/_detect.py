"""Special points of a continued branch of a map's fixed points, each located to a tolerance.

For the fixed points of a map x → P(x, λ), F(x, λ) = P(x, λ) − x and the multipliers are the
eigenvalues μ of M = P_x = F_x + I. The test functions, evaluated along the branch, change
sign at:

- `fold`: the λ component of the tangent (the branch turns back; a multiplier is +1);
- `period_doubling`: det(M + I) (a real multiplier passes −1);
- `neimark_sacker`: ∏_{i<j} (μ_i μ_j − 1), the bialternate product (a complex pair crosses the
  unit circle; a real pair with μ_i μ_j = 1 is rejected after location);
- `branch_point`: det(M − I) = det(F_x) without a fold (a multiplier passes +1).

Between two points whose test values differ in sign, the point is located on the branch by
the Illinois method along the secant between them, each trial corrected back onto F = 0
across the first point's tangent, until σ (the fraction of the secant) is within `xtol`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from .._program_cache import disk_cached_jit
from ._arclength import Branch, correct, newton, tangent_from

SPECIAL_POINTS = ("fold", "period_doubling", "neimark_sacker", "branch_point")


class SpecialPoint(eqx.Module):
    """A located special point.

    **Fields:**

    - `kind`: one of `SPECIAL_POINTS`, or the name of an extra test.
    - `u`: the point (x, λ), shape (n + 1,).
    - `multipliers`: the eigenvalues of M = P_x there, by decreasing modulus.
    - `frequency`: for a Neimark–Sacker point, arg μ / 2π of the critical pair, in
      cycles per iteration of the map; else NaN.
    - `after`: the index of the branch point before it.
    """

    kind: str = eqx.field(static=True)
    u: Float[Array, " n_plus_1"]
    multipliers: Complex[Array, " n"]
    frequency: Float[Array, ""]
    after: int = eqx.field(static=True)


def by_modulus(mu):
    """`mu` by decreasing modulus."""
    return mu[jnp.argsort(-jnp.abs(mu))]


def bialternate_product(mu):
    """∏_{i<j} (μ_i μ_j − 1), real: zero where a pair of multipliers has μ_i μ_j = 1."""
    i, j = np.triu_indices(mu.shape[0], 1)
    return jnp.real(jnp.prod(mu[i] * mu[j] - 1)) if i.size else jnp.asarray(1.0)


def point_tests(jac, t, aux, extra_tests=()):
    """The test functions (`SPECIAL_POINTS`, then `extra_tests` of `aux`) at a point with
    F_u = `jac` and tangent t, and the multipliers there (eigenvalues of M = F_x + I)."""
    n = jac.shape[0]
    m = jac[:, :n] + jnp.eye(n)
    mu = jnp.linalg.eigvals(m)
    eye = jnp.eye(n)
    tests = [t[-1], jnp.linalg.det(m + eye), bialternate_product(mu), jnp.linalg.det(m - eye)]
    tests += [test(aux) for _, test in extra_tests]
    return jnp.stack(tests), by_modulus(mu)


@disk_cached_jit
def branch_tests(branch: Branch, extra_tests=()):
    """`point_tests` at every row of `branch`: shapes (max_points, k) and (max_points, n)."""
    return jax.vmap(lambda jac, t, aux: point_tests(jac, t, aux, extra_tests))(
        branch.jac, branch.tangent, branch.aux
    )


@disk_cached_jit(loop_kernels=False)
def _locate(residual, u_a, u_b, t_a, f_a, f_b, which, args, extra_tests, rtol, atol, max_newton,
            xtol, max_iter):  # fmt: skip
    """The zero of test function `which` between branch points u_a and u_b (values f_a, f_b
    of opposite sign), by the Illinois method in σ along the secant u_a + σ (u_b − u_a),
    each trial corrected back onto the branch across t_a."""

    def on_branch(sigma):
        u, _, jac, aux, _ = correct(residual, u_a + sigma * (u_b - u_a), t_a, rtol, atol,
                                 max_newton, args)  # fmt: skip
        tests, mu = point_tests(jac, tangent_from(jac, t_a), aux, extra_tests)
        return u, tests[which], mu

    def cond(carry):
        lo, f_lo, hi, *_, k, _, _ = carry
        return (k < max_iter) & (hi - lo > xtol) & (f_lo != 0)

    def body(carry):
        lo, f_lo, hi, f_hi, side, k, _, _ = carry
        trial = jnp.clip((lo * f_hi - hi * f_lo) / (f_hi - f_lo), lo, hi)
        u, f, mu = on_branch(trial)
        low_side = jnp.sign(f) == jnp.sign(f_lo)
        # Illinois: halve the value at the end kept twice running.
        f_hi = jnp.where(low_side & (side < 0), f_hi / 2, f_hi)
        f_lo = jnp.where(~low_side & (side > 0), f_lo / 2, f_lo)
        lo, f_lo = jnp.where(low_side, trial, lo), jnp.where(low_side, f, f_lo)
        hi, f_hi = jnp.where(low_side, hi, trial), jnp.where(low_side, f_hi, f)
        side = jnp.where(low_side, -1, 1)
        return lo, f_lo, hi, f_hi, side, k + 1, u, mu

    n = u_a.shape[0] - 1
    zero = jnp.asarray(0.0)
    init = (zero, f_a, jnp.asarray(1.0), f_b, jnp.asarray(0), jnp.asarray(0), u_a,
            jnp.zeros(n, complex))  # fmt: skip
    *_, u, mu = jax.lax.while_loop(cond, body, init)
    return u, mu


def solve_defining_system(residual, u0, test, args, rtol, atol, max_newton):
    """Newton (`newton`) on G(u) = [F(u); test(aux(u))] = 0 from u0, for a test of the
    residual's auxiliary output: (u, converged, multipliers there)."""
    n = u0.shape[0] - 1

    def defining(v, args):
        value, aux = residual.with_aux(v, args)
        return jnp.append(value, test(aux)), aux

    u, converged, jac, *_ = newton(defining, u0, args, rtol, atol, max_newton)
    return u, converged, by_modulus(jnp.linalg.eigvals(jac[:n, :n] + jnp.eye(n)))


def locate_special_points(
    residual, branch: Branch, *, args=None, extra_tests=(), rtol=1e-12, atol=1e-14,
    max_newton=12, xtol=1e-12, max_iter=100, unit_circle_tol=1e-3, bracket_only=(),
    shadowed=(("branch_point", "fold"),),
) -> list[SpecialPoint]:  # fmt: skip
    """Every special point of `branch` (of `continue_branch` on `residual`), located.

    **Arguments:**

    - `residual`, `args`: as for `continue_branch`.
    - `branch`: the continued branch.
    - `extra_tests`: further (name, test) pairs, `test(aux)` a scalar of the residual's
      auxiliary output that changes sign at the point (module-level functions, so that
      they hash alike).
    - `rtol`, `atol`, `max_newton`: the corrector's Newton settings during location.
    - `xtol`, `max_iter`: the location's tolerance in σ (the fraction of the step between
      two branch points) and its most iterations.
    - `shadowed`: (kind, other) pairs: a sign change of kind's test is not a point where
      other's test changes sign too (a fold is not a branch point).
    - `bracket_only`: kinds not to locate: their points are the branch point before the
      sign change (for the caller to locate by other means).
    - `unit_circle_tol`: how far from |μ| = 1 a located Neimark–Sacker pair may be before
      the point is rejected as a neutral saddle.

    **Returns:** the special points in branch order.
    """
    extra_tests, by_kind = tuple(extra_tests), {}
    for kind, other in shadowed:
        by_kind.setdefault(kind, []).append(other)
    shadowed = by_kind
    kinds = SPECIAL_POINTS + tuple(name for name, _ in extra_tests)
    n = int(branch.n_points)
    tests, branch_tests_mu = branch_tests(branch, extra_tests)
    tests, nan = np.asarray(tests)[:n], jnp.asarray(jnp.nan)
    found = []
    for k in range(n - 1):
        change = dict(zip(kinds, np.sign(tests[k]) * np.sign(tests[k + 1]) < 0, strict=True))
        for which, kind in enumerate(kinds):
            if not change[kind] or any(change[other] for other in shadowed.get(kind, ())):
                continue
            if kind in bracket_only:
                found.append(SpecialPoint(kind, branch.u[k], branch_tests_mu[k], nan, k))
                continue
            u, mu = _locate(residual, branch.u[k], branch.u[k + 1], branch.tangent[k],
                            tests[k, which], tests[k + 1, which], jnp.asarray(which), args,
                            extra_tests, *map(jnp.asarray, (rtol, atol)), max_newton,
                            jnp.asarray(xtol), max_iter)  # fmt: skip
            frequency = jnp.asarray(jnp.nan)
            if kind == "neimark_sacker":
                complex_pairs = np.abs(np.imag(np.asarray(mu))) > 1e-12
                if not complex_pairs.any():
                    continue
                modulus = np.where(complex_pairs, np.abs(np.asarray(mu)), np.inf)
                critical = int(np.argmin(np.abs(modulus - 1)))
                if abs(modulus[critical] - 1) > unit_circle_tol:
                    continue
                frequency = jnp.abs(jnp.angle(mu[critical])) / (2 * jnp.pi)
            found.append(SpecialPoint(kind, u, mu, frequency, k))
    return found


@disk_cached_jit(loop_kernels=False)
def period_doubled_start(doubled, u_star, monodromy, h, args, rtol, atol, max_newton):
    """A point of the period-doubled branch near a period-doubling point u_star: from
    u_star + h v, v the eigenvector of the multiplier nearest −1 of `monodromy` (M = P_x),
    corrected onto `doubled` (the residual of the twice-iterated map) with the component
    along v held. **Returns:** (u, converged)."""
    mu, vectors = jnp.linalg.eig(monodromy)
    v = jnp.real(vectors[:, jnp.argmin(jnp.abs(mu + 1))])
    t = jnp.append(v / jnp.linalg.norm(v), 0.0)
    u, converged, *_ = correct(doubled, u_star + h * t, t, rtol, atol, max_newton, args)
    return u, converged & (jnp.max(jnp.abs(u[:-1] - u_star[:-1])) > jnp.abs(h) / 10)

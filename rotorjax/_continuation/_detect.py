"""Special points of a continued branch of a map's fixed points, each located by bisection.

For the fixed points of a map x → P(x, λ), F(x, λ) = P(x, λ) − x and the multipliers are the
eigenvalues μ of M = P_x = F_x + I. The test functions, evaluated along the branch, change
sign at:

- `fold`: the λ component of the tangent (the branch turns back; a multiplier is +1);
- `period_doubling`: det(M + I) (a real multiplier passes −1);
- `neimark_sacker`: ∏_{i<j} (μ_i μ_j − 1), the bialternate product (a complex pair crosses the
  unit circle; a real pair with μ_i μ_j = 1 is rejected after location);
- `branch_point`: det(M − I) = det(F_x) without a fold (a multiplier passes +1).

Between two points whose test values differ in sign, the point is located by bisection on
the branch: the secant between them, corrected back onto F = 0 across the first point's
tangent, until the bracket is below `tol` in the secant parameter.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Complex, Float

from ._arclength import Branch, correct, tangent_at

SPECIAL_POINTS = ("fold", "period_doubling", "neimark_sacker", "branch_point")


class SpecialPoint(eqx.Module):
    """A located special point.

    **Fields:**

    - `kind`: one of `SPECIAL_POINTS`.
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


def _multipliers(residual, u, args):
    jac = jax.jacfwd(residual)(u, args)
    n = jac.shape[0]
    return jac[:, :n] + jnp.eye(n)


def _tests(residual, u, t, args):
    """The four test functions at u with tangent t."""
    m = _multipliers(residual, u, args)
    n = m.shape[0]
    mu = jnp.linalg.eigvals(m)
    i, j = np.triu_indices(n, 1)
    bialternate = jnp.real(jnp.prod(mu[i] * mu[j] - 1)) if i.size else jnp.asarray(1.0)
    eye = jnp.eye(n)
    return jnp.stack([t[-1], jnp.linalg.det(m + eye), bialternate, jnp.linalg.det(m - eye)])


@eqx.filter_jit
def _branch_tests(residual, branch: Branch, args):
    return jax.vmap(lambda u, t: _tests(residual, u, t, args))(branch.u, branch.tangent)


@eqx.filter_jit
def _bisect(residual, u_a, u_b, t_a, which, args, rtol, atol, max_newton, n_bisect):
    """Bisection for the zero of test function `which` between u_a and u_b on the branch."""

    def on_branch(sigma):
        u, _ = correct(residual, u_a + sigma * (u_b - u_a), t_a, rtol, atol, max_newton, args)
        return u, _tests(residual, u, tangent_at(residual, u, t_a, args), args)[which]

    _, value_a = on_branch(0.0)

    def body(_, bracket):
        lo, hi = bracket
        mid = (lo + hi) / 2
        _, value = on_branch(mid)
        same = jnp.sign(value) == jnp.sign(value_a)
        return jnp.where(same, mid, lo), jnp.where(same, hi, mid)

    lo, hi = jax.lax.fori_loop(0, n_bisect, body, (jnp.asarray(0.0), jnp.asarray(1.0)))
    u, _ = on_branch((lo + hi) / 2)
    mu = jnp.linalg.eigvals(_multipliers(residual, u, args))
    return u, mu[jnp.argsort(-jnp.abs(mu))]


def locate_special_points(
    residual, branch: Branch, *, args=None, rtol=1e-12, atol=1e-14, max_newton=12,
    n_bisect=60, unit_circle_tol=1e-3,
) -> list[SpecialPoint]:  # fmt: skip
    """Every special point of `branch` (of `continue_branch` on `residual`), located.

    **Arguments:**

    - `residual`, `args`: as for `continue_branch`.
    - `branch`: the continued branch.
    - `rtol`, `atol`, `max_newton`: the corrector's Newton settings during location.
    - `n_bisect`: bisection steps (60 halve the bracket to 1e-18 of a step).
    - `unit_circle_tol`: how far from |μ| = 1 a located Neimark–Sacker pair may be before
      the point is rejected as a neutral saddle.

    **Returns:** the special points in branch order.
    """
    n = int(branch.n_points)
    tests = np.asarray(_branch_tests(residual, branch, args))[:n]
    found = []
    for k in range(n - 1):
        change = np.sign(tests[k]) * np.sign(tests[k + 1]) < 0
        fold = bool(change[0])
        for which, kind in enumerate(SPECIAL_POINTS):
            if not change[which] or (kind == "branch_point" and fold):
                continue
            u, mu = _bisect(residual, branch.u[k], branch.u[k + 1], branch.tangent[k], which,
                            args, rtol, atol, max_newton, n_bisect)  # fmt: skip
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

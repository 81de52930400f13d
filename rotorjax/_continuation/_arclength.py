"""Pseudo-arclength continuation: tangent predictor, Newton corrector, adaptive steps.

The unknowns are u = (x, λ) ∈ Rⁿ⁺¹ and the branch is F(u) = 0, F: Rⁿ⁺¹ → Rⁿ. The tangent t is
the unit null vector of F_u = [F_x, F_λ], oriented along the previous one. Each step predicts
u + Δs t and corrects by Newton on [F(u); t·(u − u_pred)] = 0. A converged correction is
accepted and Δs grows (at most `ds_max`); a failed one halves Δs (at least `ds_min`, else the
branch ends). The whole branch is one `lax.while_loop`: one compile.

A residual may carry auxiliary output (the rotor's orbit features): if it has a method
`with_aux(u, args) -> (F, aux)`, every evaluation returns `aux` from the same forward-mode
pass that gives F_u, and the branch keeps it per point.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
from jaxtyping import Array, Bool, Float, Int, PyTree

from .._arrays import as_float
from .._program_cache import disk_cached_jit


class Branch(eqx.Module):
    """A continued branch: `n_points` valid rows of the (max_points, …) arrays.

    **Fields:**

    - `u`: the points (x, λ), shape (max_points, n + 1).
    - `tangent`: the unit tangents there, same shape.
    - `jac`: F_u there (from the corrector's last iterate), shape (max_points, n, n + 1).
    - `aux`: the residual's auxiliary output there (None if it has none).
    - `ds`: the step length that reached each point.
    - `n_points`: how many rows are filled.
    - `reached_stop`: whether λ left the range (else the points or Δs ran out); the last
      point is then just outside it.
    - `start_residual`: max |F| at the start's last Newton iterate.
    """

    u: Float[Array, "max_points n_plus_1"]
    tangent: Float[Array, "max_points n_plus_1"]
    jac: Float[Array, "max_points n n_plus_1"]
    aux: PyTree
    ds: Float[Array, " max_points"]
    n_points: Int[Array, ""]
    reached_stop: Bool[Array, ""]
    start_residual: Float[Array, ""]


def with_aux(residual):
    """`residual` as (u, args) → (F, aux): its `with_aux` method, or aux None."""
    method = getattr(residual, "with_aux", None)
    return method if method else (lambda u, args: (residual(u, args), None))


def newton(system, u0, args, rtol, atol, max_newton):
    """Newton from u0 on a square system(u, args) → (G(u), aux) = 0: G_u by `jax.jacfwd`
    (one forward pass gives G, G_u and aux), the update by lineax's LU. (optimistix's
    `Newton` materialises G_u from `jax.linearize`, about 6× dearer for a stroboscopic map
    of a few hundred RK4 steps.) Converged when the last update is below
    atol + rtol max|u|.

    **Returns:** (u, converged, G_u, G, aux), the last three at the last iterate before u
    (within the tolerance of it).
    """
    value0, aux0 = jax.eval_shape(system, u0, args)
    zeros = lambda s: jnp.zeros(s.shape, s.dtype)  # noqa: E731

    def cond(carry):
        _, k, converged, failed, *_ = carry
        return (k < max_newton) & ~converged & ~failed

    def body(carry):
        u, k, *_ = carry
        jac, (value, aux) = jax.jacfwd(lambda v: (lambda out: (out[0], out))(system(v, args)),
                                       has_aux=True)(u)  # fmt: skip
        update = lx.linear_solve(lx.MatrixLinearOperator(jac), value, lx.LU(), throw=False).value
        u_new = u - update
        converged = jnp.max(jnp.abs(update)) <= atol + rtol * jnp.max(jnp.abs(u_new))
        return u_new, k + 1, converged, ~jnp.all(jnp.isfinite(u_new)), jac, value, aux

    init = (u0, jnp.asarray(0), jnp.asarray(False), jnp.asarray(False),
            jnp.zeros((u0.shape[0], u0.shape[0]), u0.dtype), zeros(value0),
            jax.tree.map(zeros, aux0))  # fmt: skip
    u, _, converged, failed, jac, value, aux = jax.lax.while_loop(cond, body, init)
    return u, converged & ~failed, jac, value, aux


def tangent_from(jac, previous):
    """The unit null vector of `jac` = F_u, shape (n, n + 1), oriented so that
    t · previous > 0 (the bordered system [F_u; previous] t = e_{n+1})."""
    augmented = jnp.concatenate([jac, previous[None, :]], axis=0)
    rhs = jnp.zeros(jac.shape[1]).at[-1].set(1.0)
    t = lx.linear_solve(lx.MatrixLinearOperator(augmented), rhs, lx.LU(), throw=False).value
    return t / jnp.linalg.norm(t)


def correct(residual, u_pred, t, rtol, atol, max_newton, args=None):
    """Newton (`newton`) from `u_pred` on F(u) = 0 and t · (u − u_pred) = 0.

    **Returns:** (u, converged, F_u, aux, max |F|), the last three at the last iterate
    before u (within the tolerance of it).
    """
    fn = with_aux(residual)

    def bordered(u, args):
        value, aux = fn(u, args)
        return jnp.append(value, jnp.dot(t, u - u_pred)), aux

    u, converged, jac, value, aux = newton(bordered, u_pred, args, rtol, atol, max_newton)
    return u, converged, jac[:-1], aux, jnp.max(jnp.abs(value[:-1]))


def continue_branch(
    residual, u0, direction, lam_stop, *, args=None, ds=1e-2, ds_min=1e-6, ds_max=1e-1,
    max_points=500, rtol=1e-10, atol=1e-12, max_newton=8, max_newton_start=50, grow=1.5,
) -> Branch:  # fmt: skip
    """Follow the branch of `residual(u) = 0` from the point `u0`.

    **Arguments:**

    - `residual`: F(u, args) for u = (x, λ), shape (n + 1,) → (n,); a pure JAX function
      (a hashable one: new `args` values do not recompile, a new function does).
    - `u0`: the start, shape (n + 1,): corrected onto the branch at its λ first (at most
      `max_newton_start` Newton iterations).
    - `direction`: +1 or −1, the sense of λ to go in first.
    - `lam_stop`: the branch ends once λ passes it, or once it leaves the range between the
      start and `lam_stop` after a fold (folds are passed, not stopped at).
    - `args`: what `residual` takes besides u (a pytree).
    - `ds`, `ds_min`, `ds_max`: the first, smallest and largest arclength steps.
    - `max_points`: the most points kept.
    - `rtol`, `atol`, `max_newton`: the corrector's Newton tolerances and iterations.
    - `grow`: the factor Δs grows by after an accepted step.

    **Returns:** a `Branch`; `n_points` = 0 if the start did not converge (then
    `start_residual` says how far it was). Numbers become arrays before the jit boundary:
    new values never recompile.
    """
    numbers = (u0, direction, lam_stop, ds, ds_min, ds_max, rtol, atol, grow)
    return _continue(residual, args, *(as_float(x) for x in numbers),
                     max_points, max_newton, max_newton_start)  # fmt: skip


@disk_cached_jit
def _continue(residual, args, u0, direction, lam_stop, ds, ds_min, ds_max, rtol, atol, grow,
              max_points, max_newton, max_newton_start):  # fmt: skip
    # The first pass of the loop corrects the start at fixed λ (t = e_λ, from u0 itself),
    # so that the program holds the corrector once.
    first = jnp.zeros_like(u0).at[-1].set(jnp.sign(direction))
    value0, aux0 = jax.eval_shape(with_aux(residual), u0, args)
    jac0 = jax.ShapeDtypeStruct((*value0.shape, *u0.shape), u0.dtype)

    def rows(x):
        return jnp.zeros((max_points, *x.shape), x.dtype)

    table = (rows(u0), rows(u0), rows(jac0), jax.tree.map(rows, aux0), jnp.zeros(max_points))
    low, high = jnp.minimum(u0[-1], lam_stop), jnp.maximum(u0[-1], lam_stop)

    def cond(carry):
        _, n, _, done, failed, _ = carry
        return (n < max_points) & ~done & ~failed

    def body(carry):
        table, n, step, done, failed, _ = carry
        starting = n == 0
        u, t = table[0][n - 1], table[1][n - 1]
        u_pred, t = jnp.where(starting, u0, u + step * t), jnp.where(starting, first, t)
        iterations = jnp.where(starting, max_newton_start, max_newton)
        u_new, ok, jac, aux, norm = correct(residual, u_pred, t, rtol, atol, iterations, args)
        new_row = (u_new, tangent_from(jac, t), jac, aux, jnp.where(starting, 0.0, step))
        table = jax.tree.map(lambda col, x: jnp.where(ok, col.at[n].set(x), col), table, new_row)
        n = jnp.where(ok, n + 1, n)
        step = jnp.where(ok & ~starting, jnp.minimum(step * grow, ds_max),
                         jnp.where(starting, step, step / 2))  # fmt: skip
        done = ok & ~starting & ((u_new[-1] < low) | (u_new[-1] > high))
        failed = (step < ds_min) | (starting & ~ok)
        return table, n, step, done, failed, jnp.where(starting, norm, carry[-1])

    init = (table, jnp.asarray(0), ds, jnp.asarray(False), jnp.asarray(False),
            jnp.asarray(jnp.inf))  # fmt: skip
    (us, ts, jacs, auxs, dss), n, _, done, _, start_norm = jax.lax.while_loop(cond, body, init)
    return Branch(us, ts, jacs, auxs, dss, n, done, start_norm)

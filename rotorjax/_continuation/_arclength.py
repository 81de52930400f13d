"""Pseudo-arclength continuation: tangent predictor, Newton corrector, adaptive steps.

The unknowns are u = (x, λ) ∈ Rⁿ⁺¹ and the branch is F(u) = 0, F: Rⁿ⁺¹ → Rⁿ. The tangent t is
the unit null vector of F_u = [F_x, F_λ], oriented along the previous one. Each step predicts
u + Δs t and corrects by Newton (optimistix) on [F(u); t·(u − u_pred)] = 0. A converged
correction is accepted and Δs grows (at most `ds_max`); a failed one halves Δs (at least
`ds_min`, else the branch ends). The whole branch is one `lax.while_loop`: one compile.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int


class Branch(eqx.Module):
    """A continued branch: `n_points` valid rows of the (max_points, …) arrays.

    **Fields:**

    - `u`: the points (x, λ), shape (max_points, n + 1).
    - `tangent`: the unit tangents there, same shape.
    - `ds`: the step length that reached each point.
    - `n_points`: how many rows are filled.
    - `reached_stop`: whether λ left the range (else the points or Δs ran out, or the
      seed did not converge); the last point is then just outside it.
    """

    u: Float[Array, "max_points n_plus_1"]
    tangent: Float[Array, "max_points n_plus_1"]
    ds: Float[Array, " max_points"]
    n_points: Int[Array, ""]
    reached_stop: Bool[Array, ""]


def tangent_at(residual, u, previous, args=None):
    """The unit null vector of F_u at u, oriented so that t · previous > 0."""
    jac = jax.jacfwd(residual)(u, args)
    augmented = jnp.concatenate([jac, previous[None, :]], axis=0)
    rhs = jnp.zeros(u.shape[0]).at[-1].set(1.0)
    t = jnp.linalg.solve(augmented, rhs)
    return t / jnp.linalg.norm(t)


def correct(residual, u_pred, t, rtol, atol, max_newton, args=None):
    """Newton (optimistix) from `u_pred` on F(u) = 0 and t · (u − u_pred) = 0."""

    def extended(u, _):
        return jnp.concatenate([residual(u, args), jnp.dot(t, u - u_pred)[None]])

    sol = optx.root_find(extended, optx.Newton(rtol=rtol, atol=atol), u_pred,
                         max_steps=max_newton, throw=False)  # fmt: skip
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(sol.value))
    return sol.value, ok


def continue_branch(
    residual, u0, direction, lam_stop, *, args=None, ds=1e-2, ds_min=1e-6, ds_max=1e-1,
    max_points=500, rtol=1e-10, atol=1e-12, max_newton=8, grow=1.5,
) -> Branch:  # fmt: skip
    """Follow the branch of `residual(u) = 0` from the point `u0` (already on it).

    **Arguments:**

    - `residual`: F(u, args) for u = (x, λ), shape (n + 1,) → (n,); a pure JAX function
      (a hashable one: new `args` values do not recompile, a new function does).
    - `u0`: the start, shape (n + 1,): a seed, corrected onto the branch at its λ first.
    - `direction`: +1 or −1, the sense of λ to go in first.
    - `lam_stop`: the branch ends once λ passes it, or once it leaves the range between the
      start and `lam_stop` after a fold (folds are passed, not stopped at).
    - `args`: what `residual` takes besides u (a pytree).
    - `ds`, `ds_min`, `ds_max`: the first, smallest and largest arclength steps.
    - `max_points`: the most points kept.
    - `rtol`, `atol`, `max_newton`: the corrector's Newton tolerances and iterations.
    - `grow`: the factor Δs grows by after an accepted step.

    **Returns:** a `Branch`. Numbers become arrays before the jit boundary: new values
    never recompile.
    """
    numbers = (direction, lam_stop, ds, ds_min, ds_max, rtol, atol, grow)
    arrays = (jnp.asarray(x, dtype=float) for x in numbers)
    return _continue(residual, jnp.asarray(u0, dtype=float), args, *arrays, max_points,
                     max_newton)  # fmt: skip


@eqx.filter_jit
def _continue(residual, u0, args, direction, lam_stop, ds, ds_min, ds_max, rtol, atol, grow,
              max_points, max_newton):  # fmt: skip
    size = u0.shape[0]
    sense = jnp.sign(direction)
    first = jnp.zeros(size).at[-1].set(sense)
    # The start is corrected onto the branch at its own λ first (a seed need not be on it).
    u0, started = correct(residual, u0, first, rtol, atol, max_newton, args)
    t0 = tangent_at(residual, u0, first, args)
    us = jnp.zeros((max_points, size)).at[0].set(u0)
    ts = jnp.zeros((max_points, size)).at[0].set(t0)
    dss = jnp.zeros(max_points)
    low, high = jnp.minimum(u0[-1], lam_stop), jnp.maximum(u0[-1], lam_stop)

    def outside(lam):
        return (lam < low) | (lam > high)

    def cond(carry):
        *_, n, _, done, failed = carry
        return (n < max_points) & ~done & ~failed

    def body(carry):
        us, ts, dss, n, step, done, failed = carry
        u, t = us[n - 1], ts[n - 1]
        u_new, ok = correct(residual, u + step * t, t, rtol, atol, max_newton, args)
        t_new = tangent_at(residual, u_new, t, args)
        us = jnp.where(ok, us.at[n].set(u_new), us)
        ts = jnp.where(ok, ts.at[n].set(t_new), ts)
        dss = jnp.where(ok, dss.at[n].set(step), dss)
        n = jnp.where(ok, n + 1, n)
        step = jnp.where(ok, jnp.minimum(step * grow, ds_max), step / 2)
        done = ok & outside(u_new[-1])
        failed = step < ds_min
        return us, ts, dss, n, step, done, failed

    init = (us, ts, dss, jnp.asarray(1), ds, jnp.asarray(False), ~started)
    us, ts, dss, n, _, done, _ = jax.lax.while_loop(cond, body, init)
    return Branch(us, ts, dss, n, done)

"""One step of an explicit Runge–Kutta method with its stages written out, for the event
path's step loop."""

import equinox.internal as eqxi
import jax
import jax.numpy as jnp


def erk_step(tableau, field, t0, t1, y0, solver_state, made_jump):
    """`diffrax`'s step of the explicit FSAL, SSAL method of `tableau` (a
    `diffrax.ButcherTableau`: Dopri8's, Tsit5's) for dy/dt = field(t, y), its stages unrolled.

    **Arguments:** `field(t, y)` → dy/dt, shape (8,); the step's ends `t0`, `t1` (s); `y0`,
    shape (8,); `solver_state` = (first step?, dy/dt at t0), as the solver's `init` makes
    it; `made_jump`: y0 is not where the last step ended, so dy/dt is evaluated afresh there
    (as after a located contact change).

    **Returns:** (y1, y_error, dense, solver_state): as diffrax's, with
    `dense = dict(y0=y0, y1=y1, k=…)` for the solver's `interpolation_cls`.

    diffrax's tableau, so diffrax's step to rounding (`tests/test_erk.py`). diffrax runs the
    stages in a loop of their own, with the stages in a buffer; written out, XLA fuses each
    stage's state into its field evaluation (for Tsit5 72 kernels a step instead of 128:
    BENCHMARKS.md, session 18), and zero coefficients drop out. Under `vmap` the first stage
    is evaluated on every lane where one lane needs it, as in diffrax.
    """
    if not (tableau.fsal and tableau.ssal and tableau.a_diagonal is None):
        raise ValueError("erk_step takes an explicit FSAL, SSAL tableau (Dopri8's, Tsit5's)")
    first_step, f0 = solver_state
    dt = t1 - t0
    f0 = jax.lax.cond(eqxi.unvmap_any(first_step | made_jump), lambda: field(t0, y0), lambda: f0)
    ks = [f0 * dt]
    for c, row in zip(tableau.c, tableau.a_lower, strict=True):
        y_stage = y0 + sum(float(a) * k for a, k in zip(row, ks, strict=True) if a != 0)
        f_stage = field(t0 + float(c) * dt, y_stage)
        ks.append(f_stage * dt)
    # The last stage is evaluated at the solution (SSAL), so f_stage is dy/dt at t1 (FSAL).
    y_error = sum(float(b) * k for b, k in zip(tableau.b_error, ks, strict=True) if b != 0)
    dense = dict(y0=y0, y1=y_stage, k=jnp.stack(ks))
    return y_stage, y_error, dense, (jnp.zeros_like(first_step), f_stage)

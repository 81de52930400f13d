"""`PaperRK4`: fixed RK4 steps of the exact law with the paper's step correction."""

import jax
import jax.numpy as jnp

from .._contact import ExactContact
from .._vector_field import contact_law, field_components, penetration
from ._rk4 import AbstractFixedStep, rk4_stepper, rk4_timed


def paper_step(field, t, y, y_full, dt, delta0, gamma, max_iter):
    """One RK4 step with the contact-time correction of Eq. (28)–(29).

    When p changes sign over the step and |p_{k+1}| > γ, the step is shortened to
    Δt1 = (δ0 − δ_k)/(δ_{k+1} − δ_k) Δt, repeated on the bracket until |p| ≤ γ, and the
    rest of the step follows. The paper states it for onset; it is applied to loss too.
    Returns (y_new, the corrected crossing time, inf where none).
    """
    p0 = penetration(y, delta0)
    p_full = penetration(y_full, delta0)
    crossed = ((p0 <= 0) & (p_full > 0)) | ((p0 > 0) & (p_full <= 0))
    needs = crossed & (jnp.abs(p_full) > gamma)

    def cond(c):
        *_, p_try, it = c
        return needs & (jnp.abs(p_try) > gamma) & (it < max_iter)

    def body(c):
        lo, p_lo, hi, p_hi, _, _, it = c
        dt1 = lo + (hi - lo) * (-p_lo) / (p_hi - p_lo)
        y_try = rk4_timed(field, t, y, dt1)
        p_try = penetration(y_try, delta0)
        same_as_lo = jnp.sign(p_try) == jnp.sign(p_lo)
        lo, p_lo = jnp.where(same_as_lo, dt1, lo), jnp.where(same_as_lo, p_try, p_lo)
        hi, p_hi = jnp.where(same_as_lo, hi, dt1), jnp.where(same_as_lo, p_hi, p_try)
        return lo, p_lo, hi, p_hi, (dt1, y_try), p_try, it + 1

    init = (0.0 * dt, p0, dt, p_full, (dt, y_full), p_full, 0)
    *_, (dt1, y1), _, _ = jax.lax.while_loop(cond, body, init)
    y_corrected = rk4_timed(field, t + dt1, y1, dt - dt1)
    y_new = tuple(jnp.where(needs, a, b) for a, b in zip(y_corrected, y_full, strict=True))
    return y_new, jnp.where(needs, t + dt1, jnp.inf)


class PaperRK4(AbstractFixedStep):
    """The exact law by fixed RK4 steps with the paper's correction, Eq. (28)–(29):
    tolerance `paper_tolerance` (m), at most `paper_max_iter` corrections a step."""

    contact: ExactContact = ExactContact()

    def stepper(self, coeffs, omega, steps_per_rev, cfg, *, stage_loop=False):
        law = contact_law(coeffs, self.contact)
        rk4_step, dt = rk4_stepper(coeffs, omega, law, steps_per_rev, stage_loop=stage_loop)

        def field(t, y):
            forcing = (jnp.cos(omega * t), jnp.sin(omega * t))
            return field_components(y, coeffs, omega, law, forcing)

        def step(n, y):
            t = n * dt
            return paper_step(
                field, t, y, rk4_step(n, y), dt, coeffs.delta0, cfg.paper_tolerance,
                cfg.paper_max_iter,
            )  # fmt: skip

        return step, dt

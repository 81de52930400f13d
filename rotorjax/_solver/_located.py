"""`LocatedExact`: fixed RK4 steps of the exact law, each contact change located."""

import equinox.internal as eqxi
import jax
import jax.numpy as jnp

from .._contact import ExactContact, relative_distance
from .._vector_field import contact_law, field_components, penetration
from ._rk4 import AbstractFixedStep, phase_table, rk4_phased, rotate, tabulated_phase


def penetration_rate(y):
    """dp/dt (m/s) from the state alone: (dz dż + dy dẏ)/δ, with δ kept off 0 (and its
    derivative 0, not NaN, at δ = 0: at rest)."""
    dz, dy = y[0] - y[2], y[1] - y[3]
    delta = relative_distance(dz, dy)
    return (dz * (y[4] - y[6]) + dy * (y[5] - y[7])) / jnp.where(delta > 0, delta, 1.0)


def hermite_crossing(p0, v0, p1, v1, h, n_iter=6):
    """θ ∈ [0, 1] where the cubic Hermite interpolant of p(t) over a step of length h
    (values p0, p1 and slopes v0, v1 at its ends, p0 and p1 of opposite sign) vanishes.

    Safeguarded Newton from the secant guess, bisecting whenever Newton leaves the bracket.
    """
    a = 2 * p0 + h * v0 - 2 * p1 + h * v1
    b = -3 * p0 - 2 * h * v0 + 3 * p1 - h * v1
    c = h * v0
    gap = p0 - p1
    theta = jnp.clip(p0 / jnp.where(gap != 0, gap, 1.0), 0.0, 1.0)
    lo, hi = jnp.zeros_like(theta), jnp.ones_like(theta)
    for _ in range(n_iter):
        value = ((a * theta + b) * theta + c) * theta + p0
        slope = (3 * a * theta + 2 * b) * theta + c
        same_as_start = (value > 0) == (p0 > 0)
        lo, hi = jnp.where(same_as_start, theta, lo), jnp.where(same_as_start, hi, theta)
        newton = theta - value / jnp.where(slope != 0, slope, 1.0)
        # Non-strict: a converged iterate equals an end of its bracket and must be kept.
        inside = (slope != 0) & (newton >= lo) & (newton <= hi)
        theta = jnp.where(inside, newton, (lo + hi) / 2)
    return theta


def located_stepper(coeffs, omega, contact, steps_per_rev):
    """(step, dt): fixed-step RK4 with each contact onset or loss located and stepped to.

    step(n, y) returns (y_new, t_cross − n dt, crossed). A step whose ends lie on opposite
    sides of p = 0 is redone as two RK4 substeps split at the crossing, located on the cubic
    Hermite interpolant of p over the step, so that each substep integrates a smooth field
    and the scheme stays 4th order. The reported t_cross is then refined by one Newton step
    on p along the first substep (free: p and dp/dt need no field evaluation). Two crossings
    inside one step (a graze) are not seen.

    Under `vmap` the split (7 more field evaluations) runs only in the steps where some
    lane crosses (`eqxi.unvmap_any`); the lanes that do not cross keep the plain step, so each
    lane's result is the same as on its own.
    """
    law = contact_law(coeffs, contact)
    table = phase_table(steps_per_rev)
    dt = 2 * jnp.pi / omega / steps_per_rev
    delta0 = coeffs.delta0

    def field(y, forcing):
        return field_components(y, coeffs, omega, law, forcing)

    def step(n, y):
        start, half, end = (tabulated_phase(table, 2 * n + i) for i in range(3))
        k1 = field(y, start)
        y_full = rk4_phased(field, y, dt, start, half, end, k1)
        p0, p1 = penetration(y, delta0), penetration(y_full, delta0)
        crossed = (p0 > 0) != (p1 > 0)

        def split(_):
            theta = hermite_crossing(p0, penetration_rate(y), p1, penetration_rate(y_full), dt)
            s = theta * dt
            at_s = rotate(start, omega * s)
            y_cross = rk4_phased(field, y, s, start, rotate(start, omega * s / 2), at_s, k1)
            rest = dt - s
            y_split = rk4_phased(field, y_cross, rest, at_s,
                                 rotate(start, omega * (s + rest / 2)), end)  # fmt: skip
            y_new = tuple(jnp.where(crossed, a, b) for a, b in zip(y_split, y_full, strict=True))
            rate = penetration_rate(y_cross)
            newton = -penetration(y_cross, delta0) / jnp.where(rate != 0, rate, 1.0)
            return y_new, jnp.clip(s + newton, 0.0, dt)

        def plain(_):
            return y_full, jnp.zeros_like(p0)

        y_new, s_cross = jax.lax.cond(eqxi.unvmap_any(crossed), split, plain, None)
        return y_new, s_cross, crossed

    return step, dt


class LocatedExact(AbstractFixedStep):
    """The exact law by `steps_per_rev` fixed RK4 steps per revolution; a step that
    changes contact is split at the crossing (`located_stepper`): 4th order."""

    contact: ExactContact = ExactContact()

    def stepper(self, coeffs, omega, steps_per_rev, cfg, *, stage_loop=False):
        # The stages stay written out: the split and the full step share their k1.
        step, dt = located_stepper(coeffs, omega, contact_law(coeffs, self.contact), steps_per_rev)

        def located(n, y):
            y_new, s_cross, crossed = step(n, y)
            return y_new, jnp.where(crossed, n * dt + s_cross, jnp.inf)

        return located, dt

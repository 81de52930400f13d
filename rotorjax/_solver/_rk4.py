"""The RK4 kernel, the fixed-step loop every fixed-step scheme shares, and `FixedRK4`.

The fixed-step loops carry the state as a tuple of its 8 components: under `vmap` each is
then a contiguous batch array, which lets XLA vectorize the step (up to 3.8× faster than a
(batch, 8) array on CPU). The forcing phase of step n is exactly 2πn/steps_per_rev, so it is
read from a table and no trigonometry runs in the loop.
"""

import abc

import jax
import jax.numpy as jnp

from .._contact import AbstractContact
from .._vector_field import Coefficients, contact_law, field_components, penetration
from ._base import AbstractScheme, Record, Stats, Transient
from ._config import SolverConfig


def unstack_state(y):
    """The state (8, ...) as a tuple of its 8 components."""
    return tuple(y[i] for i in range(8))


def stack_state(components):
    """The inverse of `unstack_state`."""
    return jnp.stack(components)


def _axpy(y, a, k):
    return tuple(yi + a * ki for yi, ki in zip(y, k, strict=True))


def rk4_phased(field, y, h, start, half, end, k1=None):
    """One RK4 step of field(y, phase) of length h; `start`, `half` and `end` are what
    `field` takes at the step's start, middle and end (the forcing (cos, sin), or a time).
    `k1`, if given, is field(y, start), already known."""
    k1 = field(y, start) if k1 is None else k1
    k2 = field(_axpy(y, h / 2, k1), half)
    k3 = field(_axpy(y, h / 2, k2), half)
    k4 = field(_axpy(y, h, k3), end)
    slopes = zip(y, k1, k2, k3, k4, strict=True)
    return tuple(yi + h / 6 * (a + 2 * b + 2 * c + d) for yi, a, b, c, d in slopes)


def rk4_stage_loop(field, y, h, start, half, end):
    """`rk4_phased` (no `k1`) with its four stages a loop of one field evaluation: XLA then
    compiles the field once a step, not four times, and a tangent or Jacobian through the
    step likewise. The same step to rounding (what shares a kernel decides the FMAs). The
    revolution maps use it: the README main job's XLA compile 4.9 → 3.2–3.7 s, one
    shooting call's 6.1–7.5 → 3.6–4.9 s (BENCHMARKS.md, session 28); the solves keep the
    stages written out, which run faster."""
    phases = jax.tree_util.tree_map(lambda *p: jnp.stack(p), start, half, half, end)
    shifts = h * jnp.array([0.0, 0.5, 0.5, 1.0])
    weights = jnp.array([1.0, 2.0, 2.0, 1.0])

    def stage(i, carry):
        k_before, total = carry
        k = field(_axpy(y, shifts[i], k_before), jax.tree_util.tree_map(lambda p: p[i], phases))
        return k, _axpy(total, weights[i], k)

    zeros = tuple(jnp.zeros_like(yi) for yi in y)
    _, total = jax.lax.fori_loop(0, 4, stage, (zeros, zeros))
    return tuple(yi + h / 6 * ki for yi, ki in zip(y, total, strict=True))


def rk4_timed(field, t, y, dt):
    """One RK4 step of field(t, y) from t."""
    return rk4_phased(lambda y, tt: field(tt, y), y, dt, t, t + dt / 2, t + dt)


def phase_table(steps_per_rev):
    """(cos, sin) of the forcing phase at every half step of a revolution: ωt = πk/steps."""
    angles = jnp.pi * jnp.arange(2 * steps_per_rev) / steps_per_rev
    return jnp.cos(angles), jnp.sin(angles)


def tabulated_phase(table, k):
    """(cos, sin) of half step k, from `phase_table`."""
    cos_table, sin_table = table
    k = k % cos_table.shape[0]
    return cos_table[k], sin_table[k]


def small_angle_cos_sin(x):
    """(cos x, sin x) by their Taylor series to x¹⁸, exact in float64 for |x| ≤ π/4."""
    x2 = x * x
    cos, sin = 1.0, 1.0
    for k in range(9, 0, -1):  # Horner, innermost term first; multiplies, no divisions
        cos = 1.0 - x2 * (1.0 / ((2 * k - 1) * (2 * k))) * cos
        sin = 1.0 - x2 * (1.0 / ((2 * k) * (2 * k + 1))) * sin
    return cos, x * sin


def rotate(phase, angle):
    """(cos(a + x), sin(a + x)) from phase = (cos a, sin a) and a small angle x."""
    cos_x, sin_x = small_angle_cos_sin(angle)
    return phase[0] * cos_x - phase[1] * sin_x, phase[1] * cos_x + phase[0] * sin_x


def rk4_stepper(coeffs, omega, contact, steps_per_rev, *, stage_loop=False):
    """(step, dt): step(n, y) is fixed-step RK4 step n, from t = n dt, dt = T/steps_per_rev.

    `y` is the state as a tuple of 8 components (`unstack_state`); `contact` an
    `AbstractContact` or a `ContactLaw` already built. `stage_loop`: the stages as a loop
    (`rk4_stage_loop`), else written out (`rk4_phased`).
    """
    rk4 = rk4_stage_loop if stage_loop else rk4_phased
    table = phase_table(steps_per_rev)
    dt = 2 * jnp.pi / omega / steps_per_rev
    law = contact_law(coeffs, contact)  # its constants are computed here, once

    def field(y, forcing):
        return field_components(y, coeffs, omega, law, forcing)

    def step(n, y):
        start, half, end = (tabulated_phase(table, 2 * n + i) for i in range(3))
        return rk4(field, y, dt, start, half, end)

    return step, dt


class AbstractFixedStep(AbstractScheme):
    """A scheme of `steps_per_rev` fixed steps per revolution.

    Subclasses give `stepper`; the loop over revolutions and samples, and the contact
    statistics, are shared. `revolution_map` gives the stroboscopic map of the same steps
    (for Lyapunov exponents and shooting), their RK4 stages as a loop where the scheme
    allows (`rk4_stage_loop`).
    """

    @abc.abstractmethod
    def stepper(
        self, coeffs: Coefficients, omega, steps_per_rev: int, cfg: SolverConfig, *,
        stage_loop: bool = False,
    ):  # fmt: skip
        """(step, dt): step(n, y) -> (y_new, t_located) for step n of length dt from
        t = n dt, on the state as a tuple of 8 components. `t_located` is the time of the
        contact change the step located (s; inf where none), or None if it locates none.
        `stage_loop`: RK4's stages as a loop (`rk4_stage_loop`) where the scheme allows."""

    def revolution_map(self, coeffs, omega, steps_per_rev, cfg, n_rev=1):
        """y(0) → y(n_rev T) by these steps from phase 0, on the (8,) state: the same steps
        as a solve's to rounding, their stages as a loop (`rk4_stage_loop`)."""
        step, _ = self.stepper(coeffs, omega, steps_per_rev, cfg, stage_loop=True)

        def strobe_map(y):
            body = lambda n, y: step(n, y)[0]  # noqa: E731
            return stack_state(jax.lax.fori_loop(0, n_rev * steps_per_rev, body, unstack_state(y)))

        return strobe_map

    def _one_step(self, coeffs, omega, cfg):
        step, dt = self.stepper(coeffs, omega, cfg.steps, cfg)

        # The carry is (y, n, stats, p): p = penetration(y), kept so each step computes it once.
        def one_step(carry, record):
            y, n, stats, p_prev = carry
            t = n * dt
            y_new, t_located = step(n, y)
            p_new = penetration(y_new, coeffs.delta0)
            r2_new = y_new[0] * y_new[0] + y_new[1] * y_new[1] if record is not False else None
            stats = stats.after_step(p_prev, p_new, t, t + dt, record, t_located, r2_new=r2_new)
            return y_new, n + 1, stats, p_new

        return one_step, dt

    def _loops(self, coeffs, omega, cfg):
        steps_per_rev = cfg.steps
        n_sub = steps_per_rev // cfg.samples_per_rev
        one_step, dt = self._one_step(coeffs, omega, cfg)

        # jax.checkpoint keeps reverse-mode memory at O(revolutions + samples), not O(steps).
        @jax.checkpoint
        def revolution(carry, _):
            steps = jax.lax.fori_loop(0, steps_per_rev, lambda _, c: one_step(c, False), carry)
            return steps, stack_state(carry[0])

        @jax.checkpoint
        def sample(carry, _):
            steps = jax.lax.fori_loop(0, n_sub, lambda _, c: one_step(c, True), carry)
            return steps, (carry[1] * dt, stack_state(carry[0]))

        return revolution, sample

    def run(self, coeffs, omega, y0, cfg):
        """(transient, record), in one loop over every revolution where the window keeps
        one sample a revolution (`strobe_config`): the same steps, samples and statistics
        to the bit, and one loop to compile instead of two (the README main job's compile
        5.9 → 4.6 s, BENCHMARKS.md). Elsewhere one loop, then the other."""
        if cfg.samples_per_rev != 1:
            return super().run(coeffs, omega, y0, cfg)
        one_step, dt = self._one_step(coeffs, omega, cfg)
        n_transient = cfg.n_transient

        @jax.checkpoint
        def revolution(carry, k):
            steps, start_stats = carry
            record = k >= n_transient
            # Kept at revolution n_transient's start: the statistics the transient ends
            # with. The window's own fields (max_p, the times, max_r2, changes) are not
            # updated before it, so it starts them as `Stats.reset_window` would.
            start_stats = jax.tree_util.tree_map(
                lambda now, kept: jnp.where(k == n_transient, now, kept), steps[2], start_stats
            )
            steps = jax.lax.fori_loop(0, cfg.steps, lambda _, c: one_step(c, record), steps)
            return (steps, start_stats), (carry[0][1] * dt, stack_state(carry[0][0]))

        p0 = penetration(y0, coeffs.delta0)
        stats0 = Stats.start(p0)
        carry = ((unstack_state(y0), jnp.asarray(0), stats0, p0), stats0)
        n_rev = n_transient + cfg.n_record
        ((y_final, _, stats, _), start_stats), (ts, ys) = jax.lax.scan(
            revolution, carry, jnp.arange(n_rev)
        )
        period = 2 * jnp.pi / omega
        fraction = stats.contact_time / (cfg.n_record * period)
        start = Transient(ys[n_transient], start_stats, ys[:n_transient])
        window = Record(ts[n_transient:], ys[n_transient:], stack_state(y_final), stats, fraction)
        return start, window

    def transient(self, coeffs, omega, y0, cfg):
        revolution, _ = self._loops(coeffs, omega, cfg)
        p0 = penetration(y0, coeffs.delta0)
        carry = (unstack_state(y0), jnp.asarray(0), Stats.start(p0), p0)
        (y, _, stats, _), strobes = jax.lax.scan(revolution, carry, None, length=cfg.n_transient)
        return Transient(stack_state(y), stats, strobes)

    def record(self, coeffs, omega, y, stats, cfg):
        _, sample = self._loops(coeffs, omega, cfg)
        period = 2 * jnp.pi / omega
        n0 = jnp.asarray(cfg.n_transient * cfg.steps)
        carry = (unstack_state(y), n0, stats.reset_window(), penetration(y, coeffs.delta0))
        length = cfg.n_record * cfg.samples_per_rev
        (y_final, _, stats, _), (ts, ys) = jax.lax.scan(sample, carry, None, length=length)
        fraction = stats.contact_time / (cfg.n_record * period)
        return Record(ts, ys, stack_state(y_final), stats, fraction)


class FixedRK4(AbstractFixedStep):
    """Classical RK4 at `steps_per_rev` fixed steps per revolution, of the smoothed law
    (or of any `contact`: with the exact law it does not locate the contact changes)."""

    contact: AbstractContact

    def stepper(self, coeffs, omega, steps_per_rev, cfg, *, stage_loop=False):
        law = contact_law(coeffs, self.contact)
        step, dt = rk4_stepper(coeffs, omega, law, steps_per_rev, stage_loop=stage_loop)
        return (lambda n, y: (step(n, y), None)), dt

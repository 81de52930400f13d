"""Time integration of Eq. (26): fixed-step, adaptive and event-located solves.

One trajectory starts at t = 0 from `y0`, runs `n_transient` revolutions of T = 2π/ω, then
records `n_record` revolutions at `samples_per_rev` samples per revolution.
"""

from typing import Literal

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._contact import DEFAULT_EPSILON, ExactContact, SmoothContact
from ._params import RotorParams
from ._vector_field import (
    Coefficients,
    coefficient_field,
    contact_law,
    field_components,
    penetration,
)

ContactMode = Literal["smooth", "exact", "paper", "smooth_then_exact"]
CONTACT_MODES = ("smooth", "exact", "paper", "smooth_then_exact")

#: Solver status codes in `Solution.status`; `STATUS_NAMES[code]` names each.
SUCCESS, MAX_STEPS, NONFINITE, TOO_MANY_EVENTS = 0, 1, 2, 3
STATUS_NAMES = ("success", "max_steps_reached", "nonfinite_state", "too_many_contact_changes")


class Solution(eqx.Module):
    """A simulated trajectory. Leading batch dimensions appear when `simulate` is vmapped.

    Times are in s, states in m and m/s, ordered as `rotorjax.STATE_NAMES`.
    """

    omega: Float[Array, "*batch"]
    ts: Float[Array, "*batch n_samples"]
    ys: Float[Array, "*batch n_samples 8"]
    poincare: Float[Array, "*batch n_record 8"]  # y at t = kT over the recorded window
    transient_poincare: Float[Array, "*batch n_transient 8"]  # y at t = kT, k < n_transient
    y_final: Float[Array, "*batch 8"]  # y at the end of the recorded window
    contact_fraction: Float[Array, "*batch"]  # share of the recorded window in contact
    max_penetration: Float[Array, "*batch"]  # max p over the recorded window, m
    max_normal_force: Float[Array, "*batch"]  # max F_N over the recorded window, N
    n_contact_changes: Int[Array, "*batch"]  # onsets plus losses in the recorded window
    first_contact_time: Float[Array, "*batch"]  # first onset from t = 0, s (inf: none)
    status: Int[Array, "*batch"]  # see STATUS_NAMES

    @property
    def succeeded(self) -> Bool[Array, "*batch"]:
        return self.status == SUCCESS

    @property
    def status_name(self):
        """Status as a string, or a NumPy array of strings for a batch."""
        names = np.asarray(STATUS_NAMES)[np.asarray(self.status)]
        return str(names) if names.ndim == 0 else names


class _Stats(eqx.Module):
    """Contact diagnostics accumulated while stepping."""

    max_p: Array
    contact_time: Array
    changes: Array
    in_contact: Array
    first_contact: Array
    status: Array

    @classmethod
    def start(cls, p0):
        return cls(
            max_p=jnp.asarray(-jnp.inf),
            contact_time=jnp.asarray(0.0),
            changes=jnp.asarray(0),
            in_contact=p0 > 0,
            first_contact=jnp.where(p0 > 0, 0.0, jnp.inf),
            status=jnp.asarray(SUCCESS),
        )

    def reset_window(self):
        return eqx.tree_at(
            lambda s: (s.max_p, s.contact_time, s.changes),
            self,
            (jnp.asarray(-jnp.inf), jnp.asarray(0.0), jnp.asarray(0)),
        )


def _update_stats(stats, p_prev, p_new, t_prev, t_new, record, t_located=None):
    onset = (p_prev <= 0) & (p_new > 0)
    # Onset time by linear interpolation of p over the step, unless the step located it.
    t_cross = t_prev + (t_new - t_prev) * (-p_prev) / jnp.where(onset, p_new - p_prev, 1.0)
    if t_located is not None:
        t_cross = jnp.where(jnp.isfinite(t_located), t_located, t_cross)
    first = jnp.where(jnp.isinf(stats.first_contact) & onset, t_cross, stats.first_contact)
    new_in = p_new > 0
    changed = new_in != stats.in_contact
    finite = jnp.isfinite(p_new)
    return _Stats(
        max_p=jnp.maximum(stats.max_p, p_new) if record else stats.max_p,
        contact_time=stats.contact_time + jnp.where(new_in, t_new - t_prev, 0.0) * record,
        changes=stats.changes + changed.astype(int) * record,
        in_contact=new_in,
        first_contact=first,
        status=jnp.where(finite, stats.status, NONFINITE),
    )


# --- fixed steps (smooth, paper and located exact modes) ----------------------------------
# The fixed-step loops carry the state as a tuple of its 8 components: under `vmap` each is
# then a contiguous batch array, which lets XLA vectorize the step (up to 3.8× faster than an
# (batch, 8) array on CPU).


def unstack_state(y):
    """The state (8, ...) as a tuple of its 8 components."""
    return tuple(y[i] for i in range(8))


def stack_state(components):
    """The inverse of `unstack_state`."""
    return jnp.stack(components)


def _axpy(y, a, k):
    return tuple(yi + a * ki for yi, ki in zip(y, k, strict=True))


def _rk4_phased(field, y, h, start, half, end, k1=None):
    """One RK4 step of field(y, phase) of length h; `start`, `half` and `end` are what
    `field` takes at the step's start, middle and end (the forcing (cos, sin), or a time).
    `k1`, if given, is field(y, start), already known."""
    k1 = field(y, start) if k1 is None else k1
    k2 = field(_axpy(y, h / 2, k1), half)
    k3 = field(_axpy(y, h / 2, k2), half)
    k4 = field(_axpy(y, h, k3), end)
    slopes = zip(y, k1, k2, k3, k4, strict=True)
    return tuple(yi + h / 6 * (a + 2 * b + 2 * c + d) for yi, a, b, c, d in slopes)


def _phase_table(steps_per_rev):
    """(cos, sin) of the forcing phase at every half step of a revolution: ωt = πk/steps."""
    angles = jnp.pi * jnp.arange(2 * steps_per_rev) / steps_per_rev
    return jnp.cos(angles), jnp.sin(angles)


def _tabulated_phase(table, k):
    cos_table, sin_table = table
    k = k % cos_table.shape[0]
    return cos_table[k], sin_table[k]


def _small_angle_cos_sin(x):
    """(cos x, sin x) by their Taylor series to x¹⁸, exact in float64 for |x| ≤ π/4."""
    x2 = x * x
    cos, sin = 1.0, 1.0
    for k in range(9, 0, -1):  # Horner, innermost term first; multiplies, no divisions
        cos = 1.0 - x2 * (1.0 / ((2 * k - 1) * (2 * k))) * cos
        sin = 1.0 - x2 * (1.0 / ((2 * k) * (2 * k + 1))) * sin
    return cos, x * sin


def _rotate(phase, angle):
    """(cos(a + x), sin(a + x)) from phase = (cos a, sin a) and a small angle x."""
    cos_x, sin_x = _small_angle_cos_sin(angle)
    return phase[0] * cos_x - phase[1] * sin_x, phase[1] * cos_x + phase[0] * sin_x


def rk4_stepper(coeffs, omega, contact, steps_per_rev):
    """(step, dt): step(n, y) is fixed-step RK4 step n, from t = n dt, dt = T/steps_per_rev.

    `y` is the state as a tuple of 8 components (`unstack_state`). The phase of step n is
    exactly 2πn/steps_per_rev, so the forcing is read from a table and no trigonometry runs.
    """
    table = _phase_table(steps_per_rev)
    dt = 2 * jnp.pi / omega / steps_per_rev
    law = contact_law(coeffs, contact)  # its constants are computed here, once

    def field(y, forcing):
        return field_components(y, coeffs, omega, law, forcing)

    def step(n, y):
        start, half, end = (_tabulated_phase(table, 2 * n + i) for i in range(3))
        return _rk4_phased(field, y, dt, start, half, end)

    return step, dt


def penetration_rate(y):
    """dp/dt (m/s) from the state alone: (dz dż + dy dẏ)/δ, with δ kept off 0."""
    dz, dy = y[0] - y[2], y[1] - y[3]
    delta = jnp.sqrt(dz * dz + dy * dy)
    return (dz * (y[4] - y[6]) + dy * (y[5] - y[7])) / jnp.where(delta > 0, delta, 1.0)


def _hermite_crossing(p0, v0, p1, v1, h, n_iter=6):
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
    """
    law = contact_law(coeffs, contact)
    table = _phase_table(steps_per_rev)
    dt = 2 * jnp.pi / omega / steps_per_rev
    delta0 = coeffs.delta0

    def field(y, forcing):
        return field_components(y, coeffs, omega, law, forcing)

    def step(n, y):
        start, half, end = (_tabulated_phase(table, 2 * n + i) for i in range(3))
        k1 = field(y, start)
        y_full = _rk4_phased(field, y, dt, start, half, end, k1)
        p0, p1 = penetration(y, delta0), penetration(y_full, delta0)
        crossed = (p0 > 0) != (p1 > 0)
        theta = _hermite_crossing(p0, penetration_rate(y), p1, penetration_rate(y_full), dt)
        # Both substeps are always computed: under vmap a branch would cost as much.
        s = theta * dt
        at_s = _rotate(start, omega * s)
        y_cross = _rk4_phased(field, y, s, start, _rotate(start, omega * s / 2), at_s, k1)
        rest = dt - s
        y_split = _rk4_phased(
            field, y_cross, rest, at_s, _rotate(start, omega * (s + rest / 2)), end
        )
        y_new = tuple(jnp.where(crossed, a, b) for a, b in zip(y_split, y_full, strict=True))
        rate = penetration_rate(y_cross)
        newton = -penetration(y_cross, delta0) / jnp.where(rate != 0, rate, 1.0)
        return y_new, jnp.clip(s + newton, 0.0, dt), crossed

    return step, dt


def _rk4(field, t, y, dt):
    """One RK4 step of field(t, y) from t."""
    return _rk4_phased(lambda y, tt: field(tt, y), y, dt, t, t + dt / 2, t + dt)


def _paper_step(field, t, y, y_full, dt, delta0, gamma, max_iter):
    """One RK4 step with the contact-time correction of Eq. (28)–(29).

    When p changes sign over the step and |p_{k+1}| > γ, the step is shortened to
    Δt1 = (δ0 − δ_k)/(δ_{k+1} − δ_k) Δt, repeated on the bracket until |p| ≤ γ, and the
    rest of the step follows. The paper states it for onset; it is applied to loss too.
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
        y_try = _rk4(field, t, y, dt1)
        p_try = penetration(y_try, delta0)
        same_as_lo = jnp.sign(p_try) == jnp.sign(p_lo)
        lo, p_lo = jnp.where(same_as_lo, dt1, lo), jnp.where(same_as_lo, p_try, p_lo)
        hi, p_hi = jnp.where(same_as_lo, hi, dt1), jnp.where(same_as_lo, p_hi, p_try)
        return lo, p_lo, hi, p_hi, (dt1, y_try), p_try, it + 1

    init = (0.0 * dt, p0, dt, p_full, (dt, y_full), p_full, 0)
    *_, (dt1, y1), _, _ = jax.lax.while_loop(cond, body, init)
    y_corrected = _rk4(field, t + dt1, y1, dt - dt1)
    y_new = tuple(jnp.where(needs, a, b) for a, b in zip(y_corrected, y_full, strict=True))
    return y_new, jnp.where(needs, t + dt1, jnp.inf)


def _fixed_step_solver(coeffs, omega, contact, cfg, scheme="rk4"):
    """(transient, record) functions of a fixed-step path; `scheme` is "rk4", "paper"
    (RK4 with the Eq. 28–29 correction) or "located" (`located_stepper`)."""
    n_sub = cfg.steps_per_rev // cfg.samples_per_rev
    period = 2 * jnp.pi / omega
    law = contact_law(coeffs, contact)
    rk4_step, dt = rk4_stepper(coeffs, omega, law, cfg.steps_per_rev)
    if scheme == "located":
        located_step, _ = located_stepper(coeffs, omega, law, cfg.steps_per_rev)

    def field(t, y):
        forcing = (jnp.cos(omega * t), jnp.sin(omega * t))
        return field_components(y, coeffs, omega, law, forcing)

    # The carry is (y, n, stats, p): p = penetration(y) is kept so each step computes it once.
    def one_step(carry, record):
        y, n, stats, p_prev = carry
        t = n * dt
        t_located = None
        if scheme == "located":
            y_new, s_cross, crossed = located_step(n, y)
            t_located = jnp.where(crossed, t + s_cross, jnp.inf)
        else:
            y_new = rk4_step(n, y)
        if scheme == "paper":
            y_new, t_located = _paper_step(
                field, t, y, y_new, dt, coeffs.delta0, cfg.paper_tolerance, cfg.paper_max_iter
            )
        p_new = penetration(y_new, coeffs.delta0)
        stats = _update_stats(stats, p_prev, p_new, t, t + dt, record, t_located)
        return y_new, n + 1, stats, p_new

    # jax.checkpoint keeps reverse-mode memory at O(revolutions + samples), not O(steps).
    @jax.checkpoint
    def revolution(carry, _):
        steps = jax.lax.fori_loop(0, cfg.steps_per_rev, lambda _, c: one_step(c, False), carry)
        return steps, stack_state(carry[0])

    @jax.checkpoint
    def sample(carry, _):
        steps = jax.lax.fori_loop(0, n_sub, lambda _, c: one_step(c, True), carry)
        return steps, (carry[1] * dt, stack_state(carry[0]))

    def transient(y0):
        p0 = penetration(y0, coeffs.delta0)
        carry = (unstack_state(y0), jnp.asarray(0), _Stats.start(p0), p0)
        (y, _, stats, _), strobes = jax.lax.scan(revolution, carry, None, length=cfg.n_transient)
        return stack_state(y), stats, strobes

    def record(y, stats):
        n0 = jnp.asarray(cfg.n_transient * cfg.steps_per_rev)
        carry = (unstack_state(y), n0, stats.reset_window(), penetration(y, coeffs.delta0))
        length = cfg.n_record * cfg.samples_per_rev
        (y_final, _, stats, _), (ts, ys) = jax.lax.scan(sample, carry, None, length=length)
        return ts, ys, stack_state(y_final), stats, stats.contact_time / (cfg.n_record * period)

    return transient, record


# --- adaptive smooth -----------------------------------------------------------------------


def _record_times(period, cfg):
    i = jnp.arange(cfg.n_record * cfg.samples_per_rev)
    return (cfg.n_transient + i / cfg.samples_per_rev) * period


def _adaptive_run(coeffs, omega, y0, contact, cfg):
    period = 2 * jnp.pi / omega
    strobe_ts = jnp.arange(cfg.n_transient) * period
    ts = _record_times(period, cfg)
    t_end = (cfg.n_transient + cfg.n_record) * period
    term = diffrax.ODETerm(lambda t, y, args: coefficient_field(t, y, coeffs, omega, contact))
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Tsit5(),
        0.0,
        t_end,
        period / cfg.samples_per_rev,
        y0,
        saveat=diffrax.SaveAt(ts=jnp.concatenate([strobe_ts, ts, t_end[None]])),
        stepsize_controller=diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol),
        max_steps=cfg.max_steps,
        throw=False,
    )
    strobes, ys, y_final = sol.ys[: cfg.n_transient], sol.ys[cfg.n_transient : -1], sol.ys[-1]
    p = jax.vmap(penetration, (0, None))(ys, coeffs.delta0)
    # Diagnostics from the saved points only (one per revolution in the transient).
    p_all = jax.vmap(penetration, (0, None))(sol.ys[:-1], coeffs.delta0)
    t_all = sol.ts[:-1]
    onset = (p_all[:-1] <= 0) & (p_all[1:] > 0)
    t_cross = t_all[:-1] + (t_all[1:] - t_all[:-1]) * (-p_all[:-1]) / jnp.where(
        onset, p_all[1:] - p_all[:-1], 1.0
    )
    first = jnp.min(jnp.where(onset, t_cross, jnp.inf))
    first = jnp.where(p_all[0] > 0, 0.0, first)
    in_contact = p > 0
    stats = _Stats(
        max_p=jnp.max(p),
        contact_time=jnp.asarray(0.0),
        changes=jnp.sum(in_contact[1:] != in_contact[:-1]),
        in_contact=in_contact[-1],
        first_contact=first,
        status=_status_from_result(sol.result),
    )
    return strobes, ts, ys, y_final, stats, jnp.mean(in_contact)


def _status_from_result(result):
    ok = (result == diffrax.RESULTS.successful) | (result == diffrax.RESULTS.event_occurred)
    return jnp.where(ok, SUCCESS, MAX_STEPS)


# --- exact contact with located events ---------------------------------------------------


class _ExactState(eqx.Module):
    t: Array
    y: Array
    side: Array  # +1 in contact, −1 out of contact
    stats: _Stats
    n_iter: Array


def _exact_solver(coeffs, omega, cfg):
    """(transient, record) functions of the event-located exact path.

    The contact law is always the exact one, evaluated from p. Each sample interval is
    integrated adaptively (Tsit5, PID). A `diffrax.Event` on the real-valued s·p (s = ±1 the
    current side, downcrossings only) stops the solve at each onset or loss, located by
    `optimistix.Newton`; a `lax.while_loop` restarts it until the interval is done.
    """
    contact = ExactContact()
    period = 2 * jnp.pi / omega
    n_sub = cfg.samples_per_rev

    def field(t, y, args):
        return coefficient_field(t, y, coeffs, omega, contact)

    def side_distance(t, y, args, **kwargs):
        return args * penetration(y, coeffs.delta0)

    term = diffrax.ODETerm(field)
    event = diffrax.Event(
        side_distance, optx.Newton(rtol=cfg.root_tol, atol=cfg.root_tol), direction=False
    )
    controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)

    def advance(state: _ExactState, t_end, record):
        def cond(s):
            return (s.t < t_end) & (s.n_iter < cfg.max_events) & (s.stats.status == SUCCESS)

        def body(s):
            sol = diffrax.diffeqsolve(
                term, diffrax.Tsit5(), s.t, t_end, t_end - s.t, s.y, args=s.side,
                stepsize_controller=controller, event=event, saveat=diffrax.SaveAt(t1=True),
                max_steps=cfg.max_steps, throw=False,
            )  # fmt: skip
            t_new, y_new = sol.ts[-1], sol.ys[-1]
            hit = sol.event_mask
            st = s.stats
            onset = hit & (s.side < 0)
            status = jnp.maximum(st.status, _status_from_result(sol.result))
            stats = _Stats(
                max_p=jnp.maximum(st.max_p, penetration(y_new, coeffs.delta0))
                if record
                else st.max_p,
                contact_time=st.contact_time + jnp.where(s.side > 0, t_new - s.t, 0.0) * record,
                changes=st.changes + hit.astype(int) * record,
                in_contact=jnp.where(hit, s.side < 0, st.in_contact),
                first_contact=jnp.where(
                    onset & jnp.isinf(st.first_contact), t_new, st.first_contact
                ),
                status=jnp.where(jnp.all(jnp.isfinite(y_new)), status, NONFINITE),
            )
            return _ExactState(t_new, y_new, jnp.where(hit, -s.side, s.side), stats, s.n_iter + 1)

        state = jax.lax.while_loop(
            cond, body, eqx.tree_at(lambda s: s.n_iter, state, jnp.asarray(0))
        )
        too_many = (state.t < t_end) & (state.stats.status == SUCCESS)
        status = jnp.where(too_many, TOO_MANY_EVENTS, state.stats.status)
        return eqx.tree_at(lambda s: (s.t, s.stats.status), state, (t_end, status))

    def start(y0, t0, stats=None):
        p0 = penetration(y0, coeffs.delta0)
        stats = _Stats.start(p0) if stats is None else stats
        side = jnp.where(p0 > 0, 1.0, -1.0)
        return _ExactState(jnp.asarray(t0, dtype=float), y0, side, stats, jnp.asarray(0))

    def revolution(state, k):
        def interval(j, s):
            return advance(s, (k + (j + 1) / n_sub) * period, False)

        return jax.lax.fori_loop(0, n_sub, interval, state), state.y

    def transient(y0):
        state, strobes = jax.lax.scan(revolution, start(y0, 0.0), jnp.arange(cfg.n_transient))
        return state.y, state.stats, strobes

    def sample(state, i):
        return advance(state, (cfg.n_transient + (i + 1) / n_sub) * period, True), state.y

    def record(y, stats):
        state = start(y, cfg.n_transient * period, stats.reset_window())
        state, ys = jax.lax.scan(sample, state, jnp.arange(cfg.n_record * n_sub))
        fraction = state.stats.contact_time / (cfg.n_record * period)
        return _record_times(period, cfg), ys, state.y, state.stats, fraction

    return transient, record


# --- the public entry point ----------------------------------------------------------------


class SolverConfig(eqx.Module):
    """Settings of a solve. Integer sizes and the mode are static; tolerances are traced."""

    n_transient: int = eqx.field(static=True, default=300)
    n_record: int = eqx.field(static=True, default=64)
    samples_per_rev: int = eqx.field(static=True, default=256)
    steps_per_rev: int = eqx.field(static=True, default=256)
    contact: str = eqx.field(static=True, default="smooth")
    adaptive: bool | None = eqx.field(static=True, default=None)
    max_steps: int = eqx.field(static=True, default=4096)
    max_events: int = eqx.field(static=True, default=16)
    paper_max_iter: int = eqx.field(static=True, default=20)
    epsilon: Array = eqx.field(
        converter=lambda x: jnp.asarray(x, dtype=float), default=DEFAULT_EPSILON
    )
    rtol: Array = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float), default=1e-10)
    atol: Array = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float), default=1e-13)
    root_tol: Array = eqx.field(converter=lambda x: jnp.asarray(x, dtype=float), default=1e-14)
    paper_tolerance: Array = eqx.field(
        converter=lambda x: jnp.asarray(x, dtype=float), default=1e-9
    )

    def __check_init__(self):
        _check_config(self)


def resolve_adaptive(contact: str, adaptive: bool | None) -> bool:
    """Whether a solve is adaptive; `adaptive=None` means the mode's default: adaptive
    (Tsit5 with located events) for "exact" and "smooth_then_exact", fixed RK4 otherwise."""
    if adaptive is None:
        return contact in ("exact", "smooth_then_exact")
    return bool(adaptive)


#: Fewest steps per revolution of the located exact scheme (its phase rotations need
#: ω dt ≤ π/4).
MIN_LOCATED_STEPS = 8


def _check_config(cfg):
    def fail(name, value, allowed):
        raise ValueError(f"{name} = {value!r} is not allowed: must be {allowed}")

    if cfg.contact not in CONTACT_MODES:
        fail("contact", cfg.contact, "one of " + ", ".join(CONTACT_MODES))
    if cfg.adaptive is not None and not isinstance(cfg.adaptive, bool | np.bool_):
        fail("adaptive", cfg.adaptive, "True, False or None")
    adaptive = resolve_adaptive(cfg.contact, cfg.adaptive)
    if cfg.contact == "paper" and adaptive:
        fail("adaptive", cfg.adaptive, "False or None with contact='paper' (fixed RK4 steps)")
    for name in (
        "n_transient",
        "n_record",
        "samples_per_rev",
        "steps_per_rev",
        "max_steps",
        "max_events",
    ):
        value = getattr(cfg, name)
        minimum = 0 if name == "n_transient" else 1
        if not isinstance(value, int | np.integer) or value < minimum:
            fail(name, value, f"an integer >= {minimum}")
    if cfg.steps_per_rev % cfg.samples_per_rev:
        fail(
            "steps_per_rev",
            cfg.steps_per_rev,
            f"a multiple of samples_per_rev = {cfg.samples_per_rev}",
        )
    exact_mode = cfg.contact in ("exact", "smooth_then_exact")
    if exact_mode and adaptive and cfg.steps_per_rev != cfg.samples_per_rev:
        fail(
            "steps_per_rev",
            cfg.steps_per_rev,
            "equal to samples_per_rev in adaptive exact modes (steps adapt)",
        )
    if exact_mode and not adaptive and cfg.steps_per_rev < MIN_LOCATED_STEPS:
        allowed = f">= {MIN_LOCATED_STEPS} in fixed-step exact modes"
        fail("steps_per_rev", cfg.steps_per_rev, allowed)
    for name in ("epsilon", "rtol", "atol", "root_tol", "paper_tolerance"):
        value = getattr(cfg, name)
        if not isinstance(value, jax.core.Tracer) and not bool(jnp.all(value > 0)):
            fail(name, float(value), "> 0")


@eqx.filter_jit
def _simulate(params: RotorParams, omega, y0, cfg: SolverConfig) -> Solution:
    coeffs = Coefficients.from_params(params)
    smooth = SmoothContact(cfg.epsilon)
    adaptive = resolve_adaptive(cfg.contact, cfg.adaptive)
    if cfg.contact == "smooth" and adaptive:
        strobes, ts, ys, y_final, stats, fraction = _adaptive_run(coeffs, omega, y0, smooth, cfg)
    else:
        if cfg.contact in ("smooth", "smooth_then_exact"):
            transient, record = _fixed_step_solver(coeffs, omega, smooth, cfg)
        elif cfg.contact == "paper":
            transient, record = _fixed_step_solver(coeffs, omega, ExactContact(), cfg, "paper")
        elif adaptive:
            transient, record = _exact_solver(coeffs, omega, cfg)
        else:
            transient, record = _fixed_step_solver(coeffs, omega, ExactContact(), cfg, "located")
        if cfg.contact == "smooth_then_exact":
            if adaptive:
                _, record = _exact_solver(coeffs, omega, cfg)
            else:
                _, record = _fixed_step_solver(coeffs, omega, ExactContact(), cfg, "located")
        y, stats, strobes = transient(y0)
        ts, ys, y_final, stats, fraction = record(y, stats)
    n_strobe = cfg.samples_per_rev
    normal = (ExactContact() if cfg.contact != "smooth" else smooth).normal_force(
        stats.max_p, coeffs.k_h, coeffs.k_c, coeffs.chi
    )
    status = jnp.where(jnp.all(jnp.isfinite(ys)), stats.status, NONFINITE)
    return Solution(
        omega=jnp.asarray(omega, dtype=float),
        ts=ts,
        ys=ys,
        poincare=ys[::n_strobe],
        transient_poincare=strobes,
        y_final=y_final,
        contact_fraction=fraction,
        max_penetration=stats.max_p,
        max_normal_force=normal,
        n_contact_changes=stats.changes,
        first_contact_time=stats.first_contact,
        status=status,
    )


#: |λ dt| below which fixed-step RK4 is stable for the stiffest mode (the bound is 2.78).
RK4_STABLE_STEP = 2.5


def min_steps_per_rev(params: RotorParams, omega: ArrayLike) -> int:
    """Fewest fixed RK4 steps per revolution that keep the stiffest mode, the casing on its
    support and the contact, √((k_s + k_c)/m2), inside RK4's stability region."""
    stiffest = np.max(
        np.sqrt((np.asarray(params.k_s) + np.asarray(params.k_c)) / np.asarray(params.m2))
    )
    return int(np.ceil(2 * np.pi * stiffest / (RK4_STABLE_STEP * np.min(np.asarray(omega)))))


def _check_rk4_stability(params, omega, steps_per_rev):
    leaves = (omega, params.k_s, params.k_c, params.m2)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return
    needed = min_steps_per_rev(params, omega)
    if steps_per_rev < needed:
        omega_min, k_s_max = np.min(np.asarray(omega)), np.max(np.asarray(params.k_s))
        raise ValueError(
            f"steps_per_rev = {steps_per_rev} is too few for fixed-step RK4 at omega = "
            f"{omega_min:g} rad/s with k_s = {k_s_max:g} N/m: must be >= {needed} "
            "(or use adaptive=True / contact='exact')"
        )


def simulate(
    params: RotorParams,
    omega: ArrayLike,
    *,
    y0: Float[ArrayLike, "8"] | None = None,
    n_transient: int = 300,
    n_record: int = 64,
    samples_per_rev: int = 256,
    steps_per_rev: int | None = None,
    contact: ContactMode = "smooth",
    adaptive: bool | None = None,
    epsilon: ArrayLike = DEFAULT_EPSILON,
    rtol: ArrayLike = 1e-10,
    atol: ArrayLike = 1e-13,
    root_tol: ArrayLike = 1e-14,
    paper_tolerance: ArrayLike = 1e-9,
    max_steps: int | None = None,
    max_events: int = 16,
) -> Solution:
    """Simulate Eq. (26) at rotational speed `omega` (rad/s) from `y0` (default: rest).

    `contact` picks the contact treatment:

    - `"smooth"`: the smoothed law of width `epsilon` (m), by fixed-step RK4 with
      `steps_per_rev` steps per revolution, or by Tsit5 with PID control (`adaptive=True`,
      `rtol`, `atol`, `max_steps` in total, default 1000 per revolution);
    - `"exact"`: the piecewise Eq. (20) with every contact onset and loss located. By
      default (`adaptive=None` or `True`) each sample interval is solved by Tsit5 with PID
      control and the changes are `diffrax.Event`s located to `root_tol` (s), at most
      `max_events` per interval and `max_steps` (default 4096) per segment. With
      `adaptive=False` it takes `steps_per_rev` fixed RK4 steps per revolution and splits
      each step that changes contact at the crossing (4th order; much faster under `vmap`);
    - `"paper"`: fixed-step RK4 of the exact law with the Eq. (28)–(29) correction,
      tolerance `paper_tolerance` (m);
    - `"smooth_then_exact"`: the transient smooth by fixed RK4, the recorded window exact
      (adaptive or located fixed steps, as for `"exact"`).

    Works under `jax.vmap` over `omega`, `y0` and any field of `params`; failures are
    reported in `Solution.status`, never raised.
    """
    if steps_per_rev is None:
        steps_per_rev = samples_per_rev
    if max_steps is None:
        smooth_adaptive = contact == "smooth" and adaptive is True
        max_steps = 1000 * (n_transient + n_record) if smooth_adaptive else 4096
    cfg = SolverConfig(
        n_transient=n_transient, n_record=n_record, samples_per_rev=samples_per_rev,
        steps_per_rev=steps_per_rev, contact=contact, adaptive=adaptive, max_steps=max_steps,
        max_events=max_events, epsilon=epsilon, rtol=rtol, atol=atol, root_tol=root_tol,
        paper_tolerance=paper_tolerance,
    )  # fmt: skip
    omega = jnp.asarray(omega, dtype=float)
    if not isinstance(omega, jax.core.Tracer) and not bool(jnp.all(omega > 0)):
        raise ValueError(
            f"omega = {np.asarray(omega).tolist()!r} is not allowed: must be > 0 rad/s"
        )
    if contact == "smooth_then_exact" or not resolve_adaptive(contact, adaptive):
        _check_rk4_stability(params, omega, steps_per_rev)
    y0 = jnp.zeros(8) if y0 is None else jnp.asarray(y0, dtype=float)
    if y0.shape[-1:] != (8,):
        raise ValueError(
            f"y0 has shape {y0.shape}: must end in 8 (the state of rotorjax.STATE_NAMES)"
        )
    return _simulate(params, omega, y0, cfg)

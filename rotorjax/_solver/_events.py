"""`EventExact`: the exact law by Dopri8, every contact change located on the step it ends.

One loop of Dopri8 steps (diffrax's tableau, its stages written out in `erk_step`) under
a diffrax `PIDController` carries each trajectory from its start to its last sample; nothing
restarts it at a sample. A step that ends across a contact change (a kink of Eq. (20)) is
cut back to the change, located on the step's interpolant by Newton's iteration
(`EventNewton`), and the next step starts there, so a trajectory's integration restarts
once per contact change and at no other time.

Under `vmap` every lane takes one step per iteration of the loop, each from its own time:
lanes never wait for each other at a sample or a contact change, and a chunk runs as long as
its lane with the most steps. The root find runs (on every lane, masked) only in the
iterations where some lane changes contact.
"""

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, PyTree

from .._contact import ExactContact
from .._friction import slip_speed
from .._solution import (
    EVENT_ROOT_FAILED,
    MAX_STEPS,
    NONFINITE,
    SUCCESS,
    TOO_MANY_EVENTS,
    status_from_diffrax,
)
from .._vector_field import coefficient_field, contact_law, penetration
from ._base import AbstractScheme, Record, Stats, Transient, record_times
from ._erk import erk_step
from ._event_root import EventNewton
from ._located import penetration_rate

#: The step loop's method. Dopri8 (13 new stages a step, 8th order) took about 4× fewer
#: steps than Tsit5 (6, 5th order) at the same tolerance (BENCHMARKS.md, session 9): W1
#: ran in 0.21 s at rtol 5e-11, where Tsit5 took 0.36 s at 1e-10 and was 20–40× less
#: accurate at its partial rub (session 21).
EVENT_SOLVER = diffrax.Dopri8

#: `max_events` and `max_steps` count per sample interval, or per this fraction of a
#: revolution where samples are fewer (`intervals_per_rev`).
MIN_SOLVES_PER_REV = 16


def intervals_per_rev(samples_per_rev: int) -> int:
    """The intervals a revolution is counted in (for `max_events` and `max_steps`): the
    least multiple of `samples_per_rev` that is at least `MIN_SOLVES_PER_REV`."""
    return samples_per_rev * -(-MIN_SOLVES_PER_REV // samples_per_rev)


class _Lane(eqx.Module):
    """One trajectory's place in the step loop."""

    t: Array
    y: Array
    side: Array  # +1 in contact, −1 out of contact
    slip_side: Array | None  # friction="slip": +1 outside the rolling band, −1 inside
    dt: Array  # the next step the controller proposes, s
    solver_state: PyTree
    controller_state: PyTree
    jump: Array  # the last step ended at a contact change: evaluate the first stage afresh
    k: Array  # the next target (sample time) to reach
    n_steps: Array  # steps tried since the last target
    n_changes: Array  # contact changes since the last target
    hit: Array  # the last step reached target k
    stats: Stats


class EventExact(AbstractScheme):
    """The exact law of Eq. (20), every onset and loss of contact located.

    Dopri8 with PID control (`rtol`, `atol`) steps to each sample time. A step that ends with
    the penetration's sign s·p changed (s = ±1 the current side; with `friction="slip"`, the
    slip speed leaving or entering the rolling band as well) is cut back to the change,
    located by Newton's iteration on the step's interpolant to `root_tol` (s). A sample
    interval may hold (`max_events` − 1)·m contact changes and `max_steps`·m steps, m =
    `intervals_per_rev(samples_per_rev) // samples_per_rev`; more end the trajectory with
    `too_many_contact_changes` or `max_steps_reached`. `Stats.n_solves` counts the
    integration's starts: one, plus one per located change.
    """

    contact: ExactContact = ExactContact()

    def _integrate(self, coeffs, omega, y0, t0, targets, window_from, stats, cfg):
        """Step from `y0` at `t0` through the increasing times `targets` (s), shape (n,).

        Returns (points, lane): points[0] = y0 and points[j + 1] the state at targets[j]
        (shape (n, 8)); the lane at the end. Steps towards targets[j], j ≥ `window_from`,
        are in the recorded window."""
        n_targets = targets.shape[0]
        slip = coeffs.friction == "slip"
        per = intervals_per_rev(cfg.samples_per_rev) // cfg.samples_per_rev
        max_changes = (cfg.max_events - 1) * per
        max_steps = cfg.max_steps * per
        contact = self.contact
        law = contact_law(coeffs, contact)

        def field(t, y):
            return coefficient_field(t, y, coeffs, omega, law)

        term = diffrax.ODETerm(lambda t, y, args: field(t, y))
        solver = EVENT_SOLVER()
        controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)
        newton = EventNewton(rtol=cfg.root_tol, atol=cfg.root_tol)

        def band_distance(y):
            """|v_s| − w (m/s): where the exact slip law has its kinks."""
            v_s = slip_speed(y[0] - y[2], y[1] - y[3], y[4] - y[6], y[5] - y[7], coeffs.R1, omega)
            return jnp.abs(v_s) - coeffs.slip_width

        def band_side(y):
            return jnp.where(band_distance(y) >= 0, 1.0, -1.0)

        def distances(y, side, slip_side):
            """The signed distances to the next kinks: positive until one is crossed."""
            to_contact = side * penetration(y, coeffs.delta0)
            if not slip:
                return (to_contact,)
            # Only in contact does the slip law act; out of contact it has no kink.
            return to_contact, jnp.where(side > 0, slip_side * band_distance(y), 1.0)

        def running(lane):
            return (lane.k < n_targets) & (lane.stats.status == SUCCESS)

        def step(lane: _Lane) -> _Lane:
            active = running(lane)
            target = targets[jnp.minimum(lane.k, n_targets - 1)]
            t1 = lane.t + lane.dt
            reaches = t1 >= target - 0.01 * lane.dt  # stretch a step by 1% rather than
            t1 = jnp.where(reaches, target, t1)  # leave a sliver before the target
            y1, y_error, dense, solver_state = erk_step(
                solver.tableau, field, lane.t, t1, lane.y, lane.solver_state, lane.jump
            )
            keep, next_t0, next_t1, _, controller_state, step_result = (
                controller.adapt_step_size(lane.t, t1, lane.y, y1, None, y_error,
                                           solver.order(term), lane.controller_state)
            )  # fmt: skip
            keep = keep & active
            # A kink crossed: a distance positive at the step's start and not at its end
            # (diffrax's downcrossing).
            before = distances(lane.y, lane.side, lane.slip_side)
            after = distances(y1, lane.side, lane.slip_side)
            crossed = tuple(
                keep & (d0 > 0) & (d1 <= 0) for d0, d1 in zip(before, after, strict=True)
            )
            event = crossed[0] | crossed[-1]

            def locate(_):
                interpolant = solver.interpolation_cls(t0=lane.t, t1=t1, **dense)

                def distance(tau, _):
                    values = distances(interpolant.evaluate(tau), lane.side, lane.slip_side)
                    total = sum(jnp.where(c, v, 0.0) for c, v in zip(crossed, values, strict=True))
                    return jnp.where(event, total, t1 - tau)

                root = optx.root_find(distance, newton, t1, options=dict(lower=lane.t, upper=t1),
                                      throw=False)  # fmt: skip
                tau = jnp.where(event, root.value, t1)
                found = ~event | (root.result == optx.RESULTS.successful)
                return tau, jnp.where(event, interpolant.evaluate(tau), y1), found

            t_new, y_new, found = jax.lax.cond(
                eqxi.unvmap_any(event), locate, lambda _: (t1, y1, jnp.asarray(True)), None
            )
            side = jnp.where(crossed[0], -lane.side, lane.side)
            slip_side = None
            if slip:  # flipped at a band edge; from the state at an onset
                flipped = jnp.where(crossed[1], -lane.slip_side, lane.slip_side)
                slip_side = jnp.where(crossed[0] & (side > 0), band_side(y_new), flipped)
            stats = _after_step(lane.stats, lane, t_new, y_new, crossed[0], keep,
                                lane.k >= window_from, coeffs)  # fmt: skip
            n_steps = lane.n_steps + active
            n_changes = lane.n_changes + crossed[0]
            status = stats.status
            status = jnp.maximum(status, status_from_diffrax(step_result))
            status = jnp.where(found, status, EVENT_ROOT_FAILED)
            status = jnp.where(n_changes > max_changes, TOO_MANY_EVENTS, status)
            status = jnp.where(active & (n_steps >= max_steps), MAX_STEPS, status)
            status = jnp.where(active, status, stats.status)
            stats = eqx.tree_at(lambda s: (s.status, s.n_solves), stats,
                                (status, stats.n_solves + event))  # fmt: skip

            def kept(new, old):
                return jnp.where(keep, new, old)

            return _Lane(
                t=kept(t_new, lane.t), y=kept(y_new, lane.y), side=side, slip_side=slip_side,
                dt=jnp.where(active, next_t1 - next_t0, lane.dt),
                solver_state=jax.tree.map(kept, solver_state, lane.solver_state),
                controller_state=jax.tree.map(lambda a, b: jnp.where(active, a, b),
                                              controller_state, lane.controller_state),
                jump=jnp.where(keep, event, lane.jump),  # a rejected step keeps the flag
                k=lane.k, n_steps=n_steps, n_changes=n_changes,
                hit=keep & ~event & reaches, stats=stats,
            )  # fmt: skip

        def to_any_target(carry):
            """Step every lane until one reaches its next target (its sample), then record
            that sample: the samples stay out of the step loop, whose carry stays small."""
            lane, points = carry
            lane = jax.lax.while_loop(
                lambda s: ~eqxi.unvmap_any(s.hit) & eqxi.unvmap_any(running(s)),
                step,
                eqx.tree_at(lambda s: s.hit, lane, jnp.zeros_like(lane.hit)),
            )
            index = jnp.minimum(lane.k + 1, n_targets - 1)
            write = lane.hit & (lane.k + 1 < n_targets)  # the last target: the final state
            points = points.at[index].set(jnp.where(write, lane.y, points[index]))
            counted = (lane.k + lane.hit, jnp.where(lane.hit, 0, lane.n_steps),
                       jnp.where(lane.hit, 0, lane.n_changes))  # fmt: skip
            lane = eqx.tree_at(lambda s: (s.k, s.n_steps, s.n_changes), lane, counted)
            return lane, points

        side = jnp.where(penetration(y0, coeffs.delta0) > 0, 1.0, -1.0)
        t0 = jnp.asarray(t0, dtype=float)
        t_end = targets[-1]
        dt0_end, controller_state = controller.init(
            term, t0, t_end, y0, None, None, solver.func, solver.order(term)
        )
        false, zero = jnp.zeros_like(side, dtype=bool), jnp.zeros_like(side, dtype=int)
        lane = _Lane(
            t=t0, y=y0, side=side, slip_side=band_side(y0) if slip else None,
            dt=dt0_end - t0, solver_state=solver.init(term, t0, t_end, y0, None),
            controller_state=controller_state, jump=false, k=zero, n_steps=zero,
            n_changes=zero, hit=false,
            stats=eqx.tree_at(lambda s: s.n_solves, stats, stats.n_solves + 1),
        )  # fmt: skip
        status = jnp.where(jnp.all(jnp.isfinite(y0)), lane.stats.status, NONFINITE)
        lane = eqx.tree_at(lambda s: s.stats.status, lane, status)
        points = jnp.zeros((n_targets, 8), y0.dtype).at[0].set(y0)
        lane, points = jax.lax.while_loop(
            lambda c: eqxi.unvmap_any(running(c[0])), to_any_target, (lane, points)
        )
        # A trajectory that failed keeps its last state in the samples it did not reach.
        unreached = jnp.arange(n_targets)[:, None] > lane.k
        return jnp.where(unreached, lane.y, points), lane

    @staticmethod
    def _start(coeffs, y0):
        return Stats.start(penetration(y0, coeffs.delta0))

    def transient(self, coeffs, omega, y0, cfg):
        period = 2 * jnp.pi / omega
        targets = jnp.arange(1, cfg.n_transient + 1) * period
        strobes, lane = self._integrate(coeffs, omega, y0, 0.0, targets, cfg.n_transient,
                                        self._start(coeffs, y0), cfg)  # fmt: skip
        return Transient(lane.y, lane.stats, strobes)

    def _window_targets(self, period, cfg):
        i = jnp.arange(1, cfg.n_record * cfg.samples_per_rev + 1)
        return (cfg.n_transient + i / cfg.samples_per_rev) * period

    def _record(self, ys, lane, period, cfg):
        fraction = lane.stats.contact_time / (cfg.n_record * period)
        return Record(record_times(period, cfg), ys, lane.y, lane.stats, fraction)

    def record(self, coeffs, omega, y, stats, cfg):
        period = 2 * jnp.pi / omega
        ys, lane = self._integrate(coeffs, omega, y, cfg.n_transient * period,
                                   self._window_targets(period, cfg), 0, stats.reset_window(),
                                   cfg)  # fmt: skip
        return self._record(ys, lane, period, cfg)

    def run(self, coeffs, omega, y0, cfg):
        """Both parts in one step loop (one compiled loop, not two)."""
        period = 2 * jnp.pi / omega
        n = cfg.n_transient
        targets = jnp.concatenate(
            [jnp.arange(1, n + 1) * period, self._window_targets(period, cfg)]
        )
        points, lane = self._integrate(coeffs, omega, y0, 0.0, targets, n,
                                       self._start(coeffs, y0), cfg)  # fmt: skip
        # The statistics are the run's: the window's are gated to it, and `simulate` reads
        # only the window's and the transient's strobes.
        transient = Transient(points[n], lane.stats, points[:n])
        return transient, self._record(points[n:], lane, period, cfg)


def _after_step(stats: Stats, lane: _Lane, t_new, y_new, changed, keep, in_window, coeffs):
    """The statistics after an accepted step (`keep`) from `lane` to (t_new, y_new), which
    ends at a contact change where `changed`. The largest penetration and deflection are
    those of each step's cubic through its ends (`step_max`)."""
    record = keep & in_window
    onset = changed & (lane.side < 0)
    dt = t_new - lane.t
    p0, rate0 = penetration(lane.y, coeffs.delta0), penetration_rate(lane.y)
    p1, rate1 = penetration(y_new, coeffs.delta0), penetration_rate(y_new)
    # Out of contact a step's cubic may peak above p = 0 where no crossing was seen at its
    # ends (a graze within one step): the statistic then keeps its ends, so it never
    # reports a contact the event detection did not see.
    p_step = step_max(p0, rate0, p1, rate1, dt)
    p_step = jnp.where((lane.side < 0) & (p_step > 0), jnp.maximum(p0, p1), p_step)
    r2_step = step_max(*_r2_and_rate(lane.y), *_r2_and_rate(y_new), dt)
    first = stats.first_contact
    return Stats(
        max_p=jnp.where(record, jnp.maximum(stats.max_p, p_step), stats.max_p),
        contact_time=stats.contact_time + jnp.where(record & (lane.side > 0), dt, 0.0),
        free_time=stats.free_time + jnp.where(record & (lane.side < 0), dt, 0.0),
        max_r2=jnp.where(record, jnp.maximum(stats.max_r2, r2_step), stats.max_r2),
        changes=stats.changes + (changed & record).astype(int),
        in_contact=jnp.where(changed, lane.side < 0, stats.in_contact),
        first_contact=jnp.where(onset & jnp.isinf(stats.first_contact), t_new, first),
        status=jnp.where(keep & ~jnp.all(jnp.isfinite(y_new)), NONFINITE, stats.status),
        n_solves=stats.n_solves,
    )


def _safe_quotient(num, den):
    ok = den != 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), 0.0)


def step_max(f0, rate0, f1, rate1, dt):
    """The largest value over a step of length `dt` (s) of the cubic through its ends' values
    `f0`, `f1` and rates `rate0`, `rate1` (per s): within O(dt⁴) of the largest value of a
    smooth f on the step, where its ends alone are within O(dt²). Never above the cubic's
    largest value on the step, never below max(f0, f1)."""
    # H(s) = f0 + c s + b s² + a s³ on s in [0, 1]; H'(s) = 0 where 3a s² + 2b s + c = 0.
    # The same cubic as `hermite_crossing`'s, its coefficients from the ends' differences
    # (exact where f0 and f1 are close), not from the ends themselves.
    c = dt * rate0
    b = 3 * (f1 - f0) - dt * (2 * rate0 + rate1)
    a = 2 * (f0 - f1) + dt * (rate0 + rate1)
    disc = b * b - 3 * a * c
    real = disc > 0
    root = jnp.where(real, jnp.sqrt(jnp.where(real, disc, 1.0)), 0.0)
    q = -(b + jnp.where(b >= 0, root, -root))
    best = jnp.maximum(f0, f1)
    for s in (_safe_quotient(q, 3 * a), _safe_quotient(c, q)):
        # The largest value does not move to first order with where it is (H'(s) = 0
        # inside, and the ends are fixed): no derivative through s, which also keeps a
        # tiny `a` from giving an infinite one.
        s = jax.lax.stop_gradient(jnp.clip(s, 0.0, 1.0))
        best = jnp.maximum(best, f0 + s * (c + s * (b + s * a)))
    return best


def _r2_and_rate(y):
    """(z1² + y1², its rate): the disc's squared deflection (m²) and m²/s."""
    return y[0] ** 2 + y[1] ** 2, 2 * (y[0] * y[4] + y[1] * y[5])

"""`EventExact`: the exact law by Tsit5, every contact change a located `diffrax.Event`."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array

from .._contact import ExactContact
from .._friction import slip_speed
from .._solution import NONFINITE, SUCCESS, TOO_MANY_EVENTS, status_from_diffrax
from .._vector_field import coefficient_field, penetration
from ._base import AbstractScheme, Record, Stats, Transient, record_times
from ._event_root import EventNewton

#: The fewest solves a revolution: each ends at least this often (and at each sample and
#: contact change). Under `vmap` the lanes' solves run in lockstep, and a lane whose contact
#: changes waits for the others to end theirs; shorter solves bound that wait. 47 speeds of
#: W9 on 2 devices ran 1.5× faster at 16 than at one solve a revolution (BENCHMARKS.md).
MIN_SOLVES_PER_REV = 16


def intervals_per_rev(samples_per_rev: int) -> int:
    """The solves a revolution takes without contact changes: the least multiple of
    `samples_per_rev` that is at least `MIN_SOLVES_PER_REV`."""
    return samples_per_rev * -(-MIN_SOLVES_PER_REV // samples_per_rev)


class _EventState(eqx.Module):
    t: Array
    y: Array
    side: Array  # +1 in contact, −1 out of contact
    stats: Stats
    n_iter: Array
    # friction="slip": +1 outside the rolling band |v_s| < slip_width, −1 inside; set by
    # `advance` from the state at each sample interval's start, None between intervals.
    slip_side: Array | None = None


class EventExact(AbstractScheme):
    """The exact law of Eq. (20), every onset and loss of contact located.

    Each interval is integrated adaptively (Tsit5, PID, `rtol`, `atol`, at most `max_steps`
    per segment): `intervals_per_rev` of them a revolution, each sample the start of one.
    A `diffrax.Event` on the real-valued s·p (s = ±1 the current side, downcrossings only)
    stops the solve at each onset or loss, located by Newton's iteration (`EventNewton`) to
    `root_tol` (s); a `lax.while_loop` restarts it until the interval is done, at most
    `max_events` times. So a window of n revolutions takes n·`intervals_per_rev` solves
    plus one per contact change.

    Ending every solve at the next interval is cheap: a restart costs about 20 µs on the
    2-core CPU. One solve per contact segment and revolution, the samples saved inside it
    (`SaveAt(ts=...)`), was tried again: 1.25× faster for one trajectory at 256 samples a
    revolution, but 2–2.6× slower for a batch of 8, whose lanes run in lockstep and wait
    for each other longer over longer solves (BENCHMARKS.md).
    """

    contact: ExactContact = ExactContact()

    def _advance(self, coeffs, omega, cfg):
        contact = self.contact

        def field(t, y, args):
            return coefficient_field(t, y, coeffs, omega, contact)

        slip = coeffs.friction == "slip"

        def band_distance(y):
            """|v_s| − w (m/s): where the exact slip law has its kinks."""
            v_s = slip_speed(y[0] - y[2], y[1] - y[3], y[4] - y[6], y[5] - y[7], coeffs.R1, omega)
            return jnp.abs(v_s) - coeffs.slip_width

        def side_distance(t, y, args, **kwargs):
            side = args[0] if slip else args
            return side * penetration(y, coeffs.delta0)

        def slip_distance(t, y, args, **kwargs):
            # Only in contact does the slip law act; out of contact it has no event.
            side, slip_side = args
            return jnp.where(side > 0, slip_side * band_distance(y), 1.0)

        term = diffrax.ODETerm(field)
        newton = EventNewton(rtol=cfg.root_tol, atol=cfg.root_tol)
        if slip:  # a slip reversal enters and leaves the band: two located kinks
            event = diffrax.Event((side_distance, slip_distance), newton, direction=False)
        else:
            event = diffrax.Event(side_distance, newton, direction=False)

        def band_side(y):
            return jnp.where(band_distance(y) >= 0, 1.0, -1.0)

        controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)

        def advance(state: _EventState, t_end, record):
            def cond(s):
                return (s.t < t_end) & (s.n_iter < cfg.max_events) & (s.stats.status == SUCCESS)

            def body(s):
                args = (s.side, s.slip_side) if slip else s.side
                sol = diffrax.diffeqsolve(
                    term, diffrax.Tsit5(), s.t, t_end, t_end - s.t, s.y, args=args,
                    stepsize_controller=controller, event=event,
                    saveat=diffrax.SaveAt(t1=True), max_steps=cfg.max_steps, throw=False,
                )  # fmt: skip
                t_new, y_new = sol.ts[-1], sol.ys[-1]
                hit, slip_hit = sol.event_mask if slip else (sol.event_mask, None)
                st = s.stats
                onset = hit & (s.side < 0)
                status = jnp.maximum(st.status, status_from_diffrax(sol.result))
                max_p = st.max_p
                if record:
                    max_p = jnp.maximum(max_p, penetration(y_new, coeffs.delta0))
                stats = Stats(
                    max_p=max_p,
                    contact_time=st.contact_time + jnp.where(s.side > 0, t_new - s.t, 0.0) * record,
                    free_time=st.free_time + jnp.where(s.side > 0, 0.0, t_new - s.t) * record,
                    # Only the segment ends (samples and contact changes) are seen here.
                    max_r2=jnp.maximum(st.max_r2, y_new[0] ** 2 + y_new[1] ** 2)
                    if record
                    else st.max_r2,
                    changes=st.changes + hit.astype(int) * record,
                    in_contact=jnp.where(hit, s.side < 0, st.in_contact),
                    first_contact=jnp.where(
                        onset & jnp.isinf(st.first_contact), t_new, st.first_contact
                    ),
                    status=jnp.where(
                        jnp.all(jnp.isfinite(y_new)) | (status != SUCCESS), status, NONFINITE
                    ),
                    n_solves=st.n_solves + 1,
                )
                side = jnp.where(hit, -s.side, s.side)
                slip_side = None
                if slip:  # flipped at a band edge; from the state at an onset
                    flipped = jnp.where(slip_hit, -s.slip_side, s.slip_side)
                    slip_side = jnp.where(hit & (side > 0), band_side(y_new), flipped)
                return _EventState(t_new, y_new, side, stats, s.n_iter + 1, slip_side)

            start = eqx.tree_at(lambda s: s.n_iter, state, jnp.asarray(0))
            if slip:
                start = _EventState(start.t, start.y, start.side, start.stats, start.n_iter,
                                    band_side(start.y))  # fmt: skip
            state = jax.lax.while_loop(cond, body, start)
            state = _EventState(state.t, state.y, state.side, state.stats, state.n_iter)
            too_many = (state.t < t_end) & (state.stats.status == SUCCESS)
            status = jnp.where(too_many, TOO_MANY_EVENTS, state.stats.status)
            return eqx.tree_at(lambda s: (s.t, s.stats.status), state, (t_end, status))

        return advance

    @staticmethod
    def _start(coeffs, y0, t0, stats=None):
        p0 = penetration(y0, coeffs.delta0)
        stats = Stats.start(p0) if stats is None else stats
        side = jnp.where(p0 > 0, 1.0, -1.0)
        return _EventState(jnp.asarray(t0, dtype=float), y0, side, stats, jnp.asarray(0))

    def transient(self, coeffs, omega, y0, cfg):
        advance = self._advance(coeffs, omega, cfg)
        period, n_sub = 2 * jnp.pi / omega, intervals_per_rev(cfg.samples_per_rev)

        def revolution(state, k):
            def interval(j, s):
                return advance(s, (k + (j + 1) / n_sub) * period, False)

            return jax.lax.fori_loop(0, n_sub, interval, state), state.y

        start = self._start(coeffs, y0, 0.0)
        state, strobes = jax.lax.scan(revolution, start, jnp.arange(cfg.n_transient))
        return Transient(state.y, state.stats, strobes)

    def record(self, coeffs, omega, y, stats, cfg):
        advance = self._advance(coeffs, omega, cfg)
        n_sub = intervals_per_rev(cfg.samples_per_rev)
        period, per_sample = 2 * jnp.pi / omega, n_sub // cfg.samples_per_rev

        def sample(state, i):
            def interval(j, s):
                return advance(s, (cfg.n_transient + (i * per_sample + j + 1) / n_sub) * period,
                               True)  # fmt: skip

            return jax.lax.fori_loop(0, per_sample, interval, state), state.y

        state = self._start(coeffs, y, cfg.n_transient * period, stats.reset_window())
        state, ys = jax.lax.scan(sample, state, jnp.arange(cfg.n_record * cfg.samples_per_rev))
        fraction = state.stats.contact_time / (cfg.n_record * period)
        return Record(record_times(period, cfg), ys, state.y, state.stats, fraction)

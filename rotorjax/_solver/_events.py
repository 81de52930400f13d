"""`EventExact`: the exact law by Tsit5, every contact change a located `diffrax.Event`."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array

from .._contact import ExactContact
from .._solution import NONFINITE, SUCCESS, TOO_MANY_EVENTS, status_from_diffrax
from .._vector_field import coefficient_field, penetration
from ._base import AbstractScheme, Record, Stats, Transient, record_times


class _Segment(eqx.Module):
    t: Array
    y: Array
    side: Array  # +1 in contact, −1 out of contact
    stats: Stats
    saved: Array  # the states at the window's save times, filled segment by segment
    n_segments: Array


class EventExact(AbstractScheme):
    """The exact law of Eq. (20), every onset and loss of contact located.

    One `diffeqsolve` (Tsit5, PID, `rtol`, `atol`) per contact segment: a
    `diffrax.Event` on the real-valued s·p (s = ±1 the current side, downcrossings only)
    ends the segment at the next onset or loss, located by `optimistix.Newton` to
    `root_tol` (s), and a `lax.while_loop` starts the next one there. The samples inside a
    segment are saved by the solve itself (`SaveAt(ts=...)`, the dense Tsit5 interpolant).
    A window of n revolutions takes at most `max_events` · n + 1 segments and `max_steps`
    steps per segment.

    Under `vmap` the segments run in lockstep: a batch takes as many solves as its point
    with the most contact changes, each as long as the longest remaining segment, so an
    extra contact change of one point costs every point one more (usually short) solve.
    """

    contact: ExactContact = ExactContact()

    def _window(self, coeffs, omega, cfg, t0, t_end, y0, stats, save_ts, n_rev, record):
        """Integrate [t0, t_end] from y0: (the states at `save_ts`, the final segment state).

        `save_ts` lie in [t0, t_end], sorted."""
        contact = self.contact

        def field(t, y, args):
            return coefficient_field(t, y, coeffs, omega, contact)

        def side_distance(t, y, args, **kwargs):
            return args * penetration(y, coeffs.delta0)

        term = diffrax.ODETerm(field)
        event = diffrax.Event(
            side_distance, optx.Newton(rtol=cfg.root_tol, atol=cfg.root_tol), direction=False
        )
        controller = diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol)
        dt0 = 2 * jnp.pi / omega / cfg.samples_per_rev
        max_segments = cfg.max_events * n_rev + 1

        def cond(s):
            return (s.t < t_end) & (s.n_segments < max_segments) & (s.stats.status == SUCCESS)

        def body(s):
            # Times already passed are clamped to the segment's start (and not kept).
            sol = diffrax.diffeqsolve(
                term, diffrax.Tsit5(), s.t, t_end, dt0, s.y, args=s.side,
                stepsize_controller=controller, event=event,
                saveat=diffrax.SaveAt(ts=jnp.clip(save_ts, s.t, t_end), t1=True),
                max_steps=cfg.max_steps, throw=False,
            )  # fmt: skip
            # With an event, the end (t1) is saved right after the last time passed, and the
            # rest is inf: the end is the latest finite time.
            last = jnp.argmax(jnp.where(jnp.isfinite(sol.ts), sol.ts, -jnp.inf))
            t_new, y_new = sol.ts[last], sol.ys[last]
            inside = (save_ts >= s.t) & (save_ts <= t_new)
            saved = jnp.where(inside[:, None], sol.ys[:-1], s.saved)
            hit = sol.event_mask
            st = s.stats
            status = jnp.maximum(st.status, status_from_diffrax(sol.result))
            max_p = st.max_p
            if record:
                p_saved = jax.vmap(penetration, (0, None))(sol.ys[:-1], coeffs.delta0)
                p_inside = jnp.max(jnp.where(inside, p_saved, -jnp.inf))
                max_p = jnp.maximum(jnp.maximum(max_p, p_inside), penetration(y_new, coeffs.delta0))
            onset = hit & (s.side < 0)
            finite = jnp.all(jnp.isfinite(y_new))
            stats = Stats(
                max_p=max_p,
                contact_time=st.contact_time + jnp.where(s.side > 0, t_new - s.t, 0.0) * record,
                changes=st.changes + hit.astype(int) * record,
                in_contact=jnp.where(hit, s.side < 0, st.in_contact),
                first_contact=jnp.where(
                    onset & jnp.isinf(st.first_contact), t_new, st.first_contact
                ),
                status=jnp.where(finite | (status != SUCCESS), status, NONFINITE),
                n_solves=st.n_solves + 1,
            )
            side = jnp.where(hit, -s.side, s.side)
            return _Segment(t_new, y_new, side, stats, saved, s.n_segments + 1)

        p0 = penetration(y0, coeffs.delta0)
        start = _Segment(
            t=jnp.asarray(t0, dtype=float), y=y0, side=jnp.where(p0 > 0, 1.0, -1.0),
            stats=stats, saved=jnp.zeros((save_ts.shape[0], 8)), n_segments=jnp.asarray(0),
        )  # fmt: skip
        end = jax.lax.while_loop(cond, body, start)
        too_many = (end.t < t_end) & (end.stats.status == SUCCESS)
        status = jnp.where(too_many, TOO_MANY_EVENTS, end.stats.status)
        return end.saved, eqx.tree_at(lambda s: s.stats.status, end, status)

    def transient(self, coeffs, omega, y0, cfg):
        period = 2 * jnp.pi / omega
        save_ts = jnp.arange(cfg.n_transient) * period
        p0 = penetration(y0, coeffs.delta0)
        strobes, end = self._window(coeffs, omega, cfg, 0.0, cfg.n_transient * period, y0,
                                    Stats.start(p0), save_ts, cfg.n_transient, False)  # fmt: skip
        return Transient(end.y, end.stats, strobes)

    def record(self, coeffs, omega, y, stats, cfg):
        period = 2 * jnp.pi / omega
        ts = record_times(period, cfg)
        t0, t_end = cfg.n_transient * period, (cfg.n_transient + cfg.n_record) * period
        ys, end = self._window(coeffs, omega, cfg, t0, t_end, y, stats.reset_window(), ts,
                               cfg.n_record, True)  # fmt: skip
        fraction = end.stats.contact_time / (cfg.n_record * period)
        return Record(ts, ys, end.y, end.stats, fraction)

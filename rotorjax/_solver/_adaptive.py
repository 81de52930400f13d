"""`AdaptiveSmooth`: the smoothed law by Tsit5 with PID step-size control (diffrax)."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp

from .._contact import SmoothContact
from .._solution import status_from_diffrax
from .._vector_field import coefficient_field, penetration
from ._base import AbstractScheme, Record, Stats, Transient, record_times


class AdaptiveSmooth(AbstractScheme):
    """The smoothed law by Tsit5 with PID control (`rtol`, `atol`, `max_steps` in all).

    The contact statistics come from the saved points only: one per revolution in the
    transient, `samples_per_rev` per revolution in the recorded window."""

    contact: SmoothContact

    def _solve(self, coeffs, omega, y0, t0, t1, save_ts, cfg):
        period = 2 * jnp.pi / omega
        contact = self.contact
        term = diffrax.ODETerm(lambda t, y, args: coefficient_field(t, y, coeffs, omega, contact))
        return diffrax.diffeqsolve(
            term, diffrax.Tsit5(), t0, t1, period / cfg.samples_per_rev, y0,
            saveat=diffrax.SaveAt(ts=save_ts),
            stepsize_controller=diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol),
            max_steps=cfg.max_steps, throw=False,
        )  # fmt: skip

    def run(self, coeffs, omega, y0, cfg):
        """Both parts in one solve."""
        period = 2 * jnp.pi / omega
        ts = record_times(period, cfg)
        t_end = (cfg.n_transient + cfg.n_record) * period
        strobe_ts = jnp.arange(cfg.n_transient) * period
        sol = self._solve(coeffs, omega, y0, 0.0, t_end,
                          jnp.concatenate([strobe_ts, ts, t_end[None]]), cfg)  # fmt: skip
        n = cfg.n_transient
        strobes, ys, y_final = sol.ys[:n], sol.ys[n:-1], sol.ys[-1]
        stats = _saved_point_stats(sol.ts[:-1], sol.ys[:-1], ys, coeffs, sol.result)
        return Transient(sol.ys[n], stats, strobes), _record(ts, ys, y_final, stats, coeffs)

    def transient(self, coeffs, omega, y0, cfg):
        period = 2 * jnp.pi / omega
        t_end = cfg.n_transient * period
        save_ts = jnp.concatenate([jnp.arange(cfg.n_transient) * period, t_end[None]])
        sol = self._solve(coeffs, omega, y0, 0.0, t_end, save_ts, cfg)
        stats = _saved_point_stats(sol.ts, sol.ys, sol.ys, coeffs, sol.result)
        return Transient(sol.ys[-1], stats, sol.ys[:-1])

    def record(self, coeffs, omega, y, stats, cfg):
        period = 2 * jnp.pi / omega
        ts = record_times(period, cfg)
        t_end = (cfg.n_transient + cfg.n_record) * period
        sol = self._solve(coeffs, omega, y, cfg.n_transient * period, t_end,
                          jnp.concatenate([ts, t_end[None]]), cfg)  # fmt: skip
        ys = sol.ys[:-1]
        window = _saved_point_stats(ts, ys, ys, coeffs, sol.result)
        window = eqx.tree_at(
            lambda s: (s.first_contact, s.status, s.n_solves), window,
            (jnp.where(jnp.isinf(stats.first_contact), window.first_contact,
                       stats.first_contact), jnp.maximum(stats.status, window.status),
             stats.n_solves + 1),
        )  # fmt: skip
        return _record(ts, ys, sol.ys[-1], window, coeffs)


def _record(ts, ys, y_final, stats, coeffs):
    in_contact = jax.vmap(penetration, (0, None))(ys, coeffs.delta0) > 0
    return Record(ts, ys, y_final, stats, jnp.mean(in_contact))


def _saved_point_stats(t_all, y_all, ys_window, coeffs, result):
    """Statistics from saved points: the first onset (linear in p between saved points)
    over `t_all`, `y_all`; max p, max z1² + y1² and changes over the window `ys_window`."""
    p = jax.vmap(penetration, (0, None))(ys_window, coeffs.delta0)
    p_all = jax.vmap(penetration, (0, None))(y_all, coeffs.delta0)
    onset = (p_all[:-1] <= 0) & (p_all[1:] > 0)
    t_cross = t_all[:-1] + (t_all[1:] - t_all[:-1]) * (-p_all[:-1]) / jnp.where(
        onset, p_all[1:] - p_all[:-1], 1.0
    )
    first = jnp.min(jnp.where(onset, t_cross, jnp.inf))
    first = jnp.where(p_all[0] > 0, 0.0, first)
    in_contact = p > 0
    return Stats(
        max_p=jnp.max(p),
        contact_time=jnp.asarray(0.0),
        free_time=jnp.asarray(0.0),  # untimed: `Record` keeps the saved points' share
        max_r2=jnp.max(ys_window[:, 0] ** 2 + ys_window[:, 1] ** 2),
        changes=jnp.sum(in_contact[1:] != in_contact[:-1]),
        in_contact=in_contact[-1],
        first_contact=first,
        status=status_from_diffrax(result),
        n_solves=jnp.asarray(1),
    )

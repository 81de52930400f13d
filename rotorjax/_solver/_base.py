"""The solver family's base: `AbstractScheme` and the contact statistics every scheme keeps.

A scheme integrates Eq. (26) in two parts: the transient (`n_transient` revolutions from
t = 0, keeping the stroboscopic points) and the recorded window (`n_record` revolutions at
`samples_per_rev` samples each). `TransientThenRecord` composes two schemes.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._contact import AbstractContact, ContactLaw, SmoothContact
from .._solution import NONFINITE, SUCCESS
from .._vector_field import Coefficients, contact_law
from ._config import SolverConfig


def batched_like(value, like):
    """`value`, unchanged, but batched under `vmap` wherever `like` is.

    A loop's carry that starts unbatched and becomes batched makes `vmap` batch the loop's
    body twice (once to find out, once with the carry batched), and nested loops multiply
    that: starting the carry batched halves the tracing at every level. The select of
    `value` with itself is removed by XLA, so the compiled program is unchanged."""
    like = jnp.asarray(like)
    value = jnp.asarray(value)
    return jax.lax.select(like == like, jnp.broadcast_to(value, like.shape),
                          jnp.broadcast_to(value, like.shape))  # fmt: skip


def _if_recorded(record, update, current):
    """`update()` where `record` (a bool, or a traced bool array), else `current`."""
    if isinstance(record, bool):
        return update() if record else current
    return jnp.where(record, update(), current)


class Stats(eqx.Module):
    """Contact diagnostics accumulated while stepping."""

    max_p: Array  # largest penetration in the recorded window, m
    contact_time: Array  # time in contact in the recorded window, s
    free_time: Array  # time out of contact in the recorded window, s
    max_r2: Array  # largest z1² + y1² in the recorded window, m² (max_deflection²)
    changes: Array  # contact onsets plus losses in the recorded window
    in_contact: Array
    first_contact: Array  # first onset from t = 0, s (inf: none)
    status: Array
    n_solves: Array  # starts of the adaptive integration from t = 0

    @classmethod
    def start(cls, p0):
        # Batched like p0 (see `batched_like`), except n_solves: only the event path counts.
        return cls(
            max_p=batched_like(-jnp.inf, p0),
            contact_time=batched_like(0.0, p0),
            free_time=batched_like(0.0, p0),
            max_r2=batched_like(0.0, p0),
            changes=batched_like(0, p0),
            in_contact=p0 > 0,
            first_contact=jnp.where(p0 > 0, 0.0, jnp.inf),
            status=batched_like(SUCCESS, p0),
            n_solves=jnp.asarray(0),
        )

    def reset_window(self):
        like = self.first_contact
        return eqx.tree_at(
            lambda s: (s.max_p, s.contact_time, s.free_time, s.max_r2, s.changes),
            self,
            (batched_like(-jnp.inf, like), batched_like(0.0, like), batched_like(0.0, like),
             batched_like(0.0, like), batched_like(0, like)),
        )  # fmt: skip

    @property
    def contact_fraction(self) -> Array:
        """The share of the window in contact, contact_time / (contact_time + free_time):
        both are sums of non-negative durations, so rounding cannot take it outside [0, 1]
        (fl(c + f) >= c for f >= 0, and a correctly rounded quotient <= 1 stays <= 1)."""
        total = self.contact_time + self.free_time
        return self.contact_time / jnp.where(total > 0, total, 1.0)

    def after_step(self, p_prev, p_new, t_prev, t_new, record, t_located=None, *, r2_new):
        """The statistics after a step from p_prev at t_prev to p_new at t_new, where the
        disc ends at z1² + y1² = `r2_new` (m²).

        An onset's time is interpolated linearly in p over the step, unless the step
        located it (`t_located`, inf where it did not). The window's largest deflection is
        taken over the step ends."""
        onset = (p_prev <= 0) & (p_new > 0)
        t_cross = t_prev + (t_new - t_prev) * (-p_prev) / jnp.where(onset, p_new - p_prev, 1.0)
        if t_located is not None:
            t_cross = jnp.where(jnp.isfinite(t_located), t_located, t_cross)
        first = jnp.where(jnp.isinf(self.first_contact) & onset, t_cross, self.first_contact)
        new_in = p_new > 0
        changed = new_in != self.in_contact
        finite = jnp.isfinite(p_new)
        return Stats(
            max_p=_if_recorded(record, lambda: jnp.maximum(self.max_p, p_new), self.max_p),
            contact_time=self.contact_time + jnp.where(new_in, t_new - t_prev, 0.0) * record,
            free_time=self.free_time + jnp.where(new_in, 0.0, t_new - t_prev) * record,
            max_r2=_if_recorded(record, lambda: jnp.maximum(self.max_r2, r2_new), self.max_r2),
            changes=self.changes + changed.astype(int) * record,
            in_contact=new_in,
            first_contact=first,
            status=jnp.where(finite, self.status, NONFINITE),
            n_solves=self.n_solves,
        )


class Transient(eqx.Module):
    """The end of the transient: the state, the statistics so far, and the stroboscopic
    points y(kT), k < n_transient."""

    y: Float[Array, "8"]
    stats: Stats
    strobes: Float[Array, "n_transient 8"]


class Record(eqx.Module):
    """The recorded window: sample times and states, the final state, the statistics and
    the share of the window in contact.

    A scheme gives the share as contact_time / (n_record T) (or, on the adaptive path, as
    the share of the saved points in contact). Where the window is in contact throughout,
    rounding can take that ratio past 1 (1 + 6e-12 was seen at 1e9 rad/s); there, where the
    statistics timed the window (contact_time + free_time > 0), `contact_fraction` is
    `Stats.contact_fraction` instead, which rounding cannot take outside [0, 1]. Every
    share inside [0, 1] is kept to the bit.
    """

    ts: Float[Array, " n_samples"]
    ys: Float[Array, "n_samples 8"]
    y_final: Float[Array, "8"]
    stats: Stats
    contact_fraction: Float[Array, ""]

    def __init__(self, ts, ys, y_final, stats, contact_fraction):
        self.ts, self.ys, self.y_final, self.stats = ts, ys, y_final, stats
        timed = stats.contact_time + stats.free_time > 0
        rounded_out = timed & ((contact_fraction > 1) | (contact_fraction < 0))
        self.contact_fraction = jnp.where(rounded_out, stats.contact_fraction, contact_fraction)


def record_times(period, cfg: SolverConfig):
    """The sample times of the recorded window (s)."""
    i = jnp.arange(cfg.n_record * cfg.samples_per_rev)
    return (cfg.n_transient + i / cfg.samples_per_rev) * period


class AbstractScheme(eqx.Module):
    """A way of integrating Eq. (26): the transient, then the recorded window.

    Subclasses give the `contact` law they integrate and implement `transient` and
    `record`; `run` does one then the other and may be overridden by a scheme that solves
    both in one go.
    """

    @abc.abstractmethod
    def transient(
        self, coeffs: Coefficients, omega: Array, y0: Array, cfg: SolverConfig
    ) -> Transient:
        """Integrate `cfg.n_transient` revolutions from `y0` at t = 0."""

    @abc.abstractmethod
    def record(
        self, coeffs: Coefficients, omega: Array, y: Array, stats: Stats, cfg: SolverConfig
    ) -> Record:
        """Integrate the recorded window from `y` at t = n_transient T."""

    contact: eqx.AbstractVar[AbstractContact]

    @property
    def contact_name(self) -> str:
        """`"smooth"` or `"exact"`: the contact law this scheme integrates."""
        return "smooth" if isinstance(self.contact, SmoothContact) else "exact"

    def normal_force_law(self, coeffs: Coefficients) -> ContactLaw:
        """F_N(p) as integrated, for the reported `max_normal_force`."""
        return contact_law(coeffs, self.contact)

    def run(self, coeffs: Coefficients, omega: Array, y0: Array, cfg: SolverConfig):
        """(transient, record): both parts, one after the other."""
        start = self.transient(coeffs, omega, y0, cfg)
        return start, self.record(coeffs, omega, start.y, start.stats, cfg)

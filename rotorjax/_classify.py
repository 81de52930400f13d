"""Classification of a trajectory: rub form, period, settling, Lyapunov exponent, motion.

`classify` is the one place that turns a `Solution` into these classes; `bifurcation`,
grids, grid studies and the command line all call it.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from ._params import RotorParams
from ._program_cache import disk_cached_jit
from ._solution import Solution
from ._solver import SolverConfig

RUB_FORMS = ("no_rub", "partial_rub", "full_annular_rub")
"""Rub forms, indexed by the codes `rub_form_code` returns."""
MAX_PERIOD = 8
MOTIONS = (*(f"period-{n}" for n in range(1, MAX_PERIOD + 1)), "quasi-periodic", "chaotic")
"""Motion types, indexed by the codes `motion_code` returns: period-n is code n − 1, then
quasi-periodic and chaotic."""
QUASI_PERIODIC, CHAOTIC = MAX_PERIOD, MAX_PERIOD + 1

#: Full annular rub: contact over at least this share of the window, and never lost.
FULL_CONTACT_FRACTION = 0.999
#: Stroboscopic samples n revolutions apart that agree within this (m) make period-n.
PERIOD_ATOL = 1e-8
#: A non-periodic response is chaotic when its largest Lyapunov exponent exceeds this many
#: times the finite-time resolution 1/(n_rev T) of the estimate.
CHAOS_RESOLUTIONS = 5.0


def rub_form_code(
    contact_fraction: ArrayLike,
    n_contact_changes: ArrayLike,
    *,
    full_fraction: float = FULL_CONTACT_FRACTION,
) -> Int[Array, "*batch"]:
    """0 no rub (no contact in the window), 2 full annular rub (contact share ≥
    `full_fraction` and no loss of contact), 1 partial rub (anything between)."""
    fraction = jnp.asarray(contact_fraction)
    full = (fraction >= full_fraction) & (jnp.asarray(n_contact_changes) == 0)
    return jnp.where(fraction <= 0, 0, jnp.where(full, 2, 1))


def rub_form(sol: Solution):
    """The rub form of a `Solution`: a name of `RUB_FORMS`, or a NumPy array of names for
    a batch.

    **Arguments:**

    - `sol`: a `Solution`, batched or not.
    """
    return _names(RUB_FORMS, rub_form_code(sol.contact_fraction, sol.n_contact_changes))


def _names(table, codes):
    names = np.asarray(table)[np.asarray(codes)]
    return str(names) if names.ndim == 0 else names


def stroboscopic_period(
    poincare: Float[ArrayLike, "*batch n_samples dim"],
    *,
    atol: float = PERIOD_ATOL,
    max_period: int = MAX_PERIOD,
    components: slice | None = slice(0, 4),
) -> Int[Array, "*batch"]:
    """Smallest n ≤ `max_period` with |P_{k+n} − P_k| ≤ `atol` for every sample pair, else 0.

    **Arguments:**

    - `poincare`: stroboscopic samples, shape (*batch, n_samples, dim), n_samples >= 2.
    - `atol`: the largest difference that counts as equal (m, for displacements).
    - `max_period`: the largest n tried (also at most n_samples − 1).
    - `components`: what is compared along the last axis (default the four displacements,
      m; None: everything).

    **Returns:** the period, an integer array of shape *batch (0: none).
    """
    samples = jnp.asarray(poincare)
    if components is not None:
        samples = samples[..., components]
    n_samples = samples.shape[-2]
    if n_samples < 2:
        raise ValueError(f"need at least 2 stroboscopic samples, got {n_samples}")
    gaps, valid = _lagged_gaps(samples, min(max_period, n_samples - 1))
    ok = jnp.max(jnp.where(valid, gaps, 0.0), axis=-1) <= atol
    return jnp.where(jnp.any(ok, axis=-1), jnp.argmax(ok, axis=-1) + 1, 0)


def _lagged_gaps(samples, n_lags):
    """(gaps, valid): max over components of |P_{k+n} − P_k| for n = 1 … n_lags, shape
    (*batch, n_lags, n_samples), and where it exists (k + n < n_samples), shape
    (n_lags, n_samples). Every lag from one gather, not a set of operations a lag: fewer
    kernels for XLA to compile."""
    n_samples = samples.shape[-2]
    k = np.arange(n_samples)
    lagged = k + np.arange(1, n_lags + 1)[:, None]
    valid = lagged < n_samples
    later = samples[..., np.minimum(lagged, n_samples - 1), :]  # (*batch, n_lags, n, dim)
    gaps = jnp.max(jnp.abs(later - samples[..., None, :, :]), axis=-1)
    return gaps, valid


def chaos_threshold(omega: ArrayLike, n_rev: int) -> Float[Array, "*batch"]:
    """The exponent (1/s) above which `motion_code` calls a response chaotic:
    `CHAOS_RESOLUTIONS` / (n_rev T) for an estimate over `n_rev` revolutions of T = 2π/ω.

    **Arguments:**

    - `omega`: rotational speed (rad/s), any shape.
    - `n_rev`: revolutions of the exponent's estimate.
    """
    return CHAOS_RESOLUTIONS * jnp.asarray(omega) / (2 * jnp.pi * n_rev)


#: A window whose n-revolution gaps decay exponentially (log-gap against revolution correlates
#: below SETTLING_CORRELATION), by at least SETTLING_FACTOR over the window, and end below
#: SETTLING_ATOL (m), is still settling onto a period-n orbit.
SETTLING_FACTOR, SETTLING_CORRELATION, SETTLING_ATOL = 2.0, -0.95, 1e-4


def settling_period(
    poincare: Float[ArrayLike, "*batch n_samples 8"], *, max_period: int = MAX_PERIOD
) -> Int[Array, "*batch"]:
    """Smallest n whose gaps |P_{k+n} − P_k| (displacements) decay exponentially over the
    window (see `SETTLING_FACTOR`, `SETTLING_CORRELATION`, `SETTLING_ATOL`), else 0.

    **Arguments:**

    - `poincare`: stroboscopic samples, shape (*batch, n_samples, 8) (m, m/s).
    - `max_period`: the largest n tried (also at most n_samples // 4).

    **Returns:** the period being settled onto, an integer array of shape *batch (0: none).

    Light damping makes 300 revolutions too short at high speed; such a response is settling
    onto a period-n orbit, not quasi-periodic. On a torus the gaps do not trend.
    """
    samples = jnp.asarray(poincare)[..., :4]
    n_samples = samples.shape[-2]
    n_lags = min(max_period, n_samples // 4)
    if n_lags == 0:
        return jnp.zeros(samples.shape[:-2], dtype=int)
    gaps, valid = _lagged_gaps(samples, n_lags)
    # Row n − 1 holds lag n's gaps, k = 0 … n_samples − n − 1 (its length); the rest masked.
    lags = np.arange(1, n_lags + 1)
    length = n_samples - lags
    k_c = np.where(valid, np.arange(n_samples) - (length[:, None] - 1) / 2, 0.0)
    log_gap = jnp.where(valid, jnp.log(gaps + 1e-300), 0.0)
    g_c = jnp.where(valid, log_gap - (jnp.sum(log_gap, axis=-1) / length)[..., None], 0.0)
    k_g = jnp.sum(k_c * g_c, axis=-1)
    k_k = np.sum(k_c**2, axis=-1)
    slope = k_g / k_k
    corr = k_g / jnp.sqrt(k_k * jnp.sum(g_c**2, axis=-1))
    last = gaps[..., lags - 1, length - 1]
    decays = -slope * (length - 1) >= jnp.log(SETTLING_FACTOR)
    ok = decays & (corr <= SETTLING_CORRELATION) & (last <= SETTLING_ATOL)
    return jnp.where(jnp.any(ok, axis=-1), jnp.argmax(ok, axis=-1) + 1, 0)


def motion_code(
    period: ArrayLike, lyapunov: ArrayLike, threshold: ArrayLike
) -> Int[Array, "*batch"]:
    """Code into `MOTIONS`: period-n if `period` = n > 0, else chaotic when the largest
    Lyapunov exponent exceeds `threshold` (see `chaos_threshold`), else quasi-periodic."""
    period = jnp.asarray(period)
    aperiodic = jnp.where(jnp.asarray(lyapunov) > threshold, CHAOTIC, QUASI_PERIODIC)
    return jnp.where(period > 0, period - 1, aperiodic)


def motion_name(code):
    """Names of `motion_code` codes."""
    return _names(MOTIONS, code)


# --- the one classification -----------------------------------------------------------------


class Classification(eqx.Module):
    """The classes of one trajectory (batch dimensions lead when vmapped).

    **Fields:**

    - `rub_form`: code into `RUB_FORMS`.
    - `period`: stroboscopic period n ≤ `MAX_PERIOD` of the recorded window (0: none).
    - `settling_period`: the period the window is still settling onto (0: none).
    - `lyapunov`: largest Lyapunov exponent (1/s; NaN when not computed).
    - `chaos_threshold`: the exponent above which the motion is chaotic (1/s).
    - `motion`: code into `MOTIONS` (−1 when the exponent was not computed).
    """

    rub_form: Int[Array, "*batch"]
    period: Int[Array, "*batch"]
    settling_period: Int[Array, "*batch"]
    lyapunov: Float[Array, "*batch"]
    chaos_threshold: Float[Array, "*batch"]
    motion: Int[Array, "*batch"]


#: Revolutions over which `classify` estimates the Lyapunov exponent, by default.
N_LYAPUNOV = 100


def lyapunov_scheme_name(cfg: SolverConfig) -> str:
    """How `classify` computes the exponent after a solve of `cfg`: the fixed-step scheme
    of the recorded window's contact law (see `rotorjax._solver.fixed_step_scheme`)."""
    from ._solver import fixed_step_scheme

    return type(fixed_step_scheme(cfg)).__name__


@disk_cached_jit
def classify(
    sol: Solution,
    params: RotorParams,
    cfg: SolverConfig,
    *,
    lyapunov: bool = True,
    n_lyapunov: int = N_LYAPUNOV,
) -> Classification:
    """Classify a trajectory of `simulate` (traceable; vmap it over a batch).

    **Arguments:**

    - `sol`: the `Solution` (unbatched inside `vmap`).
    - `params`, `cfg`: the model (`RotorParams`) and the `SolverConfig` it was solved with.
    - `lyapunov`: compute the largest Lyapunov exponent and the motion type (needs
      `n_record` >= 2).
    - `n_lyapunov`: revolutions of the exponent, from the end of the recorded window
      (after 10 that align the tangent).

    **Returns:** a `Classification`.

    The period comes from the recorded stroboscopic points (`stroboscopic_period`); a
    window still settling onto a period-n orbit (`settling_period`) counts as period-n.
    The exponent is that of the same contact law as the recorded window, by its fixed-step
    scheme at `cfg.steps` steps per revolution: the solve's own scheme where it is
    fixed-step; `FixedRK4` after an adaptive smooth solve and `LocatedExact` after an
    event-located exact one (`lyapunov_scheme_name` says which).
    """
    n_samples = sol.poincare.shape[-2]
    rub = rub_form_code(sol.contact_fraction, sol.n_contact_changes)
    if n_samples >= 2:
        period = stroboscopic_period(sol.poincare)
        settling = settling_period(sol.poincare)
    else:
        period = settling = jnp.zeros_like(rub)
    if lyapunov:
        lam, threshold, motion = motion_from_exponent(
            params, sol.omega, sol.y_final, period, settling, cfg, n_lyapunov, n_samples
        )
    else:
        lam = threshold = jnp.full(rub.shape, jnp.nan)
        motion = jnp.full(rub.shape, -1)
    return Classification(rub, period, settling, lam, threshold, motion)


def motion_from_exponent(params, omega, y_final, period, settling, cfg, n_lyapunov, n_samples=2):
    """(lyapunov, chaos_threshold, motion) of `classify`, from the end state `y_final` (8,)
    of a solve of `cfg` and its `period` and `settling` period (traceable)."""
    from ._analysis import scheme_lyapunov_exponent
    from ._solver import fixed_step_scheme

    lam = scheme_lyapunov_exponent(
        fixed_step_scheme(cfg), params, omega, y_final, cfg, n_rev=n_lyapunov
    )
    threshold = chaos_threshold(omega, n_lyapunov)
    motion = motion_code(jnp.where(period > 0, period, settling), lam, threshold)
    # No motion type from one stroboscopic sample, or from an exponent that failed.
    known = jnp.isfinite(lam) & (n_samples >= 2)
    return lam, threshold, jnp.where(known, motion, -1)

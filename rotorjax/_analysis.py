"""Nonlinear-dynamics analysis: rub form, motion type, Lyapunov exponents, spectra, shooting."""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from ._contact import DEFAULT_EPSILON, SmoothContact
from ._params import RotorParams
from ._solve import Solution, rk4_stepper, stack_state, unstack_state
from ._vector_field import Coefficients

#: Rub forms, indexed by the codes `rub_form_code` returns.
RUB_FORMS = ("no_rub", "partial_rub", "full_annular_rub")
#: Motion types, indexed by the codes `motion_code` returns: period-n is code n − 1.
MAX_PERIOD = 8
MOTIONS = (*(f"period-{n}" for n in range(1, MAX_PERIOD + 1)), "quasi-periodic", "chaotic")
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
    """The rub form of a trajectory, a string (or NumPy array of strings for a batch)."""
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

    `components` picks what is compared (default the four displacements, m).
    """
    samples = jnp.asarray(poincare)
    if components is not None:
        samples = samples[..., components]
    n_samples = samples.shape[-2]
    if n_samples < 2:
        raise ValueError(f"need at least 2 stroboscopic samples, got {n_samples}")
    periods = []
    for n in range(1, min(max_period, n_samples - 1) + 1):
        gap = jnp.max(jnp.abs(samples[..., n:, :] - samples[..., :-n, :]), axis=(-1, -2))
        periods.append(gap <= atol)
    ok = jnp.stack(periods, axis=-1)
    return jnp.where(jnp.any(ok, axis=-1), jnp.argmax(ok, axis=-1) + 1, 0)


def chaos_threshold(omega: ArrayLike, n_rev: int) -> Float[Array, "*batch"]:
    """The exponent (1/s) above which `motion_code` calls a response chaotic:
    `CHAOS_RESOLUTIONS` / (n_rev T) for an estimate over `n_rev` revolutions of T = 2π/ω."""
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

    Light damping makes 300 revolutions too short at high speed; such a response is settling
    onto a period-n orbit, not quasi-periodic. On a torus the gaps do not trend.
    """
    samples = jnp.asarray(poincare)[..., :4]
    n_samples = samples.shape[-2]
    found = []
    for n in range(1, min(max_period, n_samples // 4) + 1):
        gaps = jnp.max(jnp.abs(samples[..., n:, :] - samples[..., :-n, :]), axis=-1)
        log_gap = jnp.log(gaps + 1e-300)
        k = jnp.arange(gaps.shape[-1], dtype=float)
        k_c = k - k.mean()
        g_c = log_gap - log_gap.mean(axis=-1, keepdims=True)
        slope = jnp.sum(k_c * g_c, axis=-1) / jnp.sum(k_c**2)
        corr = jnp.sum(k_c * g_c, axis=-1) / jnp.sqrt(jnp.sum(k_c**2) * jnp.sum(g_c**2, axis=-1))
        decays = -slope * (k[-1] - k[0]) >= jnp.log(SETTLING_FACTOR)
        found.append(decays & (corr <= SETTLING_CORRELATION) & (gaps[..., -1] <= SETTLING_ATOL))
    if not found:
        return jnp.zeros(samples.shape[:-2], dtype=int)
    ok = jnp.stack(found, axis=-1)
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


# --- Lyapunov exponents ------------------------------------------------------------------


def map_lyapunov_exponent(
    step: Callable[[Array], Array], x0: ArrayLike, n_iter: int, *, n_discard: int = 0
) -> Float[Array, ""]:
    """Largest Lyapunov exponent (per iteration) of the map x → step(x).

    The tangent is pushed through `jax.jvp` and renormalised after every iteration; the
    first `n_discard` iterations align it and are not counted.
    """
    x0 = jnp.asarray(x0, dtype=float)
    v0 = jnp.ones_like(x0) / jnp.sqrt(x0.size)

    def body(carry, count):
        x, v = carry
        x_new, v_new = jax.jvp(step, (x,), (v,))
        norm = jnp.linalg.norm(v_new)
        return (x_new, v_new / norm), jnp.where(count, jnp.log(norm), 0.0)

    counts = jnp.arange(n_discard + n_iter) >= n_discard
    _, logs = jax.lax.scan(body, (x0, v0), counts)
    return jnp.sum(logs) / n_iter


def _revolution_map(params, omega, steps_per_rev, epsilon, n_rev=1):
    """The stroboscopic map: `n_rev` revolutions of fixed-step RK4 from phase 0."""
    step, _ = rk4_stepper(
        Coefficients.from_params(params), omega, SmoothContact(epsilon), steps_per_rev
    )

    def strobe_map(y):
        return stack_state(jax.lax.fori_loop(0, n_rev * steps_per_rev, step, unstack_state(y)))

    return strobe_map


@eqx.filter_jit
def lyapunov_exponent(
    params: RotorParams,
    omega: ArrayLike,
    y0: Float[ArrayLike, "8"],
    *,
    n_rev: int = 100,
    n_discard: int = 10,
    steps_per_rev: int = 256,
    epsilon: ArrayLike = DEFAULT_EPSILON,
) -> Float[Array, ""]:
    """Largest Lyapunov exponent (1/s) from `y0` at t = 0, smooth contact, fixed-step RK4.

    Tangent dynamics via `jax.jvp`, renormalised every revolution, over `n_rev` revolutions
    after `n_discard`. Its finite-time error is of order 1/(n_rev T).
    """
    omega = jnp.asarray(omega, dtype=float)
    strobe_map = _revolution_map(params, omega, steps_per_rev, epsilon)
    per_rev = map_lyapunov_exponent(strobe_map, y0, n_rev, n_discard=n_discard)
    return per_rev * omega / (2 * jnp.pi)


# --- full spectrum -------------------------------------------------------------------------


def full_spectrum(
    ts: Float[ArrayLike, " n"], z: Float[ArrayLike, " n"], y: Float[ArrayLike, " n"], omega: float
) -> tuple[Float[np.ndarray, " n"], Float[np.ndarray, " n"]]:
    """Full (two-sided) spectrum of z + i y sampled at equally spaced `ts` (s), Hann window.

    Returns (frequency in multiples of ω, amplitude in m), ascending in frequency. Positive
    frequencies are forward whirl, negative backward whirl; a circular whirl of radius a at
    kω shows amplitude a at k (for a whole number of periods).
    """
    ts = np.asarray(ts)
    signal = np.asarray(z) + 1j * np.asarray(y)
    signal = signal - signal.mean()
    window = np.hanning(signal.size + 1)[:-1]  # periodic Hann: exact for whole periods
    spectrum = np.fft.fftshift(np.fft.fft(signal * window)) / window.sum()
    freq = np.fft.fftshift(np.fft.fftfreq(signal.size, d=ts[1] - ts[0])) * 2 * np.pi / omega
    return freq, np.abs(spectrum)


def disc_spectrum(sol: Solution, *, body: str = "disc"):
    """`full_spectrum` of the disc (or `body="casing"`) over a solution's recorded window."""
    i, j = {"disc": (0, 1), "casing": (2, 3)}[body]
    ys = np.asarray(sol.ys)
    return full_spectrum(sol.ts, ys[:, i], ys[:, j], float(sol.omega))


def whirl_direction(freq: ArrayLike, amplitude: ArrayLike) -> str:
    """`"forward"` or `"backward"`: the sign of the largest full-spectrum peak."""
    return "forward" if np.asarray(freq)[np.argmax(amplitude)] >= 0 else "backward"


# --- periodic orbits -----------------------------------------------------------------------


class PeriodicOrbit(eqx.Module):
    """A period-n orbit of the stroboscopic map and its stability."""

    y0: Float[Array, "8"]  # state at t = 0 (mod nT)
    period: int = eqx.field(static=True)
    multipliers: Complex[Array, "8"]  # Floquet multipliers, by decreasing modulus
    monodromy: Float[Array, "8 8"]
    residual: Float[Array, ""]  # max |P^n(y0) − y0|
    converged: Bool[Array, ""]

    @property
    def stable(self) -> Bool[Array, ""]:
        return jnp.max(jnp.abs(self.multipliers)) < 1


@eqx.filter_jit
def find_periodic_orbit(
    params: RotorParams,
    omega: ArrayLike,
    y_seed: Float[ArrayLike, "8"],
    *,
    period: int = 1,
    steps_per_rev: int = 256,
    epsilon: ArrayLike = DEFAULT_EPSILON,
    rtol: float = 1e-12,
    atol: float = 1e-15,
    max_steps: int = 50,
) -> PeriodicOrbit:
    """Shoot for a fixed point of the `period`-revolution stroboscopic map (smooth contact).

    Newton (optimistix) from `y_seed`, e.g. a simulated Poincaré point; the monodromy matrix
    is the map's Jacobian from `jax.jacfwd` and its eigenvalues are the Floquet multipliers.
    Unstable orbits, which simulation never settles on, are found as readily as stable ones.
    """
    omega = jnp.asarray(omega, dtype=float)
    strobe_map = _revolution_map(params, omega, steps_per_rev, epsilon, n_rev=period)

    def residual_fn(y, _):
        return strobe_map(y) - y

    solution = optx.root_find(
        residual_fn,
        optx.Newton(rtol=rtol, atol=atol),
        jnp.asarray(y_seed, dtype=float),
        max_steps=max_steps,
        throw=False,
    )
    y_star = solution.value
    monodromy = jax.jacfwd(strobe_map)(y_star)
    multipliers = jnp.linalg.eigvals(monodromy)
    order = jnp.argsort(-jnp.abs(multipliers))
    residual = jnp.max(jnp.abs(residual_fn(y_star, None)))
    return PeriodicOrbit(
        y0=y_star,
        period=period,
        multipliers=multipliers[order],
        monodromy=monodromy,
        residual=residual,
        converged=solution.result == optx.RESULTS.successful,
    )

"""Nonlinear-dynamics analysis: Lyapunov exponents, full spectra, periodic orbits (shooting)."""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Complex, Float, Int

from ._arrays import as_float
from ._classify import N_LYAPUNOV
from ._contact import SmoothContact
from ._params import RotorParams
from ._program_cache import disk_cached_jit
from ._solution import Solution, status_from_optimistix
from ._solver import SOLVER_DEFAULTS, AbstractFixedStep, FixedRK4, SolverConfig, scheme_for
from ._solver._base import batched_like
from ._vector_field import Coefficients

# --- Lyapunov exponents ------------------------------------------------------------------


def map_lyapunov_exponent(
    step: Callable[[Array], Array], x0: ArrayLike, n_iter: int, *, n_discard: int = 0
) -> Float[Array, ""]:
    """Largest Lyapunov exponent (per iteration) of the map x → step(x).

    **Arguments:**

    - `step`: the map, a traceable function from an array to one of the same shape.
    - `x0`: the starting point, any shape (e.g. (8,)).
    - `n_iter`: iterations counted.
    - `n_discard`: iterations run first to align the tangent, not counted.

    **Returns:** the mean log growth of the tangent per iteration, a scalar (natural log).

    The tangent is pushed through `jax.jvp` and renormalised after every iteration.
    """
    x0 = jnp.asarray(x0, dtype=float)
    # Batched like x0 under vmap, so that the scan's body is batched once (`batched_like`).
    v0 = batched_like(jnp.ones_like(x0) / jnp.sqrt(x0.size), x0)

    def body(carry, count):
        x, v = carry
        x_new, v_new = jax.jvp(step, (x,), (v,))
        norm = jnp.linalg.norm(v_new)
        return (x_new, v_new / norm), jnp.where(count, jnp.log(norm), 0.0)

    counts = jnp.arange(n_discard + n_iter) >= n_discard
    _, logs = jax.lax.scan(body, (x0, v0), counts)
    return jnp.sum(logs) / n_iter


MAP_CONTACTS = ("smooth", "exact", "paper")
"""The fixed-step scheme of each contact law that Lyapunov exponents and shooting use."""


def map_scheme(contact: str, epsilon) -> AbstractFixedStep:
    """The fixed-step scheme of `contact` (`MAP_CONTACTS`), from the solver family's one
    table: `FixedRK4` of the smoothed law of width `epsilon`, `LocatedExact`, or
    `PaperRK4`."""
    if contact not in MAP_CONTACTS:
        raise ValueError(
            f"contact = {contact!r} is not allowed: must be one of {', '.join(MAP_CONTACTS)}"
        )
    return scheme_for(SolverConfig(contact=contact, adaptive=False, epsilon=epsilon))


def revolution_map(scheme: AbstractFixedStep, params, omega, steps_per_rev, cfg, n_rev=1):
    """The stroboscopic map y(0) → y(n_rev T) of `scheme` at `steps_per_rev` steps."""
    coeffs = Coefficients.from_params(params)
    return scheme.revolution_map(coeffs, omega, steps_per_rev, cfg, n_rev=n_rev)


def smooth_revolution_map(params, omega, steps_per_rev, epsilon, n_rev=1):
    """The stroboscopic map of fixed-step RK4 of the smoothed law of width `epsilon`."""
    scheme = FixedRK4(SmoothContact(epsilon))
    cfg = _map_config(steps_per_rev, epsilon)
    return revolution_map(scheme, params, omega, steps_per_rev, cfg, n_rev=n_rev)


def _map_config(steps_per_rev, epsilon):
    return SolverConfig(samples_per_rev=steps_per_rev, epsilon=epsilon)


def scheme_lyapunov_exponent(scheme, params, omega, y0, cfg, *, n_rev, n_discard=10):
    """Largest Lyapunov exponent (1/s) of `scheme`'s stroboscopic map at `cfg.steps`
    steps per revolution, from `y0` at t = 0 (traceable)."""
    strobe_map = revolution_map(scheme, params, omega, cfg.steps, cfg)
    per_rev = map_lyapunov_exponent(strobe_map, y0, n_rev, n_discard=n_discard)
    return per_rev * omega / (2 * jnp.pi)


@disk_cached_jit
def _lyapunov_exponent(params, omega, y0, cfg, contact, n_rev, n_discard):
    scheme = map_scheme(contact, cfg.epsilon)
    return scheme_lyapunov_exponent(scheme, params, omega, y0, cfg, n_rev=n_rev,
                                    n_discard=n_discard)  # fmt: skip


def lyapunov_exponent(
    params: RotorParams,
    omega: float | Float[ArrayLike, ""],
    y0: Float[ArrayLike, "8"],
    *,
    n_rev: int = N_LYAPUNOV,
    n_discard: int = 10,
    steps_per_rev: int = SOLVER_DEFAULTS["samples_per_rev"],
    epsilon: float | Float[ArrayLike, ""] = SOLVER_DEFAULTS["epsilon"],
    contact: str = "smooth",
) -> Float[Array, ""]:
    """Largest Lyapunov exponent (1/s) of the stroboscopic map from `y0` at t = 0.

    **Arguments:**

    - `params`: the model (`RotorParams`); `omega`: rotational speed (rad/s), a scalar.
    - `y0`: the starting state, shape (8,) (m, m/s).
    - `n_rev`: revolutions counted, after `n_discard` that align the tangent.
    - `steps_per_rev`: fixed steps per revolution (default 256).
    - `epsilon`: smoothing width (m) of the smoothed law (`"smooth"` only).
    - `contact`: `"smooth"` (fixed RK4 of the smoothed law), `"exact"` (`LocatedExact`:
      the tangent crosses each located contact change, saltation included) or `"paper"`
      (`PaperRK4`, the Eq. (28)–(29) correction at `SolverConfig`'s default tolerance).

    **Returns:** the exponent (1/s), a scalar.

    The tangent is pushed by `jax.jvp` and renormalised every revolution. The finite-time
    error is of order 1/(n_rev T). `omega`, `y0` and `epsilon` become arrays before the jit
    boundary, so new values of them never recompile (new `n_rev`, `n_discard`,
    `steps_per_rev` or `contact` do).
    """
    map_scheme(contact, 1.0)  # refuse an unknown contact before any compute
    cfg = _map_config(steps_per_rev, epsilon)
    omega = as_float(omega)
    y0 = as_float(y0)
    return _lyapunov_exponent(params, omega, y0, cfg, contact, n_rev, n_discard)


# --- full spectrum -------------------------------------------------------------------------


def full_spectrum(
    ts: Float[ArrayLike, " n"], z: Float[ArrayLike, " n"], y: Float[ArrayLike, " n"], omega: float
) -> tuple[Float[np.ndarray, " n"], Float[np.ndarray, " n"]]:
    """Full (two-sided) spectrum of z + i y sampled at equally spaced `ts` (s), Hann window.

    **Arguments:**

    - `ts`: the sample times (s), shape (n,), equally spaced.
    - `z`, `y`: the two displacement components (m), shape (n,) each.
    - `omega`: rotational speed (rad/s), the frequency unit.

    **Returns:** (frequency in multiples of ω, amplitude in m), NumPy arrays of shape (n,),
    ascending in frequency. The mean is removed first. Positive frequencies are forward
    whirl, negative backward whirl; a circular whirl of radius a at kω shows amplitude a at
    k (for a whole number of periods).
    """
    ts = np.asarray(ts)
    signal = np.asarray(z) + 1j * np.asarray(y)
    signal = signal - signal.mean()
    window = np.hanning(signal.size + 1)[:-1]  # periodic Hann: exact for whole periods
    spectrum = np.fft.fftshift(np.fft.fft(signal * window)) / window.sum()
    freq = np.fft.fftshift(np.fft.fftfreq(signal.size, d=ts[1] - ts[0])) * 2 * np.pi / omega
    return freq, np.abs(spectrum)


def disc_spectrum(sol: Solution, *, body: str = "disc"):
    """`full_spectrum` of the disc (or the casing) over a solution's recorded window.

    **Arguments:**

    - `sol`: an unbatched `Solution`.
    - `body`: `"disc"` (z1 + i y1) or `"casing"` (z2 + i y2).

    **Returns:** (frequency in multiples of ω, amplitude in m), as `full_spectrum`.
    """
    i, j = {"disc": (0, 1), "casing": (2, 3)}[body]
    ys = np.asarray(sol.ys)
    return full_spectrum(sol.ts, ys[:, i], ys[:, j], float(sol.omega))


def whirl_direction(freq: ArrayLike, amplitude: ArrayLike) -> str:
    """`"forward"` or `"backward"`: the sign of the largest full-spectrum peak.

    **Arguments:**

    - `freq`, `amplitude`: a full spectrum, shape (n,) each, as `full_spectrum` returns.
    """
    return "forward" if np.asarray(freq)[np.argmax(amplitude)] >= 0 else "backward"


# --- periodic orbits -----------------------------------------------------------------------


class PeriodicOrbit(eqx.Module):
    """A period-n orbit of the stroboscopic map and its stability.

    **Fields:**

    - `y0`: the state at t = 0 (mod nT), shape (8,) (m, m/s).
    - `period`: n, revolutions per period.
    - `multipliers`: the Floquet multipliers, by decreasing modulus, shape (8,).
    - `monodromy`: the Jacobian of the n-revolution map at `y0`, shape (8, 8).
    - `residual`: max |Pⁿ(y0) − y0| (m, m/s).
    - `converged`: whether Newton converged.
    - `status`: `SUCCESS` or `NEWTON_FAILED` (see `STATUS_NAMES`).
    """

    y0: Float[Array, "8"]
    period: int = eqx.field(static=True)
    multipliers: Complex[Array, "8"]
    monodromy: Float[Array, "8 8"]
    residual: Float[Array, ""]
    converged: Bool[Array, ""]
    status: Int[Array, ""]

    @property
    def stable(self) -> Bool[Array, ""]:
        """All multipliers inside the unit circle."""
        return jnp.max(jnp.abs(self.multipliers)) < 1


@disk_cached_jit(loop_kernels=False)
def _find_periodic_orbit(params, omega, y_seed, cfg, contact, period, rtol, atol, max_steps):
    import optimistix as optx  # here, so that the exponents alone do not import it

    strobe_map = revolution_map(map_scheme(contact, cfg.epsilon), params, omega, cfg.steps,
                                cfg, n_rev=period)  # fmt: skip

    def residual_fn(y, _):
        return strobe_map(y) - y

    solution = optx.root_find(
        residual_fn, optx.Newton(rtol=rtol, atol=atol), y_seed, max_steps=max_steps,
        throw=False,
    )  # fmt: skip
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
        status=status_from_optimistix(solution.result),
    )


def find_periodic_orbit(
    params: RotorParams,
    omega: float | Float[ArrayLike, ""],
    y_seed: Float[ArrayLike, "8"],
    *,
    period: int = 1,
    steps_per_rev: int = SOLVER_DEFAULTS["samples_per_rev"],
    epsilon: float | Float[ArrayLike, ""] = SOLVER_DEFAULTS["epsilon"],
    contact: str = "smooth",
    rtol: float | Float[ArrayLike, ""] = 1e-12,
    atol: float | Float[ArrayLike, ""] = 1e-15,
    max_steps: int = 50,
) -> PeriodicOrbit:
    """Shoot for a fixed point of the `period`-revolution stroboscopic map.

    **Arguments:**

    - `params`: the model (`RotorParams`); `omega`: rotational speed (rad/s), a scalar.
    - `y_seed`: the Newton start, shape (8,), e.g. a simulated Poincaré point (m, m/s).
    - `period`: revolutions per period, >= 1.
    - `steps_per_rev`, `epsilon`, `contact`: the map's fixed steps, as `lyapunov_exponent`.
    - `rtol`, `atol`, `max_steps`: Newton's (optimistix) tolerances and iterations.

    **Returns:** a `PeriodicOrbit`; a failed Newton solve is reported in its `status`,
    never raised.

    The monodromy matrix is the map's Jacobian by `jax.jacfwd`; its eigenvalues are the
    Floquet multipliers. Unstable orbits, which simulation never settles on, are found as
    readily as stable ones. Numbers become arrays before the jit boundary.
    """
    map_scheme(contact, 1.0)
    if not (isinstance(period, int) and period >= 1):
        raise ValueError(f"period = {period!r} is not allowed: must be an integer >= 1")
    cfg = _map_config(steps_per_rev, epsilon)
    return _find_periodic_orbit(
        params, as_float(omega), as_float(y_seed), cfg, contact, period, as_float(rtol),
        as_float(atol), max_steps,
    )  # fmt: skip

"""Exact derivatives of the response with respect to parameters (coating hardness, k_s, …).

Two methods:

- `periodic`: shoot for the periodic orbit, then differentiate the periodic-orbit condition
  P(y*; θ) = y* implicitly (the implicit function theorem, one lineax solve), so
  dy*/dθ = (I − ∂P/∂y)⁻¹ ∂P/∂θ. Nothing is propagated through the transient.
- `trajectory`: forward-mode AD (`jax.jacfwd`) through the whole smooth solve from `y0`. Where
  the largest Lyapunov exponent is positive this derivative grows like exp(λt) and means
  nothing, so it is refused: the gradient is NaN and a `ChaoticResponseWarning` is issued.
"""

import warnings
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from ._analysis import lyapunov_exponent
from ._analysis import smooth_revolution_map as _revolution_map
from ._arrays import as_float
from ._classify import N_LYAPUNOV, chaos_threshold, stroboscopic_period
from ._contact import SmoothContact
from ._params import NUMERIC_FIELDS, RotorParams, with_field
from ._program_cache import disk_cached_jit
from ._simulate import check_omega, check_rk4_stability, check_state
from ._solver import SOLVER_DEFAULTS, rk4_stepper, stack_state, unstack_state
from ._vector_field import STATE_NAMES, Coefficients, penetration

RESPONSES = ("mean_amplitude", "max_penetration", "max_normal_force")
"""Scalar responses besides the stroboscopic state components (`STATE_NAMES`)."""

METHODS = ("auto", "periodic", "trajectory")
"""Methods of `sensitivity`; `"auto"` picks `periodic` when the simulated response is periodic."""

#: The solver settings where `sensitivity` has its own defaults (the rest are
#: `SolverConfig`'s): the response is taken over 16 revolutions, by fixed RK4 steps.
SENSITIVITY_DEFAULTS = {"n_record": 16, "steps_per_rev": SOLVER_DEFAULTS["samples_per_rev"]}

#: Default widths of the smooth maxima (log-sum-exp): penetration in m, normal force in N.
SMOOTH_MAX_WIDTH = {"max_penetration": 1e-8, "max_normal_force": 1e-3}


class ChaoticResponseWarning(UserWarning):
    """A trajectory gradient was asked for where the largest Lyapunov exponent is positive."""


class Sensitivity(eqx.Module):
    """A response R and its derivatives dR/dθ for the parameters θ named in `wrt`.

    **Fields:**

    - `response`: the response's name (`RESPONSES` or `STATE_NAMES`).
    - `wrt`: the parameters' names, n_wrt of them.
    - `method`: `"periodic"` or `"trajectory"`, the method used.
    - `value`: R, in the response's units, shape *batch.
    - `parameters`: θ, in each parameter's units, shape (*batch, n_wrt).
    - `gradient`: dR/dθ, shape (*batch, n_wrt); NaN where refused or failed.
    - `period`: revolutions per period of the orbit (0: not periodic).
    - `converged`: the shooting converged (periodic) / the solve stayed finite (trajectory).
    - `max_multiplier`: largest |Floquet multiplier| (NaN for trajectory).
    - `lyapunov`: largest Lyapunov exponent (1/s; NaN where not computed).
    - `state`: the orbit's point at phase 0 (periodic) or the last simulated state
      (trajectory), shape (*batch, 8) (m, m/s).
    """

    response: str = eqx.field(static=True)
    wrt: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)
    value: Float[Array, "*batch"]  # R, in the response's units
    parameters: Float[Array, "*batch n_wrt"]  # θ
    gradient: Float[Array, "*batch n_wrt"]  # dR/dθ
    period: Array  # revolutions per period of the orbit (0: not periodic)
    converged: Bool[Array, "*batch"]  # the shooting converged (periodic) / the solve succeeded
    max_multiplier: Float[Array, "*batch"]  # largest |Floquet multiplier| (NaN for trajectory)
    lyapunov: Float[Array, "*batch"]  # largest Lyapunov exponent, 1/s (NaN where not computed)
    state: Float[Array, "*batch 8"]  # the orbit's point at phase 0 (periodic) or the final state

    @property
    def log_gradient(self) -> Float[Array, "*batch n_wrt"]:
        """d ln R / d ln θ = (θ / R) dR/dθ, dimensionless."""
        return self.parameters * self.gradient / self.value[..., None]

    def as_dict(self) -> dict:
        """Plain Python numbers, for JSON (unbatched results only)."""
        out = {
            "response": self.response,
            "method": self.method,
            "value": float(self.value),
            "period": int(self.period),
            "converged": bool(self.converged),
            "max_multiplier": float(self.max_multiplier),
            "lyapunov": float(self.lyapunov),
        }
        for i, name in enumerate(self.wrt):
            out[name] = float(self.parameters[i])
            out[f"d_{name}"] = float(self.gradient[i])
            out[f"dlog_{name}"] = float(self.log_gradient[i])
        return out


# --- responses -----------------------------------------------------------------------------


def _smooth_max(x, width):
    """width · ln(mean(exp(x / width))): between the mean and the max, the max as width → 0."""
    return width * (jax.nn.logsumexp(x / width) - jnp.log(x.shape[0]))


def response_value(
    samples: Float[Array, "n 8"],
    params: RotorParams,
    response: str,
    *,
    epsilon: ArrayLike = SOLVER_DEFAULTS["epsilon"],
    width: ArrayLike | None = None,
) -> Float[Array, ""]:
    """Response `response` of states `samples` equally spaced over whole revolutions.

    **Arguments:**

    - `samples`: the states, shape (n, 8) (m, m/s); `samples[0]` must be at phase 0 (a
      stroboscopic point).
    - `params`: the model (`RotorParams`).
    - `response`: `mean_amplitude` (mean disc radius δr = √(z1² + y1²) of Eq. (19), m),
      `max_penetration` (m) or `max_normal_force` (N), or a state name (`STATE_NAMES`) for
      that stroboscopic component.
    - `epsilon`: the smoothing width (m) of the contact law of `max_normal_force`.
    - `width`: the width of the smooth maxima (log-sum-exp; m or N; default
      `SMOOTH_MAX_WIDTH`).

    **Returns:** R, a scalar.
    """
    if response in STATE_NAMES:
        return samples[0, STATE_NAMES.index(response)]
    if response == "mean_amplitude":
        return jnp.mean(jnp.hypot(samples[:, 0], samples[:, 1]))
    width = SMOOTH_MAX_WIDTH[response] if width is None else width
    if response == "max_penetration":
        return _smooth_max(jax.vmap(penetration, (0, None))(samples, params.delta0), width)
    coeffs = Coefficients.from_params(params)
    law = SmoothContact(epsilon).law(coeffs.k_h, coeffs.k_c, coeffs.chi)
    normal = law(jax.vmap(penetration, (0, None))(samples, params.delta0))
    return _smooth_max(normal, width)


def _orbit_samples(params, omega, y_start, n_rev, steps_per_rev, epsilon):
    """(states at every RK4 step over `n_rev` revolutions from `y_start` at phase 0, the
    state after them)."""
    step, _ = rk4_stepper(
        Coefficients.from_params(params), omega, SmoothContact(epsilon), steps_per_rev
    )

    def body(y, n):
        return step(n, y), stack_state(y)

    y_end, ys = jax.lax.scan(body, unstack_state(y_start), jnp.arange(n_rev * steps_per_rev))
    return ys, stack_state(y_end)


# --- parameters ----------------------------------------------------------------------------


def _check_wrt(params, wrt):
    wrt = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    if not wrt:
        raise ValueError("wrt is empty: name at least one parameter, e.g. ('E_coating', 'k_s')")
    allowed = ("E_coating", *NUMERIC_FIELDS)
    for name in wrt:
        if name not in allowed:
            raise ValueError(f"wrt = {name!r} is not allowed: must be one of {', '.join(allowed)}")
    if "E_coating" in wrt and np.any(np.asarray(params.E1) != np.asarray(params.E2)):
        raise ValueError(
            f"wrt 'E_coating' needs E1 == E2, got E1 = {np.asarray(params.E1).tolist()} and "
            f"E2 = {np.asarray(params.E2).tolist()} Pa"
        )
    return wrt


def _check_response(response):
    allowed = RESPONSES + STATE_NAMES
    if response not in allowed:
        raise ValueError(
            f"response = {response!r} is not allowed: must be one of {', '.join(allowed)}"
        )


def _get(params, name):
    return params.E1 if name == "E_coating" else getattr(params, name)


def _set(params, wrt, theta):
    for i, name in enumerate(wrt):
        params = with_field(params, name, theta[..., i])
    return params


# --- the two methods, traceable ------------------------------------------------------------


class _Options(eqx.Module):
    wrt: tuple[str, ...] = eqx.field(static=True)
    response: str = eqx.field(static=True)
    period: int = eqx.field(static=True)
    steps_per_rev: int = eqx.field(static=True)
    n_transient: int = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    rtol: Array = eqx.field(converter=as_float)
    atol: Array = eqx.field(converter=as_float)
    epsilon: Array
    width: Array | None


def _stroboscopic_points(params, omega, y0, opts: _Options):
    """Stroboscopic points after n_transient + k revolutions from `y0`, k < n_record: (n, 8)."""
    strobe = _revolution_map(params, omega, opts.steps_per_rev, opts.epsilon)
    y = jax.lax.fori_loop(0, opts.n_transient, lambda _, y: strobe(y), y0)
    return jax.lax.scan(lambda y, _: (strobe(y), y), y, None, length=opts.n_record)[1]


def _window_response(params, omega, y_start, n_rev, opts: _Options):
    """(R over `n_rev` revolutions of RK4 samples from `y_start` at phase 0, the end state)."""
    samples, y_end = _orbit_samples(params, omega, y_start, n_rev, opts.steps_per_rev,
                                    opts.epsilon)  # fmt: skip
    r = response_value(samples, params, opts.response, epsilon=opts.epsilon, width=opts.width)
    return r, y_end


def _periodic_point(params, omega, y_seed, opts: _Options):
    """(R, dR/dθ, θ, y*, converged, max |multiplier|) at the period-`opts.period` orbit.

    Newton shooting for y* = P(y*; θ), then the implicit function theorem:
    dy*/dθ = (I − M)⁻¹ ∂P/∂θ with the monodromy M = ∂P/∂y, one forward-mode Jacobian of P
    in (y, θ); then dR/dθ = ∂R/∂y dy*/dθ + ∂R/∂θ by forward mode over the orbit.
    """
    # Imported here, so that the CLI's parser (it reads SENSITIVITY_DEFAULTS) does not.
    import lineax as lx
    import optimistix as optx

    theta0 = jnp.stack([_get(params, n) for n in opts.wrt])

    def strobe(y, theta):
        p = _set(params, opts.wrt, theta)
        return _revolution_map(p, omega, opts.steps_per_rev, opts.epsilon, n_rev=opts.period)(y)

    solution = optx.root_find(
        lambda y, theta: strobe(y, theta) - y, optx.Newton(rtol=opts.rtol, atol=opts.atol),
        jax.lax.stop_gradient(y_seed), args=theta0, max_steps=opts.max_steps, throw=False,
    )  # fmt: skip
    y_star = jax.lax.stop_gradient(solution.value)
    monodromy, strobe_theta = jax.jacfwd(strobe, argnums=(0, 1))(y_star, theta0)
    shifted = lx.MatrixLinearOperator(jnp.eye(8) - monodromy)
    dy_dtheta = jax.vmap(
        lambda b: lx.linear_solve(shifted, b, throw=False).value, in_axes=1, out_axes=1
    )(strobe_theta)

    def response(y, theta):
        return _window_response(_set(params, opts.wrt, theta), omega, y, opts.period, opts)[0]

    def directional(tangent):
        return jax.jvp(response, (y_star, theta0), tangent)

    r, gradient = jax.vmap(directional, out_axes=(None, 0))((dy_dtheta.T, jnp.eye(theta0.size)))
    residual = jnp.max(jnp.abs(strobe(y_star, theta0) - y_star))
    scale = opts.atol + opts.rtol * jnp.max(jnp.abs(y_star))
    converged = (solution.result == optx.RESULTS.successful) & (residual <= 1e3 * scale)
    max_multiplier = jnp.max(jnp.abs(jnp.linalg.eigvals(monodromy)))
    return r, gradient, theta0, y_star, converged, max_multiplier


def _trajectory_point(params, omega, y0, opts: _Options):
    """(R, dR/dθ, θ, y_final, finite) through the smooth solve from `y0`, forward mode.

    R is over the `n_record` revolutions after `n_transient`. With a handful of parameters,
    forward mode (one tangent each) is cheaper than a backward pass and stores nothing.
    """
    theta0 = jnp.stack([_get(params, n) for n in opts.wrt])

    def value(theta):
        p = _set(params, opts.wrt, theta)
        strobe = _revolution_map(p, omega, opts.steps_per_rev, opts.epsilon)
        y = jax.lax.fori_loop(0, opts.n_transient, lambda _, y: strobe(y), y0)
        r, y_final = _window_response(p, omega, y, opts.n_record, opts)
        return r, (r, y_final)

    gradient, (r, y_final) = jax.jacfwd(value, has_aux=True)(theta0)
    return r, gradient, theta0, y_final, jnp.all(jnp.isfinite(y_final))


# Kept on disk by the command line (`rotorjax._program_cache`) where they can be.
_periodic_jit = disk_cached_jit(_periodic_point, loop_kernels=False)
_trajectory_jit = disk_cached_jit(_trajectory_point)
_stroboscopic_jit = disk_cached_jit(_stroboscopic_points)
_window_response_jit = disk_cached_jit(_window_response)
_period_jit = disk_cached_jit(stroboscopic_period)


# --- public API ----------------------------------------------------------------------------


def sensitivity(
    params: RotorParams,
    omega: float,
    *,
    response: str = "mean_amplitude",
    wrt: Sequence[str] = ("E_coating", "k_s"),
    method: str = "auto",
    y0: Float[ArrayLike, "8"] | None = None,
    period: int | None = None,
    n_transient: int = SOLVER_DEFAULTS["n_transient"],
    n_record: int = SENSITIVITY_DEFAULTS["n_record"],
    steps_per_rev: int = SENSITIVITY_DEFAULTS["steps_per_rev"],
    epsilon: float = SOLVER_DEFAULTS["epsilon"],
    width: float | None = None,
    n_lyapunov: int = N_LYAPUNOV,
    rtol: float = 1e-12,
    atol: float = 1e-15,
    max_steps: int = 50,
) -> Sensitivity:
    """Response `response` at speed `omega` (rad/s) and its exact derivatives w.r.t. `wrt`.

    **Arguments:**

    - `params`: the model (`RotorParams`); `omega`: rotational speed (rad/s), a scalar.
    - `response`: one of `RESPONSES` or a state name (see `response_value`).
    - `wrt`: `RotorParams` numeric fields, or `"E_coating"` for E1 = E2 (Pa).
    - `method`: see below.
    - `y0`: the starting state, shape (8,) (m, m/s); default rest.
    - `period`: the orbit's revolutions (`"periodic"`; default: the detected period, else 1).
    - `n_transient`, `n_record`: revolutions simulated before and in the window
      (`n_record` >= 2).
    - `steps_per_rev`: fixed RK4 steps per revolution.
    - `epsilon`: the smoothing width (m) of the contact law, used throughout.
    - `width`: the smooth maxima's width (see `response_value`).
    - `n_lyapunov`: revolutions of the chaos test (`"trajectory"`).
    - `rtol`, `atol`, `max_steps`: the Newton shooting's tolerances and steps.

    **Returns:** a `Sensitivity`.

    The motion is first simulated from `y0` by fixed-step RK4 of the smoothed law for
    `n_transient` + `n_record` revolutions (a `RuntimeError` if it diverges). `method`:

    - `"periodic"`: Newton shooting from the last stroboscopic point for a fixed point of
      the `period`-revolution map, then the implicit function theorem. R is taken over one
      period of the orbit. Warns if the shooting fails (NaN gradient) or finds an unstable
      orbit (not what a simulation would show).
    - `"trajectory"`: forward mode (`jax.jacfwd`) through the smooth solve from `y0`; R over
      the `n_record` recorded revolutions. If the Lyapunov exponent exceeds
      `chaos_threshold` the response is chaotic: a `ChaoticResponseWarning` is issued and
      the gradient is NaN (the value is still returned).
    - `"auto"` (default): `periodic` where the simulated response is periodic, else
      `trajectory`.
    """
    wrt = _check_wrt(params, wrt)
    _check_response(response)
    if method not in METHODS:
        raise ValueError(f"method = {method!r} is not allowed: must be one of {METHODS}")
    if period is not None and period < 1:
        raise ValueError(f"period = {period} is not allowed: must be >= 1")
    if n_record < 2:
        raise ValueError(f"n_record = {n_record} is not allowed: must be >= 2")
    omega = check_omega(omega)
    check_rk4_stability(params, omega, steps_per_rev)
    y0 = check_state(y0)
    eps = as_float(epsilon)
    width = None if width is None else as_float(width)

    transient = _Options((), "", 0, steps_per_rev, n_transient, n_record, 0, 0.0, 0.0, eps, None)
    poincare = _stroboscopic_jit(params, omega, y0, transient)
    if not np.all(np.isfinite(np.asarray(poincare))):
        raise RuntimeError(f"the solve from y0 diverged at omega = {float(omega)} rad/s")
    detected = int(_period_jit(poincare))
    y_last = poincare[-1]
    if method == "auto":
        method = "periodic" if detected else "trajectory"
    nan = jnp.asarray(jnp.nan)

    if method == "periodic":
        # The transient lengths play no part here; 0 keeps one compiled shooting function.
        opts = _Options(wrt, response, period or detected or 1, steps_per_rev, 0, 0, max_steps,
                        rtol, atol, eps, width)  # fmt: skip
        r, gradient, theta, y_star, converged, max_multiplier = _periodic_jit(
            params, omega, y_last, opts
        )
        if not converged:
            warnings.warn(
                f"no period-{opts.period} orbit found at omega = {float(omega)} rad/s from the "
                "simulated state: the gradient is NaN",
                RuntimeWarning,
                stacklevel=2,
            )
            gradient = jnp.full_like(gradient, jnp.nan)
        elif max_multiplier >= 1:
            warnings.warn(
                f"the period-{opts.period} orbit at omega = {float(omega)} rad/s is unstable "
                f"(largest |Floquet multiplier| {float(max_multiplier):.4g}): a simulation "
                "would not settle on it",
                RuntimeWarning,
                stacklevel=2,
            )
        return Sensitivity(
            response, wrt, "periodic", r, theta, gradient, jnp.asarray(opts.period), converged,
            max_multiplier, nan, y_star,
        )  # fmt: skip

    opts = _Options(wrt, response, 0, steps_per_rev, n_transient, n_record, max_steps, rtol,
                    atol, eps, width)  # fmt: skip
    lam = lyapunov_exponent(params, omega, y_last, n_rev=n_lyapunov,
                            steps_per_rev=steps_per_rev, epsilon=eps)  # fmt: skip
    if lam > chaos_threshold(omega, n_lyapunov):
        warnings.warn(
            f"the response at omega = {float(omega)} rad/s is chaotic (Lyapunov exponent "
            f"{float(lam):.4g} 1/s > 0): a trajectory gradient grows like exp(λt) and means "
            "nothing, so the gradient returned is NaN",
            ChaoticResponseWarning,
            stacklevel=2,
        )
        theta = jnp.stack([_get(params, n) for n in wrt])
        r = _window_response_jit(params, omega, poincare[0], n_record, opts)[0]
        return Sensitivity(
            response, wrt, "trajectory", r, theta, jnp.full(len(wrt), jnp.nan),
            jnp.asarray(detected), jnp.asarray(True), nan, lam, y_last,
        )  # fmt: skip
    r, gradient, theta, y_end, ok = _trajectory_jit(params, omega, y0, opts)
    return Sensitivity(response, wrt, "trajectory", r, theta, gradient, jnp.asarray(detected),
                       ok, nan, lam, y_end)  # fmt: skip

"""`simulate`: one trajectory of Eq. (26) by the scheme its `SolverConfig` names."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from ._arrays import as_float
from ._limits import UNCHECKED
from ._params import RotorParams
from ._program_cache import disk_cached_jit
from ._solution import NONFINITE, SUCCESS, Solution
from ._solver import SOLVER_DEFAULTS, ContactMode, SolverConfig, scheme_for
from ._vector_field import Coefficients

#: |λ dt| below which fixed-step RK4 is stable for the stiffest mode (the bound is 2.78).
RK4_STABLE_STEP = 2.5

_D = SOLVER_DEFAULTS


def run_simulation(params: RotorParams, omega, y0, cfg: SolverConfig) -> Solution:
    """The solve itself, traceable, with a resolved `cfg` and no checks."""
    coeffs = Coefficients.from_params(params)
    scheme = scheme_for(cfg)
    start, window = scheme.run(coeffs, omega, y0, cfg)
    stats = window.stats
    normal = scheme.normal_force_law(coeffs).unbranched(stats.max_p)
    # The end state too: a state that turns non-finite stays so, and the samples alone miss
    # what happens after the last of them.
    finite = jnp.all(jnp.isfinite(window.ys)) & jnp.all(jnp.isfinite(window.y_final))
    status = jnp.where(finite | (stats.status != SUCCESS), stats.status, NONFINITE)
    return Solution(
        omega=jnp.asarray(omega, dtype=float),
        ts=window.ts,
        ys=window.ys,
        poincare=window.ys[:: cfg.samples_per_rev],
        transient_poincare=start.strobes,
        y_final=window.y_final,
        contact_fraction=window.contact_fraction,
        max_penetration=stats.max_p,
        max_normal_force=normal,
        max_deflection=jnp.sqrt(stats.max_r2),
        n_contact_changes=stats.changes,
        first_contact_time=stats.first_contact,
        n_solves=stats.n_solves,
        status=status,
        violations=jnp.asarray(UNCHECKED),  # checked on the host, after the solve
    )


_simulate = disk_cached_jit(run_simulation)


def strobe_config(cfg: SolverConfig) -> SolverConfig:
    """`cfg`, resolved, recording one sample a revolution where that leaves the solve and
    its statistics unchanged: fixed steps, at the same `steps_per_rev` (an adaptive solve
    stops at every sample, so there the samples set the steps). For callers that keep only
    the stroboscopic samples: the recorded window then takes 1/`samples_per_rev` of the
    memory."""
    cfg = cfg.resolved()  # steps_per_rev fixed before samples_per_rev changes
    return cfg if cfg.is_adaptive else dataclasses.replace(cfg, samples_per_rev=1)


def min_steps_per_rev(params: RotorParams, omega: ArrayLike) -> int:
    """Fewest fixed RK4 steps per revolution that keep the stiffest mode, the casing on its
    support and the contact, √((k_s + k_c)/m2), inside RK4's stability region."""
    stiffest = np.max(
        np.sqrt((np.asarray(params.k_s) + np.asarray(params.k_c)) / np.asarray(params.m2))
    )
    return int(np.ceil(2 * np.pi * stiffest / (RK4_STABLE_STEP * np.min(np.asarray(omega)))))


def check_rk4_stability(params: RotorParams, omega: ArrayLike, steps_per_rev: int | None):
    """Refuse fixed-step RK4 at `steps_per_rev` (None: nothing to check) where the
    stiffest mode of `params` at the lowest `omega` is outside its stability region."""
    leaves = (omega, params.k_s, params.k_c, params.m2)
    if steps_per_rev is None or any(isinstance(x, jax.core.Tracer) for x in leaves):
        return
    needed = min_steps_per_rev(params, omega)
    if steps_per_rev < needed:
        omega_min, k_s_max = np.min(np.asarray(omega)), np.max(np.asarray(params.k_s))
        raise ValueError(
            f"steps_per_rev = {steps_per_rev} is too few for fixed-step RK4 at omega = "
            f"{omega_min:g} rad/s with k_s = {k_s_max:g} N/m: must be >= {needed} "
            "(or use adaptive=True / contact='exact')"
        )


def check_omega(omega) -> jax.Array:
    """`omega` as a float array, refused unless > 0 (rad/s)."""
    if isinstance(omega, jax.core.Tracer):
        return jnp.asarray(omega, dtype=float)
    omega = np.asarray(omega, dtype=float)  # checked on the host: no device program
    if not np.all(omega > 0):
        raise ValueError(f"omega = {omega.tolist()!r} is not allowed: must be > 0 rad/s")
    return jax.device_put(omega)


def check_state(y0, name="y0") -> jax.Array:
    """A starting state (…, 8) as a float array (default: rest)."""
    y0 = as_float(np.zeros(8) if y0 is None else y0)
    if y0.shape[-1:] != (8,):
        raise ValueError(
            f"{name} has shape {y0.shape}: must end in 8 (the state of rotorjax.STATE_NAMES)"
        )
    return y0


def simulate_config(params: RotorParams, omega, y0, cfg: SolverConfig) -> Solution:
    """`simulate` with its settings as a `SolverConfig`, checked before any compute."""
    cfg = cfg.resolved()
    omega = check_omega(omega)
    check_rk4_stability(params, omega, cfg.fixed_rk4_steps)
    sol = _simulate(params, omega, check_state(y0), cfg)
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(sol)):
        return sol  # traced: `violations` stays UNCHECKED (Solution.check_limits)
    return sol.check_limits(params)


def simulate(
    params: RotorParams,
    omega: float | Float[ArrayLike, ""],
    *,
    y0: Float[ArrayLike, "8"] | None = None,
    n_transient: int = _D["n_transient"],
    n_record: int = _D["n_record"],
    samples_per_rev: int = _D["samples_per_rev"],
    steps_per_rev: int | None = _D["steps_per_rev"],
    contact: ContactMode = _D["contact"],
    adaptive: bool | None = _D["adaptive"],
    epsilon: float | Float[ArrayLike, ""] = _D["epsilon"],
    rtol: float | Float[ArrayLike, ""] = _D["rtol"],
    atol: float | Float[ArrayLike, ""] = _D["atol"],
    root_tol: float | Float[ArrayLike, ""] = _D["root_tol"],
    paper_tolerance: float | Float[ArrayLike, ""] = _D["paper_tolerance"],
    max_steps: int | None = _D["max_steps"],
    max_events: int = _D["max_events"],
    paper_max_iter: int = _D["paper_max_iter"],
) -> Solution:
    """Simulate Eq. (26) at rotational speed `omega` from `y0`.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `omega`: rotational speed (rad/s), > 0.
    - `y0`: the state at t = 0, shape (8,), ordered as `STATE_NAMES` (m, m/s); default rest.
    - `n_transient`, `n_record`: revolutions of T = 2π/ω before and in the recorded window.
    - `samples_per_rev`: samples per recorded revolution.
    - `steps_per_rev`: fixed RK4 steps per revolution (default `samples_per_rev`); a
      multiple of `samples_per_rev`.
    - `contact`: the contact treatment:
        - `"smooth"`: the smoothed law of width `epsilon` (m), by fixed-step RK4, or by
          Tsit5 with PID control (`adaptive=True`; `rtol`, `atol`, `max_steps` in all,
          default 1000 per revolution);
        - `"exact"`: Eq. (20) as written, every contact onset and loss located. By default
          (`adaptive=None` or `True`) Dopri8 steps with PID control (diffrax) from start to
          end, each change located to `root_tol` (s) on the step that crosses it, where the
          next step starts; at most `max_events` − 1 changes and `max_steps` (default 4096)
          steps per interval (a sample interval, or a 16th of a revolution). With
          `adaptive=False`, `steps_per_rev` fixed RK4 steps per revolution, each step that
          changes contact split at the crossing (4th order; much faster under `vmap`);
        - `"paper"`: fixed-step RK4 of the exact law with the Eq. (28)–(29) correction,
          tolerance `paper_tolerance` (m), at most `paper_max_iter` corrections a step;
        - `"smooth_then_exact"`: the transient smooth by fixed RK4, the recorded window
          exact (event-located or located fixed steps, as for `"exact"`).
    - `adaptive`: None (the mode's default), True or False.

    **Returns:** a `Solution`. Works under `jax.vmap` over `omega`, `y0` and any field of
    `params`; failures are reported in `Solution.status`, never raised. The validity
    limits (`params.limits`) are checked on the host after the solve (`Solution.violations`,
    `Solution.valid`; under a JAX transformation, unchecked until `check_limits`). Every
    default is `SolverConfig`'s.
    """
    cfg = SolverConfig(
        n_transient=n_transient, n_record=n_record, samples_per_rev=samples_per_rev,
        steps_per_rev=steps_per_rev, contact=contact, adaptive=adaptive, max_steps=max_steps,
        max_events=max_events, paper_max_iter=paper_max_iter, epsilon=epsilon, rtol=rtol,
        atol=atol, root_tol=root_tol, paper_tolerance=paper_tolerance,
    )  # fmt: skip
    return simulate_config(params, omega, y0, cfg)

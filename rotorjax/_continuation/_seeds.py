"""Per-point seeds for grids of periodic orbits, by continuation from one seed orbit: first
along the grid's second axis at the seed speed, then along ω from every point of that line.

Every branch of a step is one lane of one vmapped `lax.while_loop` (the lanes run in
lockstep): one compiled program a step, whatever the grid's size.
"""

import warnings
from collections.abc import Mapping

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import ArrayLike, Float

from .._arrays import as_float
from .._contact import DEFAULT_EPSILON
from .._grid import check_axes
from .._params import NUMERIC_FIELDS, RotorParams, with_field
from .._program_cache import disk_cached_jit
from .._simulate import check_omega, check_state
from .._variables import AXIS_UNITS
from .._vector_field import STATE_NAMES
from ._arclength import continue_branch
from ._branch import _transient
from ._rotor import MapArgs, PeriodicOrbitResidual

#: The axes besides `omega` that `continuation_seeds` continues along.
SEED_AXES = ("E_coating", *NUMERIC_FIELDS)

# The engine's settings of `continuation`, bar `ds_max` and `max_points`.
_DS, _DS_MIN, _RTOL, _ATOL, _MAX_NEWTON = 5e-3, 1e-7, 1e-9, 1e-12, 8


def continuation_seeds(
    params: RotorParams,
    axes: Mapping[str, ArrayLike],
    *,
    omega: float,
    y_seed: Float[ArrayLike, "8"] | None = None,
    period: int = 1,
    steps_per_rev: int = 128,
    epsilon: float = DEFAULT_EPSILON,
    n_transient: int = 200,
    ds_max: float = 0.1,
    max_points: int = 400,
) -> xr.DataArray:
    """States on the period-`period` orbit at every point of a grid, continued from the
    orbit at speed `omega` and the model's own value of the other axis.

    **Arguments:**

    - `params`: the model (`RotorParams`, unbatched).
    - `axes`: `{"omega": [...]}` (rad/s) or `{"omega": [...], X: [...]}`, X `"E_coating"`
      (Pa, E1 = E2; the seed's value is `params.E1`) or a numeric `RotorParams` field.
    - `omega`: the seed orbit's speed (rad/s).
    - `y_seed`: a state on or near the seed orbit, shape (8,) (m, m/s). None: the state
      after `n_transient` periods of the map from rest.
    - `period`, `steps_per_rev`, `epsilon`: the map, as `continuation` (smoothed law).
    - `ds_max`, `max_points`: each branch's largest arclength step (scaled units, as
      `continuation`) and most points.

    **Returns:** an `xarray.DataArray` of dims (*axes in the given order, `state`) (m, m/s):
    the seed orbit continued in X at `omega` to both ends of the X axis, then from each
    grid X in ω to both ends of the ω axis, interpolated linearly at the grid values on the
    first segment from the start that reaches them (past a fold, the first passage only).
    NaN where no branch reaches (it ended, or its start did not converge).
    """
    names, x_name, values, omega0, x0 = _check(params, axes, omega, period, steps_per_rev)
    settings = (as_float(ds_max), max_points)
    omega_residual = PeriodicOrbitResidual("omega", period, steps_per_rev, "smooth")
    x_grid = values[x_name] if x_name else np.asarray([np.nan])
    x_stops = _stops(x0, x_grid) if x_name else []
    omega_stops = _stops(omega0, values["omega"]) or [2 * omega0]  # [2 ω0]: the start only
    # (a) along X at ω = omega, towards both ends: a state at each grid X.
    if x_stops:
        x_residual = PeriodicOrbitResidual(x_name, period, steps_per_rev, "smooth")
        lanes = _lanes(params, x_name, x_name, [x0], x0, x_stops, omega0, epsilon)
        y0 = _seed(x_residual, lanes, y_seed, n_transient)
        line = _branch_states(x_residual, lanes, y0[None], x0, x_stops, x_grid, settings)[0]
    # (b) along ω from each (omega, X_j), towards both ends: every X_j in one call.
    lanes = _lanes(params, "omega", x_name, x_grid, omega0, omega_stops, omega0, epsilon)
    if not x_stops:  # no X axis, or every grid X is the seed's own: the seed itself
        line = np.broadcast_to(_seed(omega_residual, lanes, y_seed, n_transient), (x_grid.size, 8))
    # (X, ω, state):
    states = _branch_states(omega_residual, lanes, line, omega0, omega_stops, values["omega"],
                            settings)  # fmt: skip
    if np.all(np.isnan(states)):
        warnings.warn(f"no orbit continued from the seed at omega = {omega0:g} rad/s: every "
                      "seed is NaN (pass a y_seed on the orbit, or more n_transient)",
                      RuntimeWarning, stacklevel=2)  # fmt: skip
    order = ["omega", x_name] if x_name else ["omega"]
    states = np.swapaxes(states, 0, 1) if x_name else states[0]
    coords = {n: (n, values[n], {"units": AXIS_UNITS.get(n, "")}) for n in names}
    attrs = {"units": "m, m/s", "omega_seed_rad_s": omega0, "period": period,
             "steps_per_rev": steps_per_rev, "epsilon_m": float(epsilon)}  # fmt: skip
    seeds = xr.DataArray(states, dims=[*order, "state"], name="seed", attrs=attrs,
                         coords={**coords, "state": list(STATE_NAMES)})  # fmt: skip
    return seeds.transpose(*names, "state")


def _check(params, axes, omega, period, steps_per_rev):
    """Refuse bad input before any compute; (names, X or None, checked axes, ω0, X0)."""
    names = list(axes)
    allowed = f"'omega' and at most one of 'E_coating' or a numeric RotorParams field " \
              f"({', '.join(NUMERIC_FIELDS)})"  # fmt: skip
    if "omega" not in names or len(names) > 2:
        raise ValueError(f"axes {names} are not allowed: must be {allowed}")
    x_name = next((n for n in names if n != "omega"), None)
    if x_name is not None and x_name not in SEED_AXES:
        raise ValueError(f"axis {x_name!r} is not allowed: axes must be {allowed}")
    if not (isinstance(period, int) and not isinstance(period, bool) and period >= 1):
        raise ValueError(f"period = {period!r} is not allowed: must be an integer >= 1")
    if omega is None or np.ndim(omega) != 0:
        raise ValueError(f"omega = {omega!r} is not allowed: must be the seed's speed (rad/s)")
    omega0 = float(check_omega(omega))
    x0 = None
    if x_name is not None:
        x0 = np.asarray(params.E1 if x_name == "E_coating" else getattr(params, x_name))
        if x0.ndim != 0:
            raise ValueError(f"params.{x_name} has shape {x0.shape}: must be unbatched")
        x0 = float(x0)
    checked = check_axes(params, axes, rk4_steps=steps_per_rev)
    check_axes(params, {"omega": [omega0]}, rk4_steps=steps_per_rev)  # the seed's own speed
    return names, x_name, checked, omega0, x0


def _stops(start, grid_values):
    """The ends of `grid_values` beyond `start` (rad/s or X's units), lower first."""
    low, high = float(grid_values.min()), float(grid_values.max())
    return [end for end, beyond in ((low, low < start), (high, high > start)) if beyond]


def _lanes(params, param, x_name, xs, start, stops, omega0, epsilon) -> MapArgs:
    """The `MapArgs` of a step's branches in `param`, as `continuation` builds them, every
    leaf batched: lane (j, d) at X = `xs[j]` (if `x_name`), from `start` towards `stops[d]`."""
    shape = (len(xs) * len(stops),)
    full = lambda x: jnp.broadcast_to(as_float(x), shape)  # noqa: E731
    batched = jax.tree.map(full, params)
    if x_name:
        batched = with_field(batched, x_name, full(np.repeat(xs, len(stops))))
    stop = np.tile(stops, len(xs))
    omega_scale = np.maximum(abs(start), np.abs(stop)) if param == "omega" else full(omega0)
    delta0 = float(params.delta0)
    y_scale = delta0 * jnp.stack([jnp.ones(shape)] * 4 + [full(omega_scale)] * 4, axis=-1)
    return MapArgs(batched, full(omega0), full(epsilon), full(start), full(stop), y_scale)


def _seed(residual, lanes, y_seed, n_transient):
    """The seed state (m, m/s): `y_seed`, or `n_transient` periods of the map from rest."""
    if y_seed is not None:
        return np.asarray(check_state(y_seed, "y_seed"))
    args = jax.tree.map(lambda x: x[0], lanes)
    u = _transient(residual, args, check_state(None), jnp.asarray(n_transient))
    return np.asarray(args.unscale(u)[0])


def _branch_states(residual, lanes, ys, start, stops, grid_values, settings):
    """Continue from each state `ys[j]` (m, m/s) towards every end in `stops` (`lanes`, one
    vmapped call); then the states at `grid_values`, each from the branch on its side of
    `start` (at `start`, the first), shape (rows, Q, 8)."""
    u0 = jax.vmap(MapArgs.scale)(lanes, jnp.repeat(jnp.asarray(ys), len(stops), axis=0),
                                 lanes.start)  # fmt: skip
    branch = _branches(residual, lanes, u0, *settings)
    us, n_points = np.array(branch.u), np.asarray(branch.n_points)
    us[:, 0, -1] = 0.0  # the start is corrected at fixed λ = 0 (an LU's round-off)
    stop = np.asarray(lanes.stop)
    lam = (grid_values[None, :] - start) / (stop[:, None] - start)  # (lanes, Q)
    scaled = _interpolate(us, n_points, lam) * np.asarray(lanes.y_scale)[:, None, :]
    states = scaled.reshape(len(ys), len(stops), grid_values.size, 8)
    low, high = stops.index(min(stops)), stops.index(max(stops))
    side = np.where(grid_values < start, low, np.where(grid_values > start, high, 0))
    return states[:, side, np.arange(grid_values.size)]


class _OrbitOnly(eqx.Module):
    """`residual` without its orbit features: the branches keep none (they are not used)."""

    residual: PeriodicOrbitResidual

    def __call__(self, u, args: MapArgs):
        return self.residual(u, args)


@disk_cached_jit
def _branches(residual, args, u0, ds_max, max_points):
    """`continue_branch` of `_OrbitOnly(residual)` from every row of `u0` with its lane of
    `args` (every leaf stacked: one program serves any X with as many lanes), vmapped."""

    def one(args, u0):
        return continue_branch(_OrbitOnly(residual), u0, 1.0, 1.0, args=args, ds=_DS,
                               ds_min=_DS_MIN, ds_max=ds_max, max_points=max_points,
                               rtol=_RTOL, atol=_ATOL, max_newton=_MAX_NEWTON)  # fmt: skip

    return eqx.filter_vmap(one)(args, u0)


def _interpolate(us, n_points, lam):
    """Linear interpolation of branch points `us` (lanes, points, n + 1) at parameters `lam`
    (lanes, Q) on each lane's first bracketing segment among its `n_points`; NaN where none.
    **Returns:** the scaled states, shape (lanes, Q, n)."""
    lanes, points = us.shape[:2]
    k = np.arange(max(points - 1, 1))  # segment k: points k and k + 1
    n = n_points[:, None]
    valid = (k < n - 1) | ((k == 0) & (n == 1))  # one point: the start's zero-length segment
    hi = np.minimum(k + 1, np.maximum(n - 1, 0))
    rows = np.arange(lanes)[:, None]
    lam_a, lam_b = us[rows, k, -1], us[rows, hi, -1]
    q = lam[:, None, :]
    inside = (
        valid[..., None]
        & (np.minimum(lam_a, lam_b)[..., None] <= q)
        & (q <= np.maximum(lam_a, lam_b)[..., None])
    )
    first = np.argmax(inside, axis=1)  # (lanes, Q)
    a, b = us[rows, first], us[rows, hi[rows, first]]
    span = b[..., -1] - a[..., -1]
    with np.errstate(invalid="ignore", divide="ignore"):
        fraction = np.where(span == 0, 0.0, (lam - a[..., -1]) / span)
    out = a[..., :-1] + fraction[..., None] * (b[..., :-1] - a[..., :-1])
    return np.where(inside.any(axis=1)[..., None], out, np.nan)

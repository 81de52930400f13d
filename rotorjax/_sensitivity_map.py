"""Sensitivity maps: the `periodic` sensitivities over a Cartesian grid, in chunks."""

from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import ArrayLike, Float

from ._arrays import as_float
from ._batching import map_in_chunks, point_function
from ._classify import stroboscopic_period
from ._grid import check_axes
from ._params import RotorParams, with_field
from ._sensitivity import (
    SENSITIVITY_DEFAULTS,
    _check_response,
    _check_wrt,
    _Options,
    _periodic_point,
    _stroboscopic_points,
)
from ._simulate import check_state
from ._solver import SOLVER_DEFAULTS


def sensitivity_map(
    params: RotorParams,
    axes: Mapping[str, ArrayLike],
    *,
    response: str = "mean_amplitude",
    wrt: Sequence[str] = ("E_coating", "k_s"),
    y0: Float[ArrayLike, "*grid 8"] | None = None,
    period: int = 1,
    n_transient: int = SOLVER_DEFAULTS["n_transient"],
    n_record: int = SENSITIVITY_DEFAULTS["n_record"],
    steps_per_rev: int = SENSITIVITY_DEFAULTS["steps_per_rev"],
    epsilon: float = SOLVER_DEFAULTS["epsilon"],
    width: float | None = None,
    rtol: float = 1e-12,
    atol: float = 1e-15,
    max_steps: int = 50,
    chunk_size: int | None = None,
) -> xr.Dataset:
    """`periodic` sensitivities over the Cartesian grid `axes` (as in `rotorjax.grid`), vmapped.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `axes`: names to 1-D values, as `rotorjax.grid` (`omega` in rad/s required).
    - `y0`: the states (m, m/s) to start from: one, shape (8,) (default rest), or one a
      point, shape (*grid, 8) in the axes' order (e.g. `continuation_seeds`; a DataArray
      with the axes' dims and `state` is aligned by name). NaN seeds fail their points only.
    - `response`, `wrt`, `n_transient`, `n_record`, `steps_per_rev`, `epsilon`, `width`,
      `rtol`, `atol`, `max_steps`: as `sensitivity`.
    - `period`: the orbit's revolutions, the same at every point.
    - `chunk_size`: the most points per device and call: of the simulations, sharded over
      every local device (default 256), and of the shooting, on one (default 64).

    **Returns:** an `xarray.Dataset` with one dimension per axis: `value`, `d_<name>` and
    `dlog_<name>` for each name in `wrt`, `converged`, `max_multiplier`, `stable` and
    `settled` (the simulation itself had reached the orbit: its stroboscopic samples repeat
    with the period).

    Each point is simulated from its `y0` for `n_transient` + `n_record` revolutions (for
    `settled`), and shot for a period-`period` orbit: from its last stroboscopic point with
    one `y0`, from its own seed with per-point seeds (an unstable orbit is found there, where
    the simulation drifts off it). Where the shooting fails the derivatives are NaN; other
    points are unaffected.
    """
    wrt = _check_wrt(params, wrt)
    _check_response(response)
    if period < 1:
        raise ValueError(f"period = {period} is not allowed: must be >= 1")
    checked = check_axes(params, axes, rk4_steps=steps_per_rev)
    names = list(checked)
    shape = tuple(len(checked[n]) for n in names)
    y0 = _check_seeds(y0, names, shape, checked)
    from_seed = y0.ndim > 1  # per-point seeds: each point shoots from its own
    mesh = dict(zip(names, np.meshgrid(*checked.values(), indexing="ij"), strict=True))
    omegas = jnp.asarray(mesh.pop("omega").reshape(-1))
    # Every leaf is batched, whatever the axes: grids of one size share one compiled function.
    batched = jax.tree.map(lambda x: jnp.broadcast_to(x, omegas.shape), params)
    for name, values in mesh.items():
        batched = with_field(batched, name, jnp.asarray(values.reshape(-1)))
    opts = _Options(wrt, response, period, steps_per_rev, n_transient, n_record, max_steps,
                    rtol, atol, as_float(epsilon),
                    None if width is None else as_float(width))  # fmt: skip
    # One state a point: one seed and per-point seeds share the compiled programs.
    seeds = np.broadcast_to(np.asarray(y0), (*shape, 8)).reshape(-1, 8)
    # Two programs, as `sensitivity`'s: the simulations sharded over every device, their
    # loops single kernels; then the shooting, which (optimistix) does not trace under
    # shard_map, on one device, its loops XLA's thunks, which compile in less time.
    last, settled = map_in_chunks(point_function(_map_simulation), opts,
                                  (batched, omegas, seeds), chunk_size=chunk_size)  # fmt: skip
    starts = seeds if from_seed else last
    out = map_in_chunks(point_function(_map_shooting), opts, (batched, omegas, starts),
                        chunk_size=chunk_size, shard=False, loop_kernels=False)  # fmt: skip
    r, gradient, theta, converged, max_multiplier = out
    grid_shape = lambda x: x.reshape(shape + x.shape[1:])  # noqa: E731
    data = {
        "value": (names, grid_shape(r)),
        "converged": (names, grid_shape(converged)),
        "max_multiplier": (names, grid_shape(max_multiplier)),
        "stable": (names, grid_shape(converged & (max_multiplier < 1))),
        "settled": (names, grid_shape(settled)),
    }
    log_gradient = theta * gradient / r[:, None]
    for i, name in enumerate(wrt):
        data[f"d_{name}"] = (names, grid_shape(gradient[:, i]))
        data[f"dlog_{name}"] = (names, grid_shape(log_gradient[:, i]), {"units": "1"})
    ds = xr.Dataset(data, coords={n: checked[n] for n in names})
    ds.attrs.update(response=response, wrt=",".join(wrt), period=period, method="periodic")
    return ds


def _check_seeds(y0, names, shape, checked):
    """`y0` as an array of shape (8,) or (*shape, 8), refused otherwise (before compute)."""
    if isinstance(y0, xr.DataArray) and set(y0.dims) == {*names, "state"}:
        for name in names:
            if name in y0.coords and not np.array_equal(y0[name].values, checked[name]):
                raise ValueError(f"y0's {name!r} coordinate {y0[name].values.tolist()} is not "
                                 f"the grid's {checked[name].tolist()}")  # fmt: skip
        y0 = y0.transpose(*names, "state").values
    y0 = check_state(y0)
    if y0.shape not in ((8,), (*shape, 8)):
        raise ValueError(f"y0 has shape {y0.shape}: must be (8,) or the grid's {(*shape, 8)} "
                         f"(axes {', '.join(names)}, then the state)")  # fmt: skip
    return y0


def _map_simulation(opts, batched):
    """The simulation of one `sensitivity_map` point, for `settled`: (its last stroboscopic
    point, whether the samples repeat with the period)."""
    p, omega, y0 = batched
    poincare = _stroboscopic_points(p, omega, y0, opts)
    return poincare[-1], stroboscopic_period(poincare, max_period=opts.period) == opts.period


def _map_shooting(opts, batched):
    """The shooting and derivatives of one `sensitivity_map` point from `start` (the
    simulation's end, or the point's own seed)."""
    p, omega, start = batched
    r, gradient, theta, _, converged, max_multiplier = _periodic_point(p, omega, start, opts)
    return r, jnp.where(converged, gradient, jnp.nan), theta, converged, max_multiplier

"""Bifurcation diagrams: stroboscopic samples against a swept parameter, labelled."""

import dataclasses
import typing
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._arrays import as_float
from ._batching import map_in_chunks, point_function, runs_in_lockstep
from ._classify import (
    MAX_PERIOD,
    N_LYAPUNOV,
    classify,
    lyapunov_scheme_name,
    motion_from_exponent,
    stroboscopic_period,
)
from ._grid import check_axes
from ._limits import flag_variables, limit_attrs, violations
from ._params import RotorParams, with_field
from ._simulate import run_simulation, strobe_config
from ._solver import SOLVER_DEFAULTS, SolverConfig, solver_config
from ._variables import AXIS_UNITS, attrs
from ._vector_field import STATE_NAMES

if typing.TYPE_CHECKING:  # xarray is imported where a Dataset is built
    import xarray as xr


def initial_states(n_ics: int, delta0: float = 2.5e-3) -> Float[Array, "n_ics 8"]:
    """`n_ics` starting states: rest first, then the disc displaced (at rest) to radii
    2δ0·k/n_ics at angles 2πk/n_ics, k = 1 … n_ics − 1, with the casing centred.

    **Arguments:**

    - `n_ics`: the number of states, >= 1.
    - `delta0`: the clearance δ0 (m) that scales the radii.

    **Returns:** the states, shape (n_ics, 8), ordered as `STATE_NAMES` (m, m/s).
    """
    if n_ics < 1:
        raise ValueError(f"ics = {n_ics} is not allowed: must be >= 1")
    if n_ics == 1:  # rest: no small device programs to compile
        return jax.device_put(np.zeros((1, 8)))
    k = jnp.arange(n_ics)
    radius = 2 * delta0 * k / n_ics
    angle = 2 * jnp.pi * k / n_ics
    return (
        jnp.zeros((n_ics, 8))
        .at[:, 0]
        .set(radius * jnp.cos(angle))
        .at[:, 1]
        .set(radius * jnp.sin(angle))
    )


class _Settings(eqx.Module):
    cfg: SolverConfig
    converge: bool = eqx.field(static=True)
    max_transient: int = eqx.field(static=True)
    chunk: int = eqx.field(static=True)
    lyapunov: bool = eqx.field(static=True)
    n_lyapunov: int = eqx.field(static=True)


def _analyse_point(params, omega, y0, s: _Settings):
    """One point: transient (fixed, or until the stroboscopic map settles), record, classify."""
    cfg = strobe_config(s.cfg)
    if s.converge:
        window = 2 * MAX_PERIOD + 1
        chunk_cfg = dataclasses.replace(cfg, n_transient=s.chunk, n_record=1)

        def unsettled(carry):
            _, done, used = carry
            return (~done) & (used < s.max_transient)

        def advance(carry):
            y, _, used = carry
            sol = run_simulation(params, omega, y, chunk_cfg)
            strobes = jnp.concatenate([sol.transient_poincare, sol.poincare, sol.y_final[None]])
            done = stroboscopic_period(strobes[-window:]) > 0
            return sol.y_final, done, used + s.chunk + 1

        y_start, _, used = jax.lax.while_loop(
            unsettled, advance, (jnp.asarray(y0), jnp.asarray(False), jnp.asarray(0))
        )
        sol = run_simulation(params, omega, y_start, dataclasses.replace(cfg, n_transient=0))
    else:
        sol = run_simulation(params, omega, y0, cfg)
        used = jnp.asarray(cfg.n_transient)
    classes = classify(sol, params, s.cfg, lyapunov=s.lyapunov, n_lyapunov=s.n_lyapunov)
    out = dict(
        poincare=sol.poincare,
        y_final=sol.y_final,
        contact_fraction=sol.contact_fraction,
        max_penetration=sol.max_penetration,
        max_deflection=sol.max_deflection,
        max_normal_force=sol.max_normal_force,
        n_contact_changes=sol.n_contact_changes,
        status=sol.status,
        n_transient=used,
        converged=classes.period > 0,
        period=classes.period,
        settling_period=classes.settling_period,
        rub_form=classes.rub_form,
    )
    if s.lyapunov:
        out.update(lyapunov=classes.lyapunov, chaos_threshold=classes.chaos_threshold,
                   motion=classes.motion)  # fmt: skip
    return out


def _point_function(params, parameter, omega, settings):
    def point(value, y0):
        return _analyse_point(*_model(params, parameter, omega, value), y0, settings)

    return point


def _model(params, parameter, omega, value):
    """(params, omega) at `value` of `parameter`."""
    if parameter == "omega":
        return params, value
    return with_field(params, parameter, value), omega


def _independent_point(shared, batched, *, parameter):
    """One independent point: `batched` is its (value, initial state)."""
    params, omega, settings = shared
    value, y0 = batched
    return _point_function(params, parameter, omega, settings)(value, y0)


def _exponent_point(shared, batched, *, parameter):
    """The exponent and motion type of an independent point, a program of their own after
    its solve: `batched` is ((value, initial state), the solve's outputs)."""
    params, omega, settings = shared
    (value, _), out = batched
    params, omega = _model(params, parameter, omega, value)
    lam, threshold, motion = motion_from_exponent(
        params, omega, out["y_final"], out["period"], out["settling_period"], settings.cfg,
        settings.n_lyapunov, settings.cfg.n_record,
    )  # fmt: skip
    return dict(lyapunov=lam, chaos_threshold=threshold, motion=motion)


@eqx.filter_jit
def _continuation(params, parameter, values, omega, y0s, settings):
    """Each value starts from the previous value's end state, for every initial state."""
    point = _point_function(params, parameter, omega, settings)

    def step(y_ends, value):
        out = jax.vmap(lambda y0: point(value, y0))(y_ends)
        return out["y_final"], out

    _, out = jax.lax.scan(step, y0s, values)
    return out


def bifurcation(
    params: RotorParams,
    values: Float[ArrayLike, " n"],
    *,
    parameter: str = "omega",
    omega: float | None = None,
    state: str = "y1",
    ics: int | Float[ArrayLike, "n_ics 8"] = 1,
    continuation: str | None = None,
    converge: bool = False,
    max_transient: int = 3000,
    chunk: int = 100,
    lyapunov: bool = True,
    n_lyapunov: int = N_LYAPUNOV,
    batch_size: int | None = None,
    progress=False,
    **solver,
) -> "xr.Dataset":
    """Stroboscopic samples (t = kT) against `values` of `parameter`, every point classified.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `values`: the swept values, 1-D (rad/s for `omega`).
    - `parameter`: `"omega"` or any other axis of `rotorjax.grid`.
    - `state`: the state name of the `strobe` variable (`STATE_NAMES`).
    - `omega`: the fixed rotational speed (rad/s) when `parameter` is not `"omega"`.
    - `ics`: a number of starting states (`initial_states`, scaled by `params.delta0`) or
      an array of them, shape (n_ics, 8) (m, m/s).
    - `continuation`: None (every point from its starting state, vmapped over
      values × ics, at most `batch_size` points per device and call (default 256, 64 for
      event-located solves) over every local device, with a progress bar if `progress`
      is True, or `progress(n)` called with the number of points finished after each call
      if it is a callable), or `"up"` / `"down"`: the sweep in that order, each point
      from the previous end state.
    - `converge`: instead of `n_transient`, run the transient in chunks of `chunk`
      revolutions until the stroboscopic map repeats (period ≤ 8) or `max_transient`
      revolutions are reached (checked after each chunk).
    - `lyapunov`: the largest Lyapunov exponent over `n_lyapunov` revolutions and the
      motion type (see `rotorjax.classify`).
    - `**solver`: `SolverConfig` settings (`n_transient`, `n_record`, `samples_per_rev`,
      `steps_per_rev`, `contact`, `epsilon`, ...), with its defaults.

    **Returns:** an `xarray.Dataset` with dims (parameter, ic, revolution, state): `strobe`
    (the chosen `state`, m or m/s), `poincare`, the diagnostics (`max_penetration`,
    `max_deflection` (m), …), `period`, `settling_period`, `converged`, `rub_form`, the
    validity flags `violations` (an int mask, bit i: `LIMIT_NAMES[i]`) and `valid`
    (checked on the host against `params.limits`) and, with `lyapunov=True`, `lyapunov`
    (1/s), `chaos_threshold` and `motion`. Its attributes record the solver settings, the
    limits (`limit_*`) and the scheme of the exponent (`lyapunov_scheme`).
    """
    return bifurcation_arrays(
        params, values, parameter=parameter, omega=omega, state=state, ics=ics,
        continuation=continuation, converge=converge, max_transient=max_transient,
        chunk=chunk, lyapunov=lyapunov, n_lyapunov=n_lyapunov, batch_size=batch_size,
        progress=progress, **solver,
    ).dataset()  # fmt: skip


def bifurcation_arrays(
    params: RotorParams,
    values: Float[ArrayLike, " n"],
    *,
    parameter: str = "omega",
    omega: float | None = None,
    state: str = "y1",
    ics: int | Float[ArrayLike, "n_ics 8"] = 1,
    continuation: str | None = None,
    converge: bool = False,
    max_transient: int = 3000,
    chunk: int = 100,
    lyapunov: bool = True,
    n_lyapunov: int = N_LYAPUNOV,
    batch_size: int | None = None,
    progress=False,
    **solver,
) -> "BifurcationArrays":
    """`bifurcation`'s results before they are labelled: the same arguments, NumPy arrays
    and the dataset's metadata, without importing xarray (`BifurcationArrays.dataset()`
    labels them). For callers that label and write them elsewhere: the command line's
    writer process."""
    if state not in STATE_NAMES:
        raise ValueError(
            f"state = {state!r} is not allowed: must be one of {', '.join(STATE_NAMES)}"
        )
    if continuation not in (None, "up", "down"):
        raise ValueError(
            f"continuation = {continuation!r} is not allowed: must be None, 'up' or 'down'"
        )
    cfg = solver_config(**solver).resolved()
    if lyapunov and cfg.n_record < 2:
        raise ValueError(f"n_record = {cfg.n_record} is not allowed with lyapunov: must be >= 2")
    if parameter == "omega":
        axes = {"omega": values}
    else:
        if omega is None:
            raise ValueError(f"sweeping {parameter!r} needs a fixed omega (rad/s)")
        axes = {"omega": [omega], parameter: values}
    values_np = check_axes(params, axes, rk4_steps=cfg.rk4_steps_to_check(lyapunov))[parameter]
    delta0 = float(np.max(np.asarray(params.delta0)))
    y0s = initial_states(ics, delta0) if np.ndim(ics) == 0 else jnp.asarray(ics)
    if y0s.ndim != 2 or y0s.shape[1] != 8:
        raise ValueError(f"ics has shape {y0s.shape}: must be (n_ics, 8)")
    n_ics = y0s.shape[0]
    settings = _Settings(cfg=cfg, converge=converge, max_transient=max_transient, chunk=chunk,
                         lyapunov=lyapunov, n_lyapunov=n_lyapunov)  # fmt: skip
    omega_fixed = None if omega is None else as_float(omega)

    if continuation is not None:
        order = np.argsort(values_np)
        if continuation == "down":
            order = order[::-1]
        out = _continuation(
            params, parameter, jnp.asarray(values_np[order]), omega_fixed, y0s, settings
        )
        inverse = np.argsort(order)
        out = {k: np.asarray(v)[inverse] for k, v in out.items()}
    else:
        flat_values = np.repeat(values_np, n_ics)
        flat_y0 = np.tile(np.asarray(y0s), (values_np.size, 1))
        out = _run_batches(
            params, parameter, flat_values, flat_y0, omega_fixed, settings, batch_size, progress
        )
        out = {k: v.reshape((values_np.size, n_ics, *v.shape[1:])) for k, v in out.items()}
    out["violations"] = violations(out["max_deflection"], out["max_penetration"],
                                   out["contact_fraction"], params,
                                   at={parameter: values_np[:, None]})  # fmt: skip
    attributes = {"continuation": continuation or "none", "converge": int(settings.converge),
                  **solver_attrs(cfg)}  # fmt: skip
    if settings.lyapunov:
        attributes.update(lyapunov_scheme=lyapunov_scheme_name(cfg),
                          n_lyapunov=settings.n_lyapunov)  # fmt: skip
    attributes.update(limit_attrs(params))
    return BifurcationArrays(out, parameter, values_np, state, attributes)


def _run_batches(params, parameter, values, y0s, omega, settings, batch_size, progress):
    """The independent points in chunks of at most `batch_size` per device, over every
    device."""
    bar, report = None, progress if callable(progress) else None
    if progress and report is None:
        from tqdm.auto import tqdm

        bar = tqdm(total=values.size, desc="bifurcation", unit="point")
        report = lambda n: bar.update(n - bar.n)  # noqa: E731
    point = point_function(_independent_point, parameter=parameter)
    then = None
    if settings.lyapunov:  # the exponents as a second program, compiled beside the first
        then = (point_function(_exponent_point, parameter=parameter), (params, omega, settings))
        settings = dataclasses.replace(settings, lyapunov=False)
    try:
        return map_in_chunks(
            point,
            (params, omega, settings),
            (values, y0s),
            then=then,
            chunk_size=batch_size,
            progress=report,
            lockstep=runs_in_lockstep(settings.cfg),
        )
    finally:
        if bar is not None:
            bar.close()


@dataclasses.dataclass(frozen=True)
class BifurcationArrays:
    """`bifurcation`'s results as NumPy arrays, before they are labelled: `out` maps each
    variable's name to its values, shape (n, n_ics, ...); `values` are the swept values of
    `parameter`; `attributes` the dataset's own (solver settings, limits). Plain host data,
    so that another process can label and write them (`dataset` imports xarray)."""

    out: dict[str, np.ndarray]
    parameter: str
    values: np.ndarray
    state: str
    attributes: dict

    @property
    def n_ics(self) -> int:
        """The starting states per value: the second axis of every variable."""
        return self.out["status"].shape[1]

    def dataset(self) -> "xr.Dataset":
        """The labelled `xarray.Dataset` that `bifurcation` returns."""
        out, dims = self.out, (self.parameter, "ic")
        trailing = {"poincare": ("revolution", "state"), "y_final": ("state",)}
        strobe = out["poincare"][..., STATE_NAMES.index(self.state)]
        data = {
            "strobe": ((*dims, "revolution"), strobe,
                       {**attrs("strobe"), "state": self.state,
                        "units": "m/s" if self.state.startswith("d") else "m"}),
        }  # fmt: skip
        for name, value in out.items():
            if name != "violations":
                data[name] = ((*dims, *trailing.get(name, ())), value, attrs(name))
        data.update(flag_variables(dims, out["violations"]))
        coords = {
            self.parameter: (self.parameter, self.values,
                             {"units": AXIS_UNITS.get(self.parameter, "")}),
            "ic": np.arange(self.n_ics),
            "state": list(STATE_NAMES),
        }  # fmt: skip
        import xarray as xr  # here, not at import: a solve need not wait for it

        return xr.Dataset(data, coords=coords, attrs=dict(self.attributes))


def solver_attrs(cfg: SolverConfig) -> dict:
    """The settings of `cfg` as netCDF-safe attributes (None and bools as strings)."""
    out = {}
    for name in SOLVER_DEFAULTS:
        value = getattr(cfg, name)
        if isinstance(value, bool) or value is None:
            value = str(value)
        elif not isinstance(value, int | str):
            value = float(value)
        out[name] = value
    return out


def class_names(ds: "xr.Dataset", variable: str) -> Sequence[str]:
    """The names behind the integer codes of `variable` (`rub_form`, `motion`, `status`)."""
    return ds[variable].attrs["flag_meanings"].split()


def class_counts(ds: "xr.Dataset", variable: str = "motion") -> dict[str, int]:
    """How many points of `ds` fall in each class of `variable` (classes that occur).

    **Arguments:**

    - `ds`: a dataset of `bifurcation`, every point computed.
    - `variable`: a coded variable: `"motion"`, `"rub_form"` or `"status"`.

    **Returns:** a dict from class name to number of points.
    """
    names = class_names(ds, variable)
    counts = np.bincount(ds[variable].values.ravel(), minlength=len(names))
    return {name: int(count) for name, count in zip(names, counts, strict=True) if count}

"""Bifurcation diagrams: stroboscopic samples against a swept parameter, labelled."""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import Array, ArrayLike, Float

from ._analysis import (
    MAX_PERIOD,
    MOTIONS,
    RUB_FORMS,
    chaos_threshold,
    lyapunov_exponent,
    motion_code,
    rub_form_code,
    settling_period,
    stroboscopic_period,
)
from ._contact import DEFAULT_EPSILON
from ._grid import check_axes
from ._params import RotorParams, with_field
from ._solve import STATUS_NAMES, simulate
from ._vector_field import STATE_NAMES


def initial_states(n_ics: int, delta0: float = 2.5e-3) -> Float[Array, "n_ics 8"]:
    """`n_ics` starting states: rest first, then the disc displaced (at rest) to radii
    2δ0·k/n_ics at angles 2πk/n_ics, k = 1 … n_ics − 1, with the casing centred."""
    if n_ics < 1:
        raise ValueError(f"ics = {n_ics} is not allowed: must be >= 1")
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
    n_transient: int = eqx.field(static=True)
    converge: bool = eqx.field(static=True)
    max_transient: int = eqx.field(static=True)
    chunk: int = eqx.field(static=True)
    n_record: int = eqx.field(static=True)
    samples_per_rev: int = eqx.field(static=True)
    steps_per_rev: int = eqx.field(static=True)
    lyapunov: bool = eqx.field(static=True)
    n_lyapunov: int = eqx.field(static=True)
    epsilon: Array


def _analyse_point(params, omega, y0, s: _Settings):
    """One point: transient (fixed, or until the stroboscopic map settles), record, classify."""
    kwargs = dict(
        samples_per_rev=s.samples_per_rev, steps_per_rev=s.steps_per_rev, epsilon=s.epsilon
    )
    if s.converge:
        window = 2 * MAX_PERIOD + 1

        def unsettled(carry):
            _, done, used = carry
            return (~done) & (used < s.max_transient)

        def advance(carry):
            y, _, used = carry
            sol = simulate(params, omega, y0=y, n_transient=s.chunk, n_record=1, **kwargs)
            strobes = jnp.concatenate([sol.transient_poincare, sol.poincare, sol.y_final[None]])
            done = stroboscopic_period(strobes[-window:]) > 0
            return sol.y_final, done, used + s.chunk + 1

        y_start, _, used = jax.lax.while_loop(
            unsettled, advance, (jnp.asarray(y0), jnp.asarray(False), jnp.asarray(0))
        )
        sol = simulate(params, omega, y0=y_start, n_transient=0, n_record=s.n_record, **kwargs)
    else:
        sol = simulate(
            params, omega, y0=y0, n_transient=s.n_transient, n_record=s.n_record, **kwargs
        )
        used = jnp.asarray(s.n_transient)
    period = stroboscopic_period(sol.poincare)
    settling = settling_period(sol.poincare)
    out = dict(
        poincare=sol.poincare,
        y_final=sol.y_final,
        contact_fraction=sol.contact_fraction,
        max_penetration=sol.max_penetration,
        max_normal_force=sol.max_normal_force,
        n_contact_changes=sol.n_contact_changes,
        status=sol.status,
        n_transient=used,
        converged=period > 0,
        period=period,
        settling_period=settling,
        rub_form=rub_form_code(sol.contact_fraction, sol.n_contact_changes),
    )
    if s.lyapunov:
        lam = lyapunov_exponent(
            params, omega, sol.y_final, n_rev=s.n_lyapunov,
            steps_per_rev=s.steps_per_rev, epsilon=s.epsilon,
        )  # fmt: skip
        threshold = chaos_threshold(omega, s.n_lyapunov)
        # A response still settling onto a period-n orbit counts as period-n (not converged).
        motion = motion_code(jnp.where(period > 0, period, settling), lam, threshold)
        out.update(lyapunov=lam, chaos_threshold=threshold, motion=motion)
    return out


@eqx.filter_jit
def _batch(params, parameter, values, omega, y0s, settings):
    """Independent points: vmapped over (value, initial state) pairs."""

    def point(value, y0):
        if parameter == "omega":
            return _analyse_point(params, value, y0, settings)
        return _analyse_point(with_field(params, parameter, value), omega, y0, settings)

    return jax.vmap(point)(values, y0s)


@eqx.filter_jit
def _continuation(params, parameter, values, omega, y0s, settings):
    """Each value starts from the previous value's end state, for every initial state."""

    def step(y_ends, value):
        def point(y0):
            if parameter == "omega":
                return _analyse_point(params, value, y0, settings)
            return _analyse_point(with_field(params, parameter, value), omega, y0, settings)

        out = jax.vmap(point)(y_ends)
        return out["y_final"], out

    _, out = jax.lax.scan(step, y0s, values)
    return out


def bifurcation(
    params: RotorParams,
    values: ArrayLike,
    *,
    parameter: str = "omega",
    omega: float | None = None,
    state: str = "y1",
    ics: int | Float[ArrayLike, "n_ics 8"] = 1,
    continuation: str | None = None,
    n_transient: int = 300,
    converge: bool = False,
    max_transient: int = 3000,
    chunk: int = 100,
    n_record: int = 64,
    samples_per_rev: int = 256,
    steps_per_rev: int | None = None,
    epsilon: float = DEFAULT_EPSILON,
    lyapunov: bool = True,
    n_lyapunov: int = 100,
    batch_size: int | None = None,
    progress: bool = False,
) -> xr.Dataset:
    """Stroboscopic samples (t = kT) against `values` of `parameter`, smooth contact.

    `parameter` is `"omega"` (rad/s) or any grid axis of `rotorjax.grid` (then `omega` is
    fixed). `ics` is a number of starting states (see `initial_states`) or an array of them.
    `continuation="up"` or `"down"` runs the sweep in that order, each step starting from
    the previous end state; otherwise every point starts from its initial state, vmapped
    over values × ics and run in batches of `batch_size` (with a progress bar if asked).
    With `converge=True` the transient runs in chunks of `chunk` revolutions until the
    stroboscopic map repeats (period ≤ 8), at most `max_transient` revolutions.

    Returns an `xarray.Dataset` with dims (parameter, ic, revolution, state): `strobe` (the
    chosen `state`, m), `poincare`, diagnostics, `period`, `converged`, `rub_form`, and with
    `lyapunov=True` the largest Lyapunov exponent (1/s) and the `motion` class.
    """
    if state not in STATE_NAMES:
        raise ValueError(
            f"state = {state!r} is not allowed: must be one of {', '.join(STATE_NAMES)}"
        )
    if continuation not in (None, "up", "down"):
        raise ValueError(
            f"continuation = {continuation!r} is not allowed: must be None, 'up' or 'down'"
        )
    if parameter == "omega":
        axes = {"omega": values}
    else:
        if omega is None:
            raise ValueError(f"sweeping {parameter!r} needs a fixed omega (rad/s)")
        axes = {"omega": [omega], parameter: values}
    steps = steps_per_rev or samples_per_rev
    values_np = check_axes(params, axes, rk4_steps=steps)[parameter]
    y0s = (
        initial_states(ics, float(np.max(params.delta0))) if np.ndim(ics) == 0 else jnp.asarray(ics)
    )
    if y0s.ndim != 2 or y0s.shape[1] != 8:
        raise ValueError(f"ics has shape {y0s.shape}: must be (n_ics, 8)")
    n_ics = y0s.shape[0]
    settings = _Settings(
        n_transient=n_transient, converge=converge, max_transient=max_transient, chunk=chunk,
        n_record=n_record, samples_per_rev=samples_per_rev,
        steps_per_rev=steps_per_rev or samples_per_rev, lyapunov=lyapunov,
        n_lyapunov=n_lyapunov, epsilon=jnp.asarray(epsilon, dtype=float),
    )  # fmt: skip
    omega_fixed = None if omega is None else jnp.asarray(omega, dtype=float)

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
    return _dataset(out, parameter, values_np, n_ics, state, continuation, settings)


def _run_batches(params, parameter, values, y0s, omega, settings, batch_size, progress):
    total = values.size
    size = total if batch_size is None else min(batch_size, total)
    n_batches = -(-total // size)
    pad = n_batches * size - total
    # Pad to whole batches (repeating the last point) so that every batch reuses one compile.
    values = np.concatenate([values, np.repeat(values[-1:], pad)])
    y0s = np.concatenate([y0s, np.repeat(y0s[-1:], pad, axis=0)])
    results = []
    batches = range(n_batches)
    if progress:
        from tqdm.auto import tqdm

        batches = tqdm(batches, desc="bifurcation", unit="batch")
    for b in batches:
        sl = slice(b * size, (b + 1) * size)
        out = _batch(
            params, parameter, jnp.asarray(values[sl]), omega, jnp.asarray(y0s[sl]), settings
        )
        results.append(jax.tree_util.tree_map(np.asarray, out))
    return {k: np.concatenate([r[k] for r in results])[:total] for k in results[0]}


def _dataset(out, parameter, values, n_ics, state, continuation, settings) -> xr.Dataset:
    dims = (parameter, "ic")
    index = STATE_NAMES.index(state)
    data = {
        "strobe": (
            (*dims, "revolution"),
            out["poincare"][..., index],
            {"units": "m", "state": state},
        ),
        "poincare": ((*dims, "revolution", "state"), out["poincare"], {}),
        "y_final": ((*dims, "state"), out["y_final"], {}),
        "contact_fraction": (dims, out["contact_fraction"], {"units": "1"}),
        "max_penetration": (dims, out["max_penetration"], {"units": "m"}),
        "max_normal_force": (dims, out["max_normal_force"], {"units": "N"}),
        "n_contact_changes": (dims, out["n_contact_changes"], {}),
        "status": (dims, out["status"], {"flag_meanings": " ".join(STATUS_NAMES)}),
        "n_transient": (dims, out["n_transient"], {"units": "revolutions"}),
        "converged": (dims, out["converged"], {}),
        "period": (dims, out["period"], {"long_name": "stroboscopic period (0: none <= 8)"}),
        "settling_period": (dims, out["settling_period"], {"long_name": "period being settled on"}),
        "rub_form": (dims, out["rub_form"], {"flag_meanings": " ".join(RUB_FORMS)}),
    }
    if "lyapunov" in out:
        data["lyapunov"] = (dims, out["lyapunov"], {"units": "1/s"})
        data["chaos_threshold"] = (dims, out["chaos_threshold"], {"units": "1/s"})
        data["motion"] = (dims, out["motion"], {"flag_meanings": " ".join(MOTIONS)})
    coords = {
        parameter: (parameter, values, {"units": "rad/s" if parameter == "omega" else ""}),
        "ic": np.arange(n_ics),
        "state": list(STATE_NAMES),
    }
    attrs = {
        "continuation": continuation or "none",
        "converge": int(settings.converge),
        "n_record": settings.n_record,
        "samples_per_rev": settings.samples_per_rev,
        "steps_per_rev": settings.steps_per_rev,
        "epsilon": float(settings.epsilon),
    }
    return xr.Dataset(data, coords=coords, attrs=attrs)


def class_names(ds: xr.Dataset, variable: str) -> Sequence[str]:
    """The names behind the integer codes of `variable` (`rub_form`, `motion`, `status`)."""
    return ds[variable].attrs["flag_meanings"].split()


def class_counts(ds: xr.Dataset, variable: str = "motion") -> dict[str, int]:
    """How many points of `ds` fall in each class of `variable` (classes that occur)."""
    names = class_names(ds, variable)
    counts = np.bincount(ds[variable].values.ravel(), minlength=len(names))
    return {name: int(count) for name, count in zip(names, counts, strict=True) if count}

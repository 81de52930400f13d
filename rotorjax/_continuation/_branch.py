"""`rotorjax.continuation`: a branch of periodic orbits over a parameter, its stability and
its special points, as an `xarray.Dataset`."""

import dataclasses
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import ArrayLike, Float

from .._analysis import MAP_CONTACTS
from .._arrays import as_float
from .._contact import DEFAULT_EPSILON
from .._grid import check_axes
from .._limits import flag_variables, limit_attrs, violations
from .._params import NUMERIC_FIELDS, RotorParams, with_field
from .._program_cache import disk_cached_jit
from .._simulate import check_omega, check_state
from .._variables import AXIS_UNITS
from .._vector_field import STATE_NAMES
from ._arclength import continue_branch
from ._detect import (
    SPECIAL_POINTS,
    SpecialPoint,
    branch_tests,
    locate_special_points,
    period_doubled_start,
    solve_defining_system,
)
from ._rotor import (
    MapArgs,
    PeriodicOrbitResidual,
    contact_loss_test,
    grazing_test,
    residual_from_attrs,
)

BRANCH_POINTS = (*SPECIAL_POINTS, "grazing", "contact_loss")
"""Every special point `continuation` locates."""
_EXTRA_TESTS = (("grazing", grazing_test), ("contact_loss", contact_loss_test))
_PARAMS = ("omega", "E_coating", *NUMERIC_FIELDS)


def check_continuation(params, param, start, stop, omega, period, contact, steps_per_rev):
    """Refuse bad input before any compute: an unknown parameter, start = stop, a period
    below 1, an unknown contact, or values outside the fields' ranges."""
    if param not in _PARAMS:
        raise ValueError(
            f"param = {param!r} is not allowed: must be 'omega', 'E_coating' or a numeric "
            f"RotorParams field ({', '.join(NUMERIC_FIELDS)})"
        )
    if start is None or stop is None:
        raise ValueError("start and stop are required: the parameter range to continue over")
    start, stop = float(start), float(stop)
    if not (np.isfinite(start) and np.isfinite(stop)) or start == stop:
        raise ValueError(f"start = {start!r}, stop = {stop!r} is not allowed: must differ and be "
                         "finite")  # fmt: skip
    if not (isinstance(period, int) and not isinstance(period, bool) and period >= 1):
        raise ValueError(f"period = {period!r} is not allowed: must be an integer >= 1")
    if contact not in MAP_CONTACTS:
        raise ValueError(
            f"contact = {contact!r} is not allowed: must be one of {', '.join(MAP_CONTACTS)}"
        )
    if param != "omega" and omega is None:
        raise ValueError(f"omega is required when param = {param!r}: the speed (rad/s)")
    for name, value in (("start", start), ("stop", stop)):  # grid's checks, value by value
        axes = {"omega": [value]} if param == "omega" else {"omega": [omega], param: [value]}
        try:
            check_axes(params, axes, rk4_steps=steps_per_rev)
        except ValueError as error:
            raise ValueError(f"{name} = {value!r} for {param!r}: {error}") from None
    return start, stop


@disk_cached_jit
def _transient(residual: PeriodicOrbitResidual, args: MapArgs, y0, n_transient):
    """u at λ = start after `n_transient` periods of the smoothed law's map from y0 (a seed
    for the corrector, cheap to compile whatever the contact)."""
    transient = dataclasses.replace(residual, contact="smooth")
    return jax.lax.fori_loop(
        0,
        n_transient,
        lambda _, u: args.scale(transient.orbit(u, args)[0], args.start),
        args.scale(y0, args.start),
    )


def continuation(
    params: RotorParams,
    param: str = "omega",
    start: float | None = None,
    stop: float | None = None,
    *,
    omega: float | Float[ArrayLike, ""] | None = None,
    y_seed: Float[ArrayLike, "8"] | None = None,
    period: int = 1,
    contact: str = "smooth",
    steps_per_rev: int = 256,
    epsilon: float = DEFAULT_EPSILON,
    n_transient: int = 200,
    ds: float = 5e-3,
    ds_min: float = 1e-7,
    ds_max: float = 5e-2,
    max_points: int = 2000,
    max_newton: int = 8,
    rtol: float = 1e-9,
    atol: float = 1e-12,
) -> xr.Dataset:
    """Follow a branch of period-n orbits, fixed points of the `period`-revolution
    stroboscopic map, from `start` to `stop` of `param`, by pseudo-arclength continuation.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `param`: `"omega"` (rad/s), `"E_coating"` (Pa, E1 = E2) or a numeric field.
    - `start`, `stop`: the parameter range, in the parameter's units.
    - `omega`: the speed (rad/s) when `param` is not ω.
    - `y_seed`: a state on or near the orbit at `start`, shape (8,) (m, m/s). None: the
      state after `n_transient` periods of the map from rest.
    - `period`: n, revolutions per period (>= 1).
    - `contact`: `"smooth"` (default), `"exact"` (located steps; AD through the located
      crossing gives the monodromy's jump) or `"paper"`.
    - `steps_per_rev`, `epsilon`: the map's fixed RK4 steps a revolution and smoothing (m).
    - `ds`, `ds_min`, `ds_max`: first, smallest and largest arclength steps, in scaled
      units (the parameter runs from 0 at `start` to 1 at `stop`; positions in δ0).
    - `max_points`, `max_newton`, `rtol`, `atol`: the most points, and the corrector's
      Newton (optimistix) iterations and tolerances.

    **Returns:** an `xarray.Dataset` along dimension `point`: `param` value, `poincare`
    (point, state), `mean_radius`, `max_radius` (the disc's largest deflection),
    `max_penetration`, `min_penetration`, `contact_fraction`, `multipliers` (point,
    multiplier; complex, by decreasing modulus), `stable`, the validity flags
    `violations` (an int mask, bit i: `LIMIT_NAMES[i]`, from `max_radius`,
    `max_penetration` and `contact_fraction` against `params.limits`, on the host) and
    `valid`; and the located special points along `special_point`: `special_type`
    (`BRANCH_POINTS`), `special_value`, `special_state`, `special_multipliers`,
    `frequency_ratio` (Neimark–Sacker: the new frequency as a multiple of ω, modulo
    1/period; else NaN), `stable_before`, `stable_after`, `special_after` (the branch
    point before it), and `special_violations`, `special_valid` (the flags of the
    features interpolated between the branch points around it). The attributes hold the
    limits (`limit_*`).
    Folds are passed, not stopped at. Numbers become arrays before the jit boundary: one
    compile serves every value.
    """
    start, stop = check_continuation(params, param, start, stop, omega, period, contact,
                                     steps_per_rev)  # fmt: skip
    omega_value = start if param == "omega" else float(check_omega(omega))
    y0 = check_state(y_seed, "y_seed")
    residual = PeriodicOrbitResidual(param, period, steps_per_rev, contact)
    delta0 = float(params.delta0)
    omega_scale = max(abs(start), abs(stop)) if param == "omega" else omega_value
    args = MapArgs(
        with_field(params, param, start) if param != "omega" else params,
        as_float(omega_value), as_float(epsilon),
        jnp.asarray(start), jnp.asarray(stop),
        jnp.asarray([delta0] * 4 + [delta0 * omega_scale] * 4),
    )  # fmt: skip
    if y_seed is None:
        u0 = _transient(residual, args, y0, jnp.asarray(n_transient))
    else:
        u0 = args.scale(y0, args.start)
    branch = continue_branch(residual, u0, 1.0, 1.0, args=args, ds=ds, ds_min=ds_min,
                             ds_max=ds_max, max_points=max_points, rtol=rtol, atol=atol,
                             max_newton=max_newton)  # fmt: skip
    if int(branch.n_points) == 0:
        raise ValueError(
            f"the seed at {param} = {start:g} did not converge: max |Pⁿ(y) − y| / scale = "
            f"{float(branch.start_residual):.3g} at the last Newton iterate (pass a y_seed on "
            "the orbit, or more n_transient)"
        )
    if not bool(branch.reached_stop):
        warnings.warn(
            f"the branch ended at {param} = {_last_value(branch, args):g} before stop = "
            f"{stop:g} ({int(branch.n_points)} points): raise max_points, or lower ds_min",
            stacklevel=2,
        )
    # On a circular orbit max p = min p: touching is grazing, and no contact is lost. Under
    # a non-smooth law the multipliers jump where contact begins or ends: a stability change
    # in that step is that grazing or contact loss, not a smooth bifurcation.
    shadowed = [("branch_point", "fold"), ("contact_loss", "grazing")]
    if contact != "smooth":
        shadowed += [(kind, event) for kind in ("period_doubling", "neimark_sacker",
                     "branch_point") for event in ("grazing", "contact_loss")]  # fmt: skip
    points = locate_special_points(
        residual,
        branch,
        args=args,
        extra_tests=_EXTRA_TESTS,
        shadowed=shadowed,
        bracket_only=() if contact == "smooth" else ("grazing",),
    )
    if contact != "smooth":
        points = [_free_grazing(residual, branch, p, args, rtol, atol) if p.kind == "grazing"
                  else p for p in points]  # fmt: skip
    return _to_dataset(param, period, contact, steps_per_rev, args, branch, points)


def switch_branch(
    params: RotorParams, branch: xr.Dataset, index: int, stop: float, *, h: float = 1e-3,
    **settings,
) -> xr.Dataset:  # fmt: skip
    """Continue the period-doubled branch that leaves `branch` at its period-doubling point
    `index`, to `stop`.

    **Arguments:**

    - `params`: the model `branch` was continued for.
    - `branch`: a dataset of `continuation`; `index`: a `period_doubling` special point.
    - `stop`: where to continue the new branch to (the parameter's units).
    - `h`: the start's offset along the eigenvector of the multiplier −1, in scaled units
      (positions in δ0).
    - `**settings`: further `continuation` settings (`ds`, `max_points`, …).

    **Returns:** the new branch's dataset (period twice `branch`'s), from a point found by
    correcting x* + h v onto the fixed points of the twice-iterated map with the component
    along v held.
    """
    kind = str(branch.special_type.values[index])
    if kind != "period_doubling":
        raise ValueError(f"special point {index} is a {kind!r}: must be a 'period_doubling'")
    attrs = branch.attrs
    residual = residual_from_attrs(attrs)
    doubled = residual_from_attrs(attrs, period=2 * residual.period)
    args = MapArgs.from_attrs(params, attrs)
    u_star = args.scale(jnp.asarray(branch.special_state.values[index]),
                        float(branch.special_value.values[index]))  # fmt: skip
    n = u_star.shape[0] - 1
    monodromy = jax.jacfwd(residual)(u_star, args)[:, :n] + jnp.eye(n)
    u, converged = period_doubled_start(doubled, u_star, monodromy, as_float(h), args,
                                        as_float(1e-10), as_float(1e-13), 30)  # fmt: skip
    if not bool(converged):
        raise ValueError(f"no period-{doubled.period} orbit found {h:g} off the point along its "
                         "eigenvector: try another h")  # fmt: skip
    y, value = args.unscale(u)
    omega = None if attrs["param"] == "omega" else attrs["omega_rad_s"]
    return continuation(params, attrs["param"], float(value), stop, omega=omega, y_seed=y,
                        period=doubled.period, contact=residual.contact,
                        steps_per_rev=residual.steps_per_rev, epsilon=attrs["epsilon_m"],
                        **settings)  # fmt: skip


def _free_grazing(residual, branch, point, args, rtol, atol):
    """A grazing point of a non-smooth law, located again on the contact-free map: the
    grazing orbit is the orbit without contact whose max p is 0. (Fixed-step RK4 samples the
    exact law at stages up to r (π/N)²/2 outside the step-end circle, so the branch itself
    feels contact that much early: 2.3e-5 in ω at N = 256.)"""
    free = dataclasses.replace(residual, contact="none")
    k = point.after
    side = k if float(branch.aux.max_penetration[k]) < 0 else k + 1
    u, converged, multipliers = _solve_defining_system(
        free, branch.u[side], grazing_test, args, jnp.asarray(rtol), jnp.asarray(atol), 20
    )
    if not bool(converged):
        return point
    return SpecialPoint("grazing", u, multipliers, point.frequency, k)


_solve_defining_system = disk_cached_jit(solve_defining_system, loop_kernels=False)


def _stability_sides(points, stable, contact):
    """(stable before, stable after) each special point. The stability is known at the
    branch points and, under the smoothed law, at grazing and contact-loss points (their
    own multipliers, where a bifurcation in the same step has already changed it); a
    non-smooth law's grazing is a jump between the two branch points around it."""
    n = stable.size

    def own(p):
        return bool(np.max(np.abs(np.asarray(p.multipliers))) < 1)

    def known(p):
        return contact == "smooth" and p.kind in ("grazing", "contact_loss")

    sides = []
    for p in points:
        if known(p):
            sides.append((own(p), own(p)))
            continue
        same = [q for q in points if q.after == p.after]
        earlier = [q for q in same[: same.index(p)] if known(q)]
        later = [q for q in same[same.index(p) + 1 :] if known(q)]
        before = own(earlier[-1]) if earlier else bool(stable[p.after])
        after = own(later[0]) if later else bool(stable[min(p.after + 1, n - 1)])
        sides.append((before, after))
    return sides


def _last_value(branch, args):
    return float(args.unscale(branch.u[int(branch.n_points) - 1])[1])


def _flags(params, param, values, features):
    """The `violations` masks (host NumPy) of orbits with `features` (`max_radius`, the
    disc's largest deflection, `max_penetration`, `contact_fraction`) at `values` of
    `param`."""
    return violations(features["max_radius"], features["max_penetration"],
                      features["contact_fraction"], params, at={param: values})  # fmt: skip


def _at_special(lam, quantity, values, after):
    """`quantity` at special points `values`, interpolated linearly in the parameter
    between the branch points around each (`after` and the next), as `plot_branch` does."""
    k = np.asarray(after, dtype=int)
    values = np.asarray(values, dtype=float)
    if k.size == 0:
        return np.zeros(0)
    k1 = np.minimum(k + 1, lam.size - 1)
    span = np.where(lam[k1] != lam[k], lam[k1] - lam[k], 1.0)
    share = np.clip((values - lam[k]) / span, 0, 1)
    return quantity[k] + share * (quantity[k1] - quantity[k])


def _to_dataset(param, period, contact, steps_per_rev, args, branch, points) -> xr.Dataset:
    n = int(branch.n_points)
    multipliers = np.asarray(branch_tests(branch)[1])[:n]
    states, lams = jax.vmap(args.unscale)(branch.u)
    features = branch.aux
    stable = np.max(np.abs(multipliers), axis=1) < 1
    unit = AXIS_UNITS.get(param, "")
    metres = {"units": "m"}
    data = {
        "poincare": (("point", "state"), np.asarray(states)[:n], {"units": "m, m/s"}),
        "multipliers": (("point", "multiplier"), multipliers,
                        {"long_name": "Floquet multipliers, by decreasing modulus"}),
        "stable": ("point", stable, {"long_name": "every multiplier inside the unit circle"}),
    }  # fmt: skip
    for name in ("mean_radius", "max_radius", "max_penetration", "min_penetration"):
        data[name] = ("point", np.asarray(getattr(features, name))[:n], metres)
    data["contact_fraction"] = ("point", np.asarray(features.contact_fraction)[:n], {})
    lam_values = np.asarray(lams)[:n]
    flags = {k: np.asarray(getattr(features, k))[:n]
             for k in ("max_radius", "max_penetration", "contact_fraction")}  # fmt: skip
    data.update(flag_variables("point", _flags(args.params, param, lam_values, flags)))
    y_scale = np.asarray(args.y_scale)

    def along(p):  # branch order: the step, then the distance along its tangent
        return p.after, float(np.dot(p.u - branch.u[p.after], branch.tangent[p.after]))

    points = sorted(points, key=along)
    sides = _stability_sides(points, stable, contact)
    special = {
        "special_type": [p.kind for p in points],
        "special_value": [float(args.unscale(p.u)[1]) for p in points],
        "special_state": np.reshape([np.asarray(p.u[:-1]) * y_scale for p in points], (-1, 8)),
        "special_multipliers": np.reshape([np.asarray(p.multipliers) for p in points], (-1, 8)),
        "frequency_ratio": [float(p.frequency) / period for p in points],
        "stable_before": [side[0] for side in sides],
        "stable_after": [side[1] for side in sides],
        "special_after": [p.after for p in points],
    }
    dims = {"special_state": ("special_point", "state"),
            "special_multipliers": ("special_point", "multiplier")}  # fmt: skip
    for name, values in special.items():
        data[name] = (dims.get(name, "special_point"), np.asarray(values))
    at_special = {k: _at_special(lam_values, v, special["special_value"], special["special_after"])
                  for k, v in flags.items()}  # fmt: skip
    mask = _flags(args.params, param, np.asarray(special["special_value"]), at_special)
    data.update({f"special_{k}": v for k, v in flag_variables("special_point", mask).items()})
    data["special_value"] += ({"units": unit},)
    coords = {param: ("point", np.asarray(lams)[:n], {"units": unit}), "state": list(STATE_NAMES)}
    attrs = {"param": param, "period": period, "contact": contact,
             "reached_stop": int(bool(branch.reached_stop)), "start": float(args.start),
             "stop": float(args.stop), "epsilon_m": float(args.epsilon),
             "omega_rad_s": float(args.omega), "steps_per_rev": steps_per_rev,
             "y_scale": np.asarray(args.y_scale).tolist(),
             **limit_attrs(args.params)}  # fmt: skip
    return xr.Dataset(data, coords=coords, attrs=attrs)

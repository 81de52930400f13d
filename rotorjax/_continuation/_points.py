"""Special points as differentiable functions of the model: each is the zero of its defining
system G(u; θ) = [F(u; θ); g(u; θ)] = 0, solved by optimistix, whose implicit adjoint gives
dλ*/dθ = −(G_u⁻¹ G_θ)_λ: the implicit function theorem, not differencing."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import xarray as xr
from jaxtyping import Array, Float

from .._arrays import as_float
from .._limits import flag_variables, violations
from .._params import NUMERIC_FIELDS, RotorParams, with_field
from .._program_cache import disk_cached_jit
from .._variables import AXIS_UNITS
from .._vector_field import STATE_NAMES
from ._arclength import continue_branch
from ._detect import bialternate_product, by_modulus
from ._rotor import MapArgs, PeriodicOrbitResidual, residual_from_attrs

#: The test function g of each differentiable special point, of (M = F_x + I, features).
_TESTS = {
    "fold": lambda m, features: jnp.linalg.det(m - jnp.eye(m.shape[0])),
    "period_doubling": lambda m, features: jnp.linalg.det(m + jnp.eye(m.shape[0])),
    "neimark_sacker": lambda m, features: bialternate_product(jnp.linalg.eigvals(m)),
    "grazing": lambda m, features: features.max_penetration,
    "contact_loss": lambda m, features: features.min_penetration,
}
DIFFERENTIABLE_POINTS = tuple(_TESTS)
"""The special points that `special_point_value` and `continue_special_point` solve again
(differentiably) and follow."""


_MONODROMY_FREE = ("grazing", "contact_loss")


def _tested(residual: PeriodicOrbitResidual, kind: str, u, args):
    """(F(u), g(u), (features, multipliers)): F, F_u and the features from one forward pass
    over the orbit; g the test of `kind` (`_TESTS`). Without a monodromy in g (grazing,
    contact loss) the multipliers are NaN."""
    test = _TESTS[kind]
    n = u.shape[0] - 1
    if kind in _MONODROMY_FREE:
        value, features = residual.with_aux(u, args)
        return value, test(None, features), (features, jnp.full(n, jnp.nan + 0j))
    jac, (value, features) = jax.jacfwd(
        lambda v: (lambda out: (out[0], out))(residual.with_aux(v, args)), has_aux=True
    )(u)
    m = jac[:, :n] + jnp.eye(n)
    return value, test(m, features), (features, by_modulus(jnp.linalg.eigvals(m)))


def _defining_system(residual: PeriodicOrbitResidual, kind: str):
    def defining(u, args):
        value, test, _ = _tested(residual, kind, u, args)
        return jnp.append(value, test)

    return defining


def special_point_value(
    params: RotorParams, branch: xr.Dataset, index: int, *, rtol: float = 1e-10,
    atol: float = 1e-13, max_steps: int = 20,
) -> Float[Array, ""]:  # fmt: skip
    """The parameter value of special point `index` of `branch` (a `continuation` dataset),
    solved again for `params`: differentiable in every field of `params` (`jax.grad`), by
    the implicit function theorem on the point's defining system.

    **Arguments:**

    - `params`: the model (`RotorParams`), the one `branch` was continued for or a nearby
      one; its continued field, if any, is replaced by the unknown.
    - `branch`: the dataset of `rotorjax.continuation`.
    - `index`: which of its special points (`special_point` index); its kind must be one of
      `DIFFERENTIABLE_POINTS` (a branch point is not a regular zero).
    - `rtol`, `atol`, `max_steps`: Newton's (optimistix) tolerances and iterations.

    **Returns:** the value (the continued parameter's units), a scalar array. A solve that
    fails raises (optimistix's error).

    Under a non-smooth contact law the grazing orbit is solved on the contact-free map, as
    `continuation` locates it.
    """
    kind = str(branch.special_type.values[index])
    if kind not in _TESTS:
        raise ValueError(
            f"special point {index} is a {kind!r}: must be one of "
            f"{', '.join(DIFFERENTIABLE_POINTS)}"
        )
    residual = residual_from_attrs(branch.attrs)
    if kind == "grazing" and residual.contact != "smooth":
        residual = dataclasses.replace(residual, contact="none")
    args = MapArgs.from_attrs(params, branch.attrs)
    u0 = args.scale(jnp.asarray(branch.special_state.values[index]),
                    float(branch.special_value.values[index]))  # fmt: skip
    return _solve(residual, kind, u0, args, as_float(rtol), as_float(atol), max_steps)


@disk_cached_jit(loop_kernels=False)
def _solve(residual, kind, u0, args, rtol, atol, max_steps):
    solution = optx.root_find(_defining_system(residual, kind), optx.Newton(rtol=rtol, atol=atol),
                              u0, args=args, max_steps=max_steps)  # fmt: skip
    return args.unscale(solution.value)[1]


class _SpecialPointResidual(eqx.Module):
    """The defining system of a special point, [F(u); g(u)] with g its test (`_TESTS`;
    grazing and contact loss: p_extreme / δ0), as a residual in v = (u, ν) for the
    continuation engine, ν the second parameter `param` from 0 at `start` to 1 at `stop`
    (args: (MapArgs, start, stop)). Aux: (features, multipliers)."""

    residual: PeriodicOrbitResidual
    kind: str = eqx.field(static=True)
    param: str = eqx.field(static=True)

    def model_args(self, v, args):
        map_args, start, stop = args
        value = start + v[-1] * (stop - start)
        return eqx.tree_at(lambda a: a.params, map_args,
                           with_field(map_args.params, self.param, value))  # fmt: skip

    def with_aux(self, v, args):
        map_args = self.model_args(v, args)
        value, test, aux = _tested(self.residual, self.kind, v[:-1], map_args)
        if self.kind in _MONODROMY_FREE:
            test = test / map_args.y_scale[0]
        return jnp.append(value, test), aux

    def __call__(self, v, args):
        return self.with_aux(v, args)[0]


def continue_special_point(
    params: RotorParams, branch: xr.Dataset, index: int, param: str, start: float,
    stop: float, *, ds: float = 2e-2, ds_max: float = 5e-2, max_points: int = 200,
) -> xr.Dataset:  # fmt: skip
    """Two-parameter continuation: the curve that special point `index` of `branch` (one of
    `DIFFERENTIABLE_POINTS`) traces as the second parameter `param` goes from `start` to
    `stop`, by the same pseudo-arclength engine on its defining system [F; g].

    **Arguments:**

    - `params`: the model `branch` was continued for; `param` is set to `start` first.
    - `branch`, `index`: a `continuation` dataset and one of its special points.
    - `param`: a numeric `RotorParams` field or `"E_coating"`, not the branch's own.
    - `start`, `stop`: its range (its units).
    - `ds`, `ds_max`, `max_points`: the engine's steps (scaled units) and most points.

    **Returns:** an `xarray.Dataset` along `point`: `param`, the branch's parameter at the
    point (e.g. the grazing or Neimark–Sacker speed), the point's state (`special_state`,
    point × state) and its multipliers (`special_multipliers`, point × multiplier, by
    decreasing modulus; NaN for grazing and contact loss, whose test needs none), and the
    orbit's validity flags `violations` and `valid` (`rotorjax.Limits`). Folds of the curve
    are passed; attribute `reached_stop` says whether it left the range.
    """
    kind = str(branch.special_type.values[index])
    if kind not in _TESTS:
        raise ValueError(f"special point {index} is a {kind!r}: must be one of "
                         f"{', '.join(DIFFERENTIABLE_POINTS)}")  # fmt: skip
    first = branch.attrs["param"]
    if param == first or param not in ("E_coating", *NUMERIC_FIELDS):
        raise ValueError(f"param = {param!r} is not allowed: must be a numeric RotorParams "
                         f"field or 'E_coating', other than {first!r}")  # fmt: skip
    if float(start) == float(stop):
        raise ValueError(f"start = {start!r}, stop = {stop!r} is not allowed: must differ")
    residual = residual_from_attrs(branch.attrs)
    if kind == "grazing" and residual.contact != "smooth":
        residual = dataclasses.replace(residual, contact="none")
    curve_residual = _SpecialPointResidual(residual, kind, param)
    map_args = MapArgs.from_attrs(with_field(params, param, start), branch.attrs)
    u = map_args.scale(jnp.asarray(branch.special_state.values[index]),
                       float(branch.special_value.values[index]))  # fmt: skip
    args = (map_args, jnp.asarray(float(start)), jnp.asarray(float(stop)))
    curve = continue_branch(curve_residual, jnp.append(u, 0.0), 1.0, 1.0, args=args, ds=ds,
                            ds_max=ds_max, max_points=max_points)  # fmt: skip
    n = int(curve.n_points)
    if n == 0:
        raise ValueError(f"special point {index} did not converge at {param} = {start:g}: "
                         f"max residual {float(curve.start_residual):.3g}")  # fmt: skip
    rows = np.asarray(curve.u)[:n]
    states, values = jax.vmap(map_args.unscale)(jnp.asarray(rows[:, :-1]))
    second = float(start) + rows[:, -1] * (float(stop) - float(start))
    multipliers = np.asarray(curve.aux[1])[:n]
    features = {k: np.asarray(getattr(curve.aux[0], k))[:n]
                for k in ("max_radius", "max_penetration", "contact_fraction")}  # fmt: skip
    mask = violations(features["max_radius"], features["max_penetration"],
                      features["contact_fraction"], params,
                      at={first: np.asarray(values), param: second})  # fmt: skip
    return xr.Dataset(
        {first: ("point", np.asarray(values), {"units": AXIS_UNITS.get(first, "")}),
         "special_state": (("point", "state"), np.asarray(states)),
         "special_multipliers": (("point", "multiplier"), multipliers),
         **flag_variables("point", mask)},
        coords={param: ("point", second, {"units": AXIS_UNITS.get(param, "")}),
                "state": list(STATE_NAMES)},
        attrs={"kind": kind, "branch_param": first, "param": param,
               "reached_stop": int(bool(curve.reached_stop))},
    )  # fmt: skip

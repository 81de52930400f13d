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

from .._params import RotorParams
from ._rotor import MapArgs, PeriodicOrbitResidual, residual_from_attrs

#: The test function g of each differentiable special point, of (M = F_x + I, features).
_TESTS = {
    "fold": lambda m, features: jnp.linalg.det(m - jnp.eye(m.shape[0])),
    "period_doubling": lambda m, features: jnp.linalg.det(m + jnp.eye(m.shape[0])),
    "neimark_sacker": lambda m, features: _bialternate(m),
    "grazing": lambda m, features: features.max_penetration,
    "contact_loss": lambda m, features: features.min_penetration,
}
DIFFERENTIABLE_POINTS = tuple(_TESTS)


def _bialternate(m):
    mu = jnp.linalg.eigvals(m)
    i, j = np.triu_indices(m.shape[0], 1)
    return jnp.real(jnp.prod(mu[i] * mu[j] - 1))


def _defining_system(residual: PeriodicOrbitResidual, kind: str):
    test = _TESTS[kind]
    uses_monodromy = kind not in ("grazing", "contact_loss")

    def defining(u, args):
        value, features = residual.with_aux(u, args)
        m = None
        if uses_monodromy:
            n = u.shape[0] - 1
            m = jax.jacfwd(residual)(u, args)[:, :n] + jnp.eye(n)
        return jnp.append(value, test(m, features))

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
    as_float = lambda x: jnp.asarray(x, dtype=float)  # noqa: E731
    return _solve(residual, kind, u0, args, as_float(rtol), as_float(atol), max_steps)


@eqx.filter_jit
def _solve(residual, kind, u0, args, rtol, atol, max_steps):
    solution = optx.root_find(_defining_system(residual, kind), optx.Newton(rtol=rtol, atol=atol),
                              u0, args=args, max_steps=max_steps)  # fmt: skip
    return args.unscale(solution.value)[1]

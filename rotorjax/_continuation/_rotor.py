"""The rotor's periodic orbits as zeros for the continuation engine: fixed points of the
period-n stroboscopic map, F(y, λ) = Pⁿ(y; λ) − y, in scaled unknowns.

The engine works in u = (y / y_scale, (λ − start) / (stop − start)): positions in units of
δ0, velocities in δ0 ω_ref, the parameter from 0 at `start` to 1 at `stop`. Scaling is a
similarity transform of the monodromy matrix, so the multipliers are those of the map.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._analysis import map_scheme
from .._arrays import as_float
from .._params import RotorParams, with_field
from .._solver import SolverConfig, stack_state, unstack_state
from .._vector_field import Coefficients, penetration


class MapArgs(eqx.Module):
    """What the residual takes besides u: the model and the scaling (all arrays, so that
    new values never recompile).

    - `params`: the `RotorParams` (the continued field is overwritten by λ);
    - `omega`: the speed (rad/s) when λ is not ω;
    - `epsilon`: the smoothing width (m);
    - `start`, `stop`: the parameter range, λ = start + u_λ (stop − start);
    - `y_scale`: the state's scale, shape (8,) (m, m/s).
    """

    params: RotorParams
    omega: Float[Array, ""]
    epsilon: Float[Array, ""]
    start: Float[Array, ""]
    stop: Float[Array, ""]
    y_scale: Float[Array, "8"]

    @classmethod
    def from_attrs(cls, params: RotorParams, attrs) -> "MapArgs":
        """The arguments a `continuation` dataset's attributes record, for `params`."""
        as_array = lambda name: as_float(attrs[name])  # noqa: E731
        if attrs["param"] != "omega":
            params = with_field(params, attrs["param"], attrs["start"])
        return cls(params, as_array("omega_rad_s"), as_array("epsilon_m"), as_array("start"),
                   as_array("stop"), as_array("y_scale"))  # fmt: skip

    def unscale(self, u):
        return u[:-1] * self.y_scale, self.start + u[-1] * (self.stop - self.start)

    def scale(self, y, lam):
        return jnp.append(y / self.y_scale, (lam - self.start) / (self.stop - self.start))


class OrbitFeatures(eqx.Module):
    """Over one period of the orbit, sampled at every step: the disc's mean and largest
    radius (m), the largest and smallest penetration p (m, Eq. 21; each differentiated as
    the mean over the samples tied with it, `TIE_FRACTION`) and the fraction of steps in
    contact (p > 0)."""

    mean_radius: Float[Array, ""]
    max_radius: Float[Array, ""]
    max_penetration: Float[Array, ""]
    min_penetration: Float[Array, ""]
    contact_fraction: Float[Array, ""]


#: The clearance (m) of the contact-free map: out of reach of any orbit the model can make.
FREE_CLEARANCE = 1.0


class PeriodicOrbitResidual(eqx.Module):
    """F(u, args) = (Pⁿ(y; λ) − y) / y_scale for u = (y / y_scale, u_λ): `period`
    revolutions of the fixed-step scheme of `contact` (`steps_per_rev` a revolution), with
    λ the field `param` of `RotorParams` (`"E_coating"`: E1 = E2) or `"omega"`; `contact`
    one of `MAP_CONTACTS`, or `"none"` for the map without contact (the features still
    measure p against the model's δ0). Hashable:
    `continue_branch` compiles once per setting, not per value."""

    param: str = eqx.field(static=True, default="omega")
    period: int = eqx.field(static=True, default=1)
    steps_per_rev: int = eqx.field(static=True, default=256)
    contact: str = eqx.field(static=True, default="smooth")

    def model(self, u, args: MapArgs):
        """(coefficients, ω, y) at u, unscaled."""
        y, lam = args.unscale(u)
        if self.param == "omega":
            return Coefficients.from_params(args.params), lam, y
        return Coefficients.from_params(with_field(args.params, self.param, lam)), args.omega, y

    def scheme(self, epsilon):
        """The fixed-step scheme of `contact`; `"none"`, the contact-free map, is the smoothed
        law's with the clearance moved out of reach (`FREE_CLEARANCE`)."""
        return map_scheme("smooth" if self.contact == "none" else self.contact, epsilon)

    def orbit(self, u, args: MapArgs) -> tuple[Float[Array, "8"], OrbitFeatures]:
        """Pⁿ(y) (unscaled) and the orbit's `OrbitFeatures` on the way."""
        coeffs, omega, y = self.model(u, args)
        clearance = coeffs.delta0
        if self.contact == "none":
            coeffs = eqx.tree_at(lambda c: c.delta0, coeffs, jnp.asarray(FREE_CLEARANCE))
        cfg = SolverConfig(samples_per_rev=self.steps_per_rev, epsilon=args.epsilon)
        step, _ = self.scheme(args.epsilon).stepper(coeffs, omega, self.steps_per_rev, cfg)

        tie = TIE_FRACTION * clearance

        def body(n, carry):
            state, total_r, max_r, max_p, min_p, in_contact = carry
            state = step(n, state)[0]
            radius = jnp.hypot(state[0], state[1])
            p = penetration(stack_state(state), clearance)
            return (state, total_r + radius, jnp.maximum(max_r, radius), _extreme(max_p, p, tie),
                    _extreme(min_p, -p, tie), in_contact + (p > 0))  # fmt: skip

        n_steps = self.period * self.steps_per_rev
        init = (unstack_state(y), 0.0, -jnp.inf, (-jnp.inf, 0, 0.0), (-jnp.inf, 0, 0.0), 0)
        state, total_r, max_r, max_p, min_p, in_contact = jax.lax.fori_loop(0, n_steps, body, init)
        features = OrbitFeatures(total_r / n_steps, max_r, _tied_value(max_p),
                                 -_tied_value(min_p), in_contact / n_steps)  # fmt: skip
        return stack_state(state), features

    def with_aux(self, u, args: MapArgs) -> tuple[Float[Array, "8"], OrbitFeatures]:
        """F(u) and the orbit's features, from one pass over the orbit."""
        y_end, features = self.orbit(u, args)
        return (y_end - args.unscale(u)[0]) / args.y_scale, features

    def __call__(self, u, args: MapArgs):
        return self.with_aux(u, args)[0]


#: Samples of p within this fraction of δ0 of the orbit's extreme are ties (2.5e-15 m at
#: Table 1's δ0): far above the rounding of a circular orbit's p (about 3e-18 m), far below
#: the step-to-step change of p near the peak of any orbit that is not a circle.
TIE_FRACTION = 1e-12


def _extreme(carry, p, tie):
    """The running maximum of p, with the count and the sum of the samples tied with it."""
    top, count, total = carry
    higher, tied = p > top + tie, jnp.abs(p - top) <= tie
    count = jnp.where(higher, 1, jnp.where(tied, count + 1, count))
    total = jnp.where(higher, p, jnp.where(tied, total + p, total))
    return jnp.maximum(top, p), count, total


def _tied_value(carry):
    """The maximum itself, with the mean derivative of the samples tied with it: on a
    circular orbit every step's p is the maximum to the last bits, and the derivative of
    one of them, picked by rounding, would depend on it."""
    top, count, total = carry
    mean = total / count
    return jax.lax.stop_gradient(top) + (mean - jax.lax.stop_gradient(mean))


def grazing_test(features: OrbitFeatures):
    """max p over the orbit (m): zero where a branch without contact touches the clearance."""
    return features.max_penetration


def contact_loss_test(features: OrbitFeatures):
    """min p over the orbit (m): zero where a full-annular rub first loses contact."""
    return features.min_penetration


def residual_from_attrs(attrs, period=None) -> PeriodicOrbitResidual:
    """The residual a `continuation` dataset was continued with (or of another period)."""
    return PeriodicOrbitResidual(attrs["param"], int(period or attrs["period"]),
                                 int(attrs["steps_per_rev"]), attrs["contact"])  # fmt: skip

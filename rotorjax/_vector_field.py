"""The equations of motion, Eq. (26), as a pure vector field for `diffrax.ODETerm`.

The state is y = (z1, y1, z2, y2, z1', y1', z2', y2') (m, m/s): disc, then casing.
"""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._contact import (
    AbstractContact,
    ContactLaw,
    coulomb_components,
    normal_force_per_distance,
    relative_distance,
)
from ._friction import slip_sign, slip_speed
from ._params import RotorParams

STATE_NAMES = ("z1", "y1", "z2", "y2", "dz1", "dy1", "dz2", "dy2")
"""The names of the 8 state components, in order: disc z1, y1 and casing z2, y2 (m), then their
velocities (m/s)."""


class Coefficients(eqx.Module):
    """The constants of Eq. (26), derived once from `RotorParams` for the hot loop."""

    m1: Array
    m2: Array
    unbalance: Array  # e, m (the forcing amplitude is m1 e ω²)
    c_eq: Array
    k_eq: Array
    alpha: Array
    k_s: Array
    c_s: Array
    k_h: Array
    k_c: Array
    chi: Array
    mu: Array
    delta0: Array
    inv_m1: Array  # 1/m1 and 1/m2, so that the hot loop multiplies instead of dividing
    inv_m2: Array
    R1: Array  # disc radius, m (the slip speed R1 ω)
    slip_width: Array  # m/s
    friction: str = eqx.field(static=True, default="paper")

    @classmethod
    def from_params(cls, params: RotorParams) -> "Coefficients":
        return cls(
            m1=params.m1, m2=params.m2, unbalance=params.e, c_eq=params.c_eq,
            k_eq=params.k_eq, alpha=params.alpha, k_s=params.k_s, c_s=params.c_s,
            k_h=params.k_h, k_c=params.k_c, chi=params.chi, mu=params.mu, delta0=params.delta0,
            inv_m1=1 / params.m1, inv_m2=1 / params.m2, R1=params.R1,
            slip_width=params.slip_width, friction=params.friction,
        )  # fmt: skip


def penetration(y: Float[Array, "8"], delta0: ArrayLike) -> Float[Array, ""]:
    """p = √((z1−z2)² + (y1−y2)²) − δ0 (m), Eq. (21).

    **Arguments:**

    - `y`: the state, shape (8,), ordered as `STATE_NAMES` (m, m/s).
    - `delta0`: the clearance δ0 (m).
    """
    return relative_distance(y[0] - y[2], y[1] - y[3]) - delta0


def contact_law(coeffs: Coefficients, contact: AbstractContact | ContactLaw):
    """F_N as a function of p for `contact` (an `AbstractContact`, or a law already built)."""
    if isinstance(contact, AbstractContact):
        return contact.law(coeffs.k_h, coeffs.k_c, coeffs.chi)
    return contact


def rub_forces(
    y: Float[Array, "8"],
    coeffs: Coefficients,
    contact: AbstractContact | ContactLaw,
    omega: ArrayLike | None = None,
) -> tuple[Float[Array, ""], Float[Array, ""], Float[Array, ""]]:
    """(F_N, F_z, F_y) (N): normal force and its components on the disc, Eq. (20)–(25).

    **Arguments:**

    - `y`: the state, shape (8,), ordered as `STATE_NAMES` (m, m/s).
    - `coeffs`: the constants of Eq. (26), `Coefficients.from_params(params)`.
    - `contact`: the contact law, an `ExactContact` or `SmoothContact` (or a `ContactLaw`
      already built from one).
    - `omega`: the spin speed (rad/s); needed by `friction="slip"` only.

    **Returns:** three scalars (N), with Coulomb friction F_T = μ F_N (Eq. 24): against the
    spin (`friction="paper"`) or against the slip speed (`"slip"`, SPEC §5). The casing
    receives (−F_z, −F_y).
    """
    dz, dy = y[0] - y[2], y[1] - y[3]
    law = contact_law(coeffs, contact)
    normal, per_delta = normal_force_per_distance(law, dz, dy, coeffs.delta0)
    if coeffs.friction == "paper":
        return normal, *coulomb_components(dz, dy, per_delta, coeffs.mu)
    if omega is None:
        raise ValueError("rub_forces needs omega (rad/s) for friction='slip'")
    v_s = slip_speed(dz, dy, y[4] - y[6], y[5] - y[7], coeffs.R1, omega)
    sign = slip_sign(v_s, coeffs.slip_width, smooth=law.widths is not None)
    return normal, *coulomb_components(dz, dy, per_delta, coeffs.mu, sign)


def field_components(
    y: tuple[ArrayLike, ...],
    coeffs: Coefficients,
    omega: ArrayLike,
    contact: AbstractContact | ContactLaw,
    forcing: tuple[ArrayLike, ArrayLike],
) -> tuple[Array, ...]:
    """dy/dt of Eq. (26) on the state as a tuple of its 8 components.

    `forcing` is (cos ωt, sin ωt). Under `vmap` each component is its own contiguous batch
    array, which the fixed-step loops rely on to vectorize. Hot loops pass `contact` as a
    `ContactLaw` built once outside the loop.
    """
    z1, y1, z2, y2, vz1, vy1, vz2, vy2 = y
    _, f_z, f_y = rub_forces(y, coeffs, contact, omega)
    cos_wt, sin_wt = forcing
    shaft = _shaft_stiffness(coeffs, z1, y1)
    az1 = _disc_acceleration(coeffs, omega, shaft, z1, vz1, f_z, cos_wt)
    ay1 = _disc_acceleration(coeffs, omega, shaft, y1, vy1, f_y, sin_wt)
    az2 = _casing_acceleration(coeffs, z2, vz2, f_z)
    ay2 = _casing_acceleration(coeffs, y2, vy2, f_y)
    return vz1, vy1, vz2, vy2, az1, ay1, az2, ay2


def _shaft_stiffness(coeffs, z1, y1):
    """k_eq + α r², the shaft's restoring force per displacement (N/m), Eq. (18)."""
    return coeffs.k_eq + coeffs.alpha * (z1 * z1 + y1 * y1)


def _disc_acceleration(coeffs, omega, shaft, x, v, force, phase):
    """The disc's lines of Eq. (26) (m/s²), for one axis or for both as pairs: x, v and
    `force` its displacement, velocity and rub force, `phase` cos ωt or sin ωt."""
    unbalance = coeffs.m1 * coeffs.unbalance * omega**2
    return (unbalance * phase - coeffs.c_eq * v - shaft * x + force) * coeffs.inv_m1


def _casing_acceleration(coeffs, x, v, force):
    """The casing's lines of Eq. (26) (m/s²), for one axis or both as pairs; it receives
    −`force`."""
    return (-coeffs.c_s * v - coeffs.k_s * x - force) * coeffs.inv_m2


def coefficient_field(
    t: ArrayLike,
    y: Float[Array, "8"],
    coeffs: Coefficients,
    omega: ArrayLike,
    contact: AbstractContact,
    forcing: tuple[ArrayLike, ArrayLike] | None = None,
) -> Float[Array, "8"]:
    """dy/dt of Eq. (26) from precomputed `Coefficients`, on the state as one (8,) array.

    `forcing` optionally gives (cos ωt, sin ωt) when the caller already has them. The same
    equations as `field_components`, written on pairs: (F_z, F_y) enter as one (2,) array,
    so that under `vmap` XLA evaluates the contact law once a call and not once for each of
    the four accelerations it enters (the event path's step, BENCHMARKS.md).
    """
    if forcing is None:
        forcing = (jnp.cos(omega * t), jnp.sin(omega * t))
    _, f_z, f_y = rub_forces(y, coeffs, contact, omega)
    force = jnp.stack([f_z, f_y])
    shaft = _shaft_stiffness(coeffs, y[0], y[1])
    disc = _disc_acceleration(coeffs, omega, shaft, y[:2], y[4:6], force, jnp.stack(forcing))
    casing = _casing_acceleration(coeffs, y[2:4], y[6:], force)
    return jnp.concatenate([y[4:], disc, casing])


def vector_field(
    t: ArrayLike,
    y: Float[Array, "8"],
    args: tuple[RotorParams, ArrayLike, AbstractContact],
) -> Float[Array, "8"]:
    """dy/dt of Eq. (26) for `diffrax.ODETerm`.

    **Arguments:**

    - `t`: time (s).
    - `y`: the state, shape (8,), ordered as `STATE_NAMES` (m, m/s).
    - `args`: (params, omega, contact): the `RotorParams`, the rotational speed (rad/s) and
      an `ExactContact` or `SmoothContact`.

    **Returns:** dy/dt, shape (8,) (m/s, m/s²).
    """
    params, omega, contact = args
    return coefficient_field(t, y, Coefficients.from_params(params), omega, contact)

"""The geometrically nonlinear shaft under axial load (Eq. 16, 18, 27)."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

#: Coefficient of the buckling load in Eq. (27), P0 = 9.870 E I / l².
BUCKLING_COEFFICIENT = 9.870


def second_moment_of_area(r: ArrayLike) -> Float[Array, "..."]:
    """I = π r⁴ / 4 (m⁴) for a solid circular shaft of radius r (m)."""
    return jnp.pi * jnp.asarray(r) ** 4 / 4


def cross_section_area(r: ArrayLike) -> Float[Array, "..."]:
    """A = π r² (m²)."""
    return jnp.pi * jnp.asarray(r) ** 2


def buckling_load(E: ArrayLike, r: ArrayLike, l: ArrayLike) -> Float[Array, "..."]:
    """Static buckling load P0 = 9.870 E I / l² (N), Eq. (27)."""
    return BUCKLING_COEFFICIENT * E * second_moment_of_area(r) / jnp.asarray(l) ** 2


def linear_stiffness(E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike) -> Float[Array, "..."]:
    """k_eq = E I π⁴ / (2 l³) − N π² / (2 l) (N/m), Eq. (16)."""
    l = jnp.asarray(l)
    return E * second_moment_of_area(r) * jnp.pi**4 / (2 * l**3) - N * jnp.pi**2 / (2 * l)


def cubic_stiffness(E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike) -> Float[Array, "..."]:
    """α = (E A + N) · 3 π⁴ / (16 l³) (N/m³), Eq. (16)."""
    return (E * cross_section_area(r) + N) * 3 * jnp.pi**4 / (16 * jnp.asarray(l) ** 3)


def restoring_force(
    delta_r: ArrayLike,
    k_eq: ArrayLike,
    alpha: ArrayLike,
    c_eq: ArrayLike = 0.0,
    delta_r_dot: ArrayLike = 0.0,
) -> Float[Array, "..."]:
    """F = k_eq δr + α δr³ + c_eq δr' (N), Eq. (18); δr is the disc's radial displacement (m)."""
    delta_r = jnp.asarray(delta_r)
    return k_eq * delta_r + alpha * delta_r**3 + c_eq * jnp.asarray(delta_r_dot)

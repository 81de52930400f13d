"""The geometrically nonlinear shaft under axial load (Eq. 16, 18, 27), and the beam-column
and Galerkin formulas that Fig. 6 compares Eq. (16) with."""

from fractions import Fraction
from math import factorial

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
    """Static buckling load P0 = 9.870 E I / l² (N), Eq. (27).

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).

    All broadcast against each other.
    """
    return BUCKLING_COEFFICIENT * E * second_moment_of_area(r) / jnp.asarray(l) ** 2


def linear_stiffness(E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike) -> Float[Array, "..."]:
    """k_eq = E I π⁴ / (2 l³) − N π² / (2 l) (N/m), Eq. (16).

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).
    - `N`: the compressive axial load (N).

    All broadcast against each other.
    """
    l = jnp.asarray(l)
    return E * second_moment_of_area(r) * jnp.pi**4 / (2 * l**3) - N * jnp.pi**2 / (2 * l)


def cubic_stiffness(E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike) -> Float[Array, "..."]:
    """α = (E A + N) · 3 π⁴ / (16 l³) (N/m³), Eq. (16).

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).
    - `N`: the compressive axial load (N).

    All broadcast against each other.
    """
    return (E * cross_section_area(r) + N) * 3 * jnp.pi**4 / (16 * jnp.asarray(l) ** 3)


def restoring_force(
    delta_r: ArrayLike,
    k_eq: ArrayLike,
    alpha: ArrayLike,
    c_eq: ArrayLike = 0.0,
    delta_r_dot: ArrayLike = 0.0,
) -> Float[Array, "..."]:
    """F = k_eq δr + α δr³ + c_eq δr' (N), Eq. (18).

    **Arguments:**

    - `delta_r`: δr, the disc's radial displacement √(z1² + y1²) of Eq. (19) (m).
    - `k_eq`: the linear stiffness (N/m).
    - `alpha`: the cubic stiffness (N/m³).
    - `c_eq`: the damping (N·s/m; default 0, the static force).
    - `delta_r_dot`: δr' (m/s).

    All broadcast against each other.
    """
    delta_r = jnp.asarray(delta_r)
    return k_eq * delta_r + alpha * delta_r**3 + c_eq * jnp.asarray(delta_r_dot)


# --- beyond Eq. (16): the beam-column and the Galerkin cubic term of Fig. 6 ------------------
#
# With u = (l/2)√(N/EI) the beam-column parameter (u = π/2 at the Euler load π² E I/l²), the
# closed forms below are entire functions of q = u² = N l²/(4 E I). They are evaluated as power
# series in q: exact at N = 0, free of the cancellation of tan u − u at small u, differentiable
# through N = 0, and valid for tension (q < 0) too.

_N_TERMS = 24  # enough for the series below to round-off at |q| ≤ π²/4


def _coefficients(term) -> tuple[float, ...]:
    return tuple(float(term(j)) for j in range(_N_TERMS))


# cos u = Σ (−q)ʲ/(2j)!
_COS = _coefficients(lambda j: Fraction((-1) ** j, factorial(2 * j)))
# χ(u) cos u = 3 (sin u − u cos u)/u³ = Σ 6 (j+1) (−q)ʲ/(2j+3)!
_CHI_COS = _coefficients(lambda j: Fraction(6 * (j + 1) * (-1) ** j, factorial(2 * j + 3)))
# (120/t⁴) (1 + ½ cos t − (3/2) sin t/t) at t = 2u: Σ 120 (j+1) (−4q)ʲ/(2j+5)!
_MEMBRANE = _coefficients(lambda j: Fraction(120 * (j + 1) * (-4) ** j, factorial(2 * j + 5)))


def _power_series(coefficients: tuple[float, ...], q: Array) -> Array:
    value = jnp.zeros_like(q)
    for c in reversed(coefficients):
        value = value * q + c
    return value


def _beam_column_q(E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike) -> Array:
    """q = u² = N l²/(4 E I), the squared beam-column parameter (N > 0 compressive)."""
    return jnp.asarray(N, dtype=float) * jnp.asarray(l) ** 2 / (4 * E * second_moment_of_area(r))


def beam_column_stiffness(
    E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike
) -> Float[Array, "..."]:
    """Midspan stiffness P/δ (N/m) of a pinned–pinned shaft carrying a compressive axial force N
    (N < 0: tension) under a midspan point load P, from the exact beam-column deflection:

    k = 48 E I/l³ / χ(u), χ(u) = 3 (tan u − u)/u³, u = (l/2)√(N/EI)

    (Timoshenko & Gere, Theory of Elastic Stability, ch. 1). χ(0) = 1, and k → 0 at the Euler
    load N = π² E I/l². Compare Eq. (16)'s one-sine-mode k_eq = E I π⁴/(2 l³) − N π²/(2 l).

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).
    - `N`: the axial force (N; > 0 compressive, < 0 tension).
    """
    q = _beam_column_q(E, r, l, N)
    EI = E * second_moment_of_area(r)
    return 48 * EI / jnp.asarray(l) ** 3 * (_power_series(_COS, q) / _power_series(_CHI_COS, q))


def sine_mode_cubic_stiffness(E: ArrayLike, r: ArrayLike, l: ArrayLike) -> Float[Array, "..."]:
    """α = E A π⁴/(8 l³) (N/m³): the von Kármán (membrane) cubic term of a one-sine-mode
    Galerkin shape, w = δr sin(πx/l), with both ends held axially (uniform axial force).

    Eq. (16)'s (E A + N) 3π⁴/(16 l³) is 1.5 (1 + N/EA) times this: 3π⁴/16 follows if the
    axial displacement is set to zero instead, so that ½w'² varies along the shaft.

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).
    """
    return E * cross_section_area(r) * jnp.pi**4 / (8 * jnp.asarray(l) ** 3)


def galerkin_cubic_stiffness(
    E: ArrayLike, r: ArrayLike, l: ArrayLike, N: ArrayLike
) -> Float[Array, "..."]:
    """α (N/m³) of von Kármán theory at small δr, with the exact linear (beam-column) shape
    under a midspan load and a compressive axial force N (N < 0: tension), ends held axially.

    The axial force is uniform, so the membrane energy is ½ (EA/l) (½∫w'² dx)². With the
    midspan deflection δ = P/k (`beam_column_stiffness`) and ∫w'² dx = Φ δ²/l:

    α = E A Φ²/(2 l³), Φ = 4 u² (1 − 2 tan u/u + (½ + sin 2u/(4u))/cos² u)/(tan u − u)²,

    u = (l/2)√(N/EI). At N = 0 the shape is the static one, Φ = 4.8 and α = 11.52 E A/l³.
    Accurate to round-off for |N| ≤ π² E I/l² (the Euler load).

    **Arguments:**

    - `E`, `r`, `l`: the shaft's elastic modulus (Pa), radius (m) and length (m).
    - `N`: the axial force (N; > 0 compressive, < 0 tension).
    """
    q = _beam_column_q(E, r, l, N)
    EA = E * cross_section_area(r)
    shape = _power_series(_MEMBRANE, q) / _power_series(_CHI_COS, q) ** 2  # Φ/4.8
    return 11.52 * EA / jnp.asarray(l) ** 3 * shape**2

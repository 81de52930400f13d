"""The four-stage coated contact law (Eq. 20–25), exact and smoothed.

Penetration is p = δ − δ0 (m). The stages are no rub (p < 0), low rub (0 ≤ p < p1), rub
(p1 ≤ p < p2) and high rub (p ≥ p2). In the high-rub stage the coating (Hertz, k_h δ_h^{3/2})
and the casing (linear, k_c δ_c) act as springs in series with δ_h + δ_c = p.
"""

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

#: χ, the "minor penetration" fraction of Eq. (20).
CHI = 0.01


def hertz_stiffness(
    E1: ArrayLike, E2: ArrayLike, nu1: ArrayLike, nu2: ArrayLike, R_star: ArrayLike
) -> Float[Array, "..."]:
    """k_h = (4/3) E* √R* (N/m^1.5), with 1/E* = (1−ν1²)/E1 + (1−ν2²)/E2 (SPEC §2.1)."""
    E_star = 1.0 / ((1 - nu1**2) / E1 + (1 - nu2**2) / E2)
    return 4.0 / 3.0 * E_star * jnp.sqrt(R_star)


def low_rub_coefficient(chi: ArrayLike = CHI) -> Float[Array, ""]:
    """C_low of Eq. (20): 2√27/√χ − (54/χ) ln(√27+√χ) + (54/χ) ln √27."""
    chi = jnp.asarray(chi)
    s27 = jnp.sqrt(27.0)
    return 2 * s27 / jnp.sqrt(chi) - 54 / chi * (jnp.log(s27 + jnp.sqrt(chi)) - jnp.log(s27))


def rub_coefficient(chi: ArrayLike = CHI) -> Float[Array, ""]:
    """C_mid of Eq. (20): 2(4^{3/2} − χ^{3/2}) / (3√27(4−χ) + 2(4^{3/2} − χ^{3/2}))."""
    chi = jnp.asarray(chi)
    num = 2 * (4**1.5 - chi**1.5)
    return num / (3 * jnp.sqrt(27.0) * (4 - chi) + num)


def stage_thresholds(
    k_h: ArrayLike, k_c: ArrayLike, chi: ArrayLike = CHI
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """(p1, p2) (m): p1 = χ k_c²/(27 k_h²), p2 = (2/√27 + 1)·4 k_c²/(27 k_h²), Eq. (20)."""
    scale = jnp.asarray(k_c) ** 2 / (27 * jnp.asarray(k_h) ** 2)
    return chi * scale, (2 / jnp.sqrt(27.0) + 1) * 4 * scale


# ---------------------------------------------------------------------------------------
# The coating's share δ_h of the penetration. With s = √δ_h, (k_h/k_c) s³ + s² = p; with
# u = (k_h/k_c) s and q = (k_h/k_c)² p this is the dimensionless cubic u³ + u² = q.


def coating_share_closed_form(
    penetration: ArrayLike, k_h: ArrayLike, k_c: ArrayLike
) -> Float[Array, "..."]:
    """δ_h (m) by Cardano's formula exactly as Eq. (22)–(23) write it.

    Real only for p ≥ 4 k_c²/(27 k_h²), which holds in the high-rub stage (p ≥ p2).
    """
    p = jnp.asarray(penetration)
    disc = p * (27 * p * k_h**2 - 4 * k_c**2)
    f = jnp.cbrt(k_c * (27 * p * k_h**2 - 2 * k_c**2 + 3 * jnp.sqrt(3.0) * jnp.sqrt(disc) * k_h))
    return (
        4 ** (1 / 3) * f / (6 * k_h) + k_c**2 * 4 ** (2 / 3) / (6 * k_h * f) - k_c / (3 * k_h)
    ) ** 2


@jax.custom_jvp
def _cubic_root_squared(q):
    """w = u² for the positive root u of u³ + u² = q (q ≥ 0)."""
    # Trigonometric/hyperbolic Cardano for the start, polished by one Newton step.
    x = 13.5 * q - 1.0
    x_hyp = jnp.maximum(x, 1.0)
    c = jnp.cbrt(x_hyp + jnp.sqrt(x_hyp**2 - 1.0))
    u_hyp = (c + 1.0 / c - 1.0) / 3.0
    u_trig = (2.0 * jnp.cos(jnp.arccos(jnp.clip(x, -1.0, 1.0)) / 3.0) - 1.0) / 3.0
    u = jnp.where(x >= 1.0, u_hyp, u_trig)
    slope = u * (3 * u + 2)
    u = jnp.where(slope > 0, u - (u * u * (u + 1) - q) / jnp.where(slope > 0, slope, 1.0), u)
    return u * u


@_cubic_root_squared.defjvp
def _cubic_root_squared_jvp(primals, tangents):
    (q,), (dq,) = primals, tangents
    w = _cubic_root_squared(q)
    # Implicit derivative of u³ + u² = q: du/dq = 1/(u(3u+2)), so dw/dq = 2/(3u+2).
    return w, 2.0 / (3.0 * jnp.sqrt(w) + 2.0) * dq


@jax.custom_jvp
def _cubic_root_high(q):
    """u, the root of u³ + u² = q, for q ≥ 4/27 (one real root): hyperbolic Cardano, polished
    by one Newton step. The hot path of the high-rub force."""
    x = jnp.maximum(13.5 * q - 1.0, 1.0)
    # cosh(arccosh(x)/3) = (c + 1/c)/2 with c = (x + √(x²−1))^{1/3}.
    c = jnp.cbrt(x + jnp.sqrt(x * x - 1.0))
    u = (c + 1.0 / c - 1.0) / 3.0
    return u - (u * u * (u + 1) - q) / (u * (3 * u + 2))


@_cubic_root_high.defjvp
def _cubic_root_high_jvp(primals, tangents):
    (q,), (dq,) = primals, tangents
    u = _cubic_root_high(q)
    return u, dq / (u * (3 * u + 2))


def coating_share(penetration: ArrayLike, k_h: ArrayLike, k_c: ArrayLike) -> Float[Array, "..."]:
    """δ_h (m), the coating's share of a penetration p ≥ 0 (m), by a robust root of the cubic.

    Valid for every p ≥ 0 and differentiated implicitly, so its derivatives are exact.
    """
    ratio = jnp.asarray(k_h) / jnp.asarray(k_c)
    return _cubic_root_squared(ratio**2 * jnp.asarray(penetration)) / ratio**2


def _high_rub_force(p, k_h, k_c, share):
    # k_c k_h √δ_h / (k_c + k_h √δ_h) · p, with u = (k_h/k_c)√δ_h: k_c u/(1+u) p.
    # Only called for p ≥ p2, where q = (k_h/k_c)² p ≥ 0.2 > 4/27.
    ratio = k_h / k_c
    if share == "robust":
        u = _cubic_root_high(ratio**2 * p)
    else:
        u = ratio * jnp.sqrt(coating_share_closed_form(p, k_h, k_c))
    return k_c * u / (1 + u) * p


def _stage_forces(k_h, k_c, chi, share):
    c_low = low_rub_coefficient(chi)
    c_mid = rub_coefficient(chi)

    def low(p):
        # p^{3/2} as p √p, with the √ kept off 0 so that the gradient at p = 0 is 0, not NaN.
        positive = p > 0
        return jnp.where(positive, c_low * k_h * p * jnp.sqrt(jnp.where(positive, p, 1.0)), 0.0)

    def mid(p):
        return c_mid * k_c * p

    def high(p):
        return _high_rub_force(p, k_h, k_c, share)

    return low, mid, high


CoatingShareMethod = Literal["robust", "closed_form"]


def normal_force(
    penetration: ArrayLike,
    k_h: ArrayLike,
    k_c: ArrayLike,
    chi: ArrayLike = CHI,
    *,
    epsilon: ArrayLike | None = None,
    coating_share_method: CoatingShareMethod = "robust",
) -> Float[Array, "..."]:
    """Normal rub force F_N (N) at penetration p = δ − δ0 (m), Eq. (20).

    With `epsilon=None` this is the exact piecewise law, jumps at p1 and p2 included. With a
    width `epsilon` (m) it is the smoothed law: C², nondecreasing, zero for p ≤ −ε, and equal
    to the exact law wherever p is more than ε from every stage boundary.
    """
    if coating_share_method not in ("robust", "closed_form"):
        raise ValueError(
            f"coating_share_method={coating_share_method!r}: must be 'robust' or 'closed_form'"
        )
    p = jnp.asarray(penetration)
    k_h, k_c, chi = jnp.asarray(k_h), jnp.asarray(k_c), jnp.asarray(chi)
    if epsilon is None:
        return _exact_normal_force(p, k_h, k_c, chi, coating_share_method)
    return _smooth_normal_force(p, k_h, k_c, chi, jnp.asarray(epsilon), coating_share_method)


def _exact_normal_force(p, k_h, k_c, chi, share):
    p1, p2 = stage_thresholds(k_h, k_c, chi)
    low, mid, high = _stage_forces(k_h, k_c, chi, share)
    # Each stage is evaluated on its own domain so that unused branches stay finite under grad.
    force = jnp.where(p < p1, low(jnp.clip(p, 0.0, p1)), mid(jnp.clip(p, p1, p2)))
    force = jnp.where(p < p2, force, high(jnp.maximum(p, p2)))
    return jnp.where(p < 0, 0.0, force)


# C² smooth step S on [−1, 1] (smootherstep) and its integral R, a smooth positive part:
# R(x) = 0 for x ≤ −1, R(x) = x for x ≥ 1, R' = S ≥ 0.


def _smooth_step(x):
    t = jnp.clip((x + 1) / 2, 0.0, 1.0)
    return t**3 * (t * (6 * t - 15) + 10)


def _smooth_ramp(x):
    t = jnp.clip((x + 1) / 2, 0.0, 1.0)
    inner = 2 * t**4 * (t * (t - 3) + 2.5)
    return jnp.where(x >= 1, x, inner)


def _smooth_max(x, bound, width):
    """max(x, bound) with its corner rounded over [bound − width, bound + width]."""
    z = (x - bound) / width
    return jnp.where(z >= 1, x, bound + width * _smooth_ramp(z))


def _smooth_min(x, bound, width):
    """min(x, bound) with its corner rounded over [bound − width, bound + width]."""
    z = (bound - x) / width
    return jnp.where(z >= 1, x, bound - width * _smooth_ramp(z))


def _smooth_normal_force(p, k_h, k_c, chi, epsilon, share):
    p1, p2 = stage_thresholds(k_h, k_c, chi)
    low, mid, high = _stage_forces(k_h, k_c, chi, share)
    # Widths at the inner boundaries never exceed half a stage, so the stages cannot overlap.
    eps1 = jnp.minimum(epsilon, p1 / 2)
    eps2 = jnp.minimum(epsilon, (p2 - p1) / 2)
    # Smoothed positive part of p: contact begins at p = −ε and the onset is C³.
    rho = _smooth_max(p, 0.0, epsilon)
    # Telescoping sum over the stages; each stage function is frozen outside its own domain,
    # so every term is a product of nonnegative nondecreasing functions of p.
    low_part = low(_smooth_min(rho, p1, eps1))
    mid_part = mid(_smooth_max(_smooth_min(rho, p2, eps2), p1, eps1)) - low(p1)
    high_part = high(_smooth_max(rho, p2, eps2)) - mid(p2)
    return (
        low_part
        + _smooth_step((rho - p1) / eps1) * mid_part
        + _smooth_step((rho - p2) / eps2) * high_part
    )


def friction_force(normal: ArrayLike, mu: ArrayLike) -> Float[Array, "..."]:
    """Coulomb friction F_T = μ F_N (N), Eq. (24)."""
    return jnp.asarray(mu) * normal


def relative_distance(dz: ArrayLike, dy: ArrayLike) -> Float[Array, "..."]:
    """δ = √(dz² + dy²) (m), with a zero (not NaN) gradient at δ = 0, Eq. (21)."""
    r2 = jnp.asarray(dz) ** 2 + jnp.asarray(dy) ** 2
    positive = r2 > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, r2, 1.0)), 0.0)


def contact_force_components(
    dz: ArrayLike, dy: ArrayLike, normal: ArrayLike, tangential: ArrayLike
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """(F_z, F_y) (N) on the disc, Eq. (25); dz = z1 − z2, dy = y1 − y2 (m).

    The casing receives (−F_z, −F_y). Both are zero, with finite gradients, at δ = 0.
    """
    delta = relative_distance(dz, dy)
    inv = jnp.where(delta > 0, 1.0 / jnp.where(delta > 0, delta, 1.0), 0.0)
    f_z = (tangential * dy - normal * dz) * inv
    f_y = -(normal * dy + tangential * dz) * inv
    return f_z, f_y


class AbstractContact(eqx.Module):
    """A contact law F_N(p) used by the vector field."""

    def normal_force(self, penetration, k_h, k_c, chi):
        raise TypeError(f"{type(self).__name__} must implement normal_force")


class ExactContact(AbstractContact):
    """The exact piecewise law of Eq. (20), with δ_h by `coating_share_method`."""

    coating_share_method: CoatingShareMethod = eqx.field(static=True, default="robust")

    def normal_force(self, penetration, k_h, k_c, chi):
        return normal_force(
            penetration, k_h, k_c, chi, coating_share_method=self.coating_share_method
        )


#: Default smoothing width ε (m) of `SmoothContact`.
DEFAULT_EPSILON = 1e-6


class SmoothContact(AbstractContact):
    """The smoothed law, C² everywhere, with width `epsilon` (m)."""

    epsilon: Float[Array, ""] = eqx.field(
        converter=lambda x: jnp.asarray(x, dtype=float), default=DEFAULT_EPSILON
    )

    def __check_init__(self):
        if not isinstance(self.epsilon, jax.core.Tracer) and not bool(jnp.all(self.epsilon > 0)):
            raise ValueError(
                f"SmoothContact.epsilon = {self.epsilon} is not allowed: must be > 0 (m)"
            )

    def normal_force(self, penetration, k_h, k_c, chi):
        return normal_force(penetration, k_h, k_c, chi, epsilon=self.epsilon)

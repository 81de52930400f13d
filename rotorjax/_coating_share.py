"""The coating's share δ_h of a penetration p (Eq. 22–23): the closed form, and a robust root.

With s = √δ_h, (k_h/k_c) s³ + s² = p; with u = (k_h/k_c) s and q = (k_h/k_c)² p this is the
dimensionless cubic u³ + u² = q.
"""

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float


def coating_share_closed_form(
    penetration: ArrayLike, k_h: ArrayLike, k_c: ArrayLike
) -> Float[Array, "..."]:
    """δ_h (m) by Cardano's formula exactly as Eq. (22)–(23) write it.

    **Arguments:**

    - `penetration`: p = δ − δ0 (m), any shape.
    - `k_h`: the coating's Hertz stiffness (N/m^1.5).
    - `k_c`: the casing's structural stiffness (N/m).

    Real only for p ≥ 4 k_c²/(27 k_h²), which holds in the high-rub stage (p ≥ p2); NaN
    below.
    """
    p = jnp.asarray(penetration)
    disc = p * (27 * p * k_h**2 - 4 * k_c**2)
    f = jnp.cbrt(k_c * (27 * p * k_h**2 - 2 * k_c**2 + 3 * jnp.sqrt(3.0) * jnp.sqrt(disc) * k_h))
    return (
        4 ** (1 / 3) * f / (6 * k_h) + k_c**2 * 4 ** (2 / 3) / (6 * k_h * f) - k_c / (3 * k_h)
    ) ** 2


#: High 32 bits of a float64 cube-root first guess: (high word of x) / 3 + this constant is
#: within a few per cent of the high word of x^{1/3} for every positive normal x.
_CBRT_MAGIC_HIGH = 0x2A9F7893


def _cbrt_positive(x):
    """x^{1/3} to about 1e-14 relative for 1e-100 ≤ x ≤ 1e100: a first guess from the high
    word of x (exponent divided by 3) and two Halley steps. The callers polish it with a
    Newton step on their cubic. Unlike `jnp.cbrt` (a libm call) it vectorizes inside fused
    loops: all its integer work is 32-bit, with the division done in floating point."""
    high = jax.lax.shift_right_logical(jax.lax.bitcast_convert_type(x, jnp.int64), 32)
    third = (high.astype(jnp.int32).astype(x.dtype) * (1 / 3)).astype(jnp.int32)
    guess = jax.lax.shift_left((third + _CBRT_MAGIC_HIGH).astype(jnp.int64), 32)
    c = jax.lax.bitcast_convert_type(guess, x.dtype)
    for _ in range(2):
        c3 = c * c * c
        c = c * (c3 + 2 * x) / (2 * c3 + x)
    return c


@jax.custom_jvp
def _cubic_root_squared(q):
    """w = u² for the positive root u of u³ + u² = q (q ≥ 0)."""
    # Trigonometric/hyperbolic Cardano for the start, polished by one Newton step.
    x = 13.5 * q - 1.0
    x_hyp = jnp.maximum(x, 1.0)
    c = _cbrt_positive(x_hyp + jnp.sqrt(x_hyp**2 - 1.0))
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
    c = _cbrt_positive(x + jnp.sqrt(x * x - 1.0))
    u = (c + 1.0 / c - 1.0) / 3.0
    return u - (u * u * (u + 1) - q) / (u * (3 * u + 2))


@_cubic_root_high.defjvp
def _cubic_root_high_jvp(primals, tangents):
    (q,), (dq,) = primals, tangents
    u = _cubic_root_high(q)
    return u, dq / (u * (3 * u + 2))


def coating_share(penetration: ArrayLike, k_h: ArrayLike, k_c: ArrayLike) -> Float[Array, "..."]:
    """δ_h (m), the coating's share of a penetration p ≥ 0 (m), by a robust root of the cubic.

    **Arguments:**

    - `penetration`: p = δ − δ0 (m), >= 0, any shape.
    - `k_h`: the coating's Hertz stiffness (N/m^1.5).
    - `k_c`: the casing's structural stiffness (N/m).

    The root of (k_h/k_c) s³ + s² = p, s = √δ_h, that Eq. (22)–(23) write in closed form.
    Valid for every p ≥ 0 and differentiated implicitly, so its derivatives are exact.
    """
    ratio = jnp.asarray(k_h) / jnp.asarray(k_c)
    return _cubic_root_squared(ratio**2 * jnp.asarray(penetration)) / ratio**2

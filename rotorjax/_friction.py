"""The friction laws' kinematics: the slip speed at the contact point and its regularised
sign (SPEC §5), for `RotorParams(friction="slip")`."""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ._contact import relative_distance


def slip_speed(
    dz: ArrayLike, dy: ArrayLike, dvz: ArrayLike, dvy: ArrayLike, R1: ArrayLike, omega: ArrayLike
) -> Float[Array, "..."]:
    """v_s = R1 ω + Re[(ż − ẇ) conj(t)] (m/s): the slip speed of the disc surface against
    the casing at the contact point, t the counter-clockwise tangent (SPEC §5).

    **Arguments:**

    - `dz`, `dy`: z1 − z2 and y1 − y2 (m), any shape.
    - `dvz`, `dvy`: their rates ż1 − ż2 and ẏ1 − ẏ2 (m/s).
    - `R1`: the disc radius (m); `omega`: the spin speed ω (rad/s).

    At δ = 0 the tangent is undefined and v_s = R1 ω.
    """
    delta = relative_distance(dz, dy)
    positive = delta > 0
    whirl = (jnp.asarray(dz) * dvy - jnp.asarray(dy) * dvz) / jnp.where(positive, delta, 1.0)
    return R1 * omega + jnp.where(positive, whirl, 0.0)


def slip_sign(v_s: ArrayLike, width: ArrayLike, smooth: bool = True) -> Float[Array, "..."]:
    """sgn(v_s) of the slip speed `v_s` (m/s, any shape), regularised over `width` w (m/s).

    Smoothed (`smooth` True): v/√(v² + w²), C^∞, within (w/v)²/2 of ±1 for |v| ≫ w.
    Exact law (`smooth` False): ±1 for |v| ≥ w, and v/w inside the band, the documented
    regularisation of rolling (v_s = 0 held) as a viscous stick: its two kinks at |v| = w
    are what the event path locates as slip reversals.
    """
    v_s, width = jnp.asarray(v_s), jnp.asarray(width)
    if smooth:
        return v_s / jnp.sqrt(v_s * v_s + width * width)
    return jnp.clip(v_s / width, -1.0, 1.0)

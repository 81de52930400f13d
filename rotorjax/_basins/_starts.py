"""Sets of starting states for `basins`: a disc-displacement grid and random disturbances."""

import numbers

import jax
import numpy as np
from jaxtyping import Array, Float

from .._vector_field import STATE_NAMES


def _count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise ValueError(f"{name} = {value!r} is not allowed: must be an integer >= 1")
    return int(value)


def _scale(name: str, value, *, positive: bool = False) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not allowed: must be a number") from None
    bad = not np.isfinite(number) or number < 0 or (positive and number == 0)
    if bad:
        allowed = "finite and > 0" if positive else "finite and >= 0"
        raise ValueError(f"{name} = {value!r} is not allowed: must be {allowed}")
    return number


def disc_displacement_grid(n: int, radius: float) -> Float[Array, "n*n 8"]:
    """The disc displaced (at rest) over an n × n grid of (z1, y1) in [−`radius`, `radius`]²,
    the casing centred and every velocity 0, at t = 0.

    **Arguments:**

    - `n`: points per axis, >= 1 (n = 1: the single point z1 = y1 = 0, rest).
    - `radius`: the half-width of the square (m), > 0.

    **Returns:** the states, shape (n², 8), ordered as `STATE_NAMES` (m, m/s). Row-major with
    y1 the slow index: start k = i·n + j has y1 = v[i] and z1 = v[j], v = linspace(−radius,
    radius, n), so `states.reshape(n, n, 8)` (or any per-start result reshaped to (n, n))
    is an image with rows along y1 and columns along z1, both ascending.
    """
    n = _count("n", n)
    radius = _scale("radius", radius, positive=True)
    values = np.linspace(-radius, radius, n) if n > 1 else np.zeros(1)
    y1, z1 = np.meshgrid(values, values, indexing="ij")
    states = np.zeros((n * n, len(STATE_NAMES)))
    states[:, STATE_NAMES.index("z1")] = z1.reshape(-1)
    states[:, STATE_NAMES.index("y1")] = y1.reshape(-1)
    return jax.device_put(states)


def random_disturbances(
    n: int,
    *,
    seed: int,
    disc_position: float,
    casing_position: float = 0.0,
    disc_velocity: float = 0.0,
    casing_velocity: float = 0.0,
) -> Float[Array, "n 8"]:
    """`n` random starting states, each component uniform in [−scale, scale], reproducible.

    **Arguments:**

    - `n`: the number of states, >= 1.
    - `seed`: the seed of NumPy's default `Generator` (an integer >= 0); the same seed and
      scales always give the same states.
    - `disc_position`: the scale of z1 and y1 (m), >= 0.
    - `casing_position`: the scale of z2 and y2 (m), >= 0.
    - `disc_velocity`: the scale of z1' and y1' (m/s), >= 0.
    - `casing_velocity`: the scale of z2' and y2' (m/s), >= 0.

    **Returns:** the states, shape (n, 8), ordered as `STATE_NAMES` (m, m/s). The eight
    components are drawn independently; a zero scale gives exactly 0.
    """
    n = _count("n", n)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f"seed = {seed!r} is not allowed: must be an integer >= 0")
    scales = {
        "disc_position": _scale("disc_position", disc_position),
        "casing_position": _scale("casing_position", casing_position),
        "disc_velocity": _scale("disc_velocity", disc_velocity),
        "casing_velocity": _scale("casing_velocity", casing_velocity),
    }
    per_state = np.repeat(list(scales.values()), 2)  # z1 y1, z2 y2, dz1 dy1, dz2 dy2
    unit = np.random.default_rng(int(seed)).uniform(-1.0, 1.0, size=(n, len(STATE_NAMES)))
    return jax.device_put(unit * per_state)

"""Host numbers as JAX arrays, without compiling a program for the conversion."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float


def as_float(x: ArrayLike) -> Float[Array, "..."]:
    """`x` as a float64 JAX array, any shape.

    A host number (a Python or NumPy number or array) is put on the default device as it
    is: `jnp.asarray(x, dtype=float)` would compile a small conversion program in every
    new process (0.03–0.07 s, BENCHMARKS.md, session 31). A JAX array or tracer, or a list
    that holds one, goes through `jnp.asarray`.
    """
    if isinstance(x, jax.Array):  # tracers too
        return jnp.asarray(x, dtype=float)
    try:
        host = np.asarray(x, dtype=np.float64)
    except jax.errors.TracerArrayConversionError:
        return jnp.asarray(x, dtype=float)
    return jax.device_put(host)

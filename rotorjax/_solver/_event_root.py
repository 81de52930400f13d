"""`EventNewton`: the root finder that locates a contact event's time on a step's interpolant.

`optimistix.Newton` solves its update through `lineax`, whose closure-converted operator
rejects the per-device arguments of `jax.shard_map` (JAX 0.10, lineax 0.1). An event's root
find is scalar (the time), so the update is a division: this is Newton's iteration with that
division written out, and the event path can then run on every device.
"""

from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Bool, Float, PyTree, Scalar


class _NewtonState(eqx.Module):
    f: Float[Array, ""]  # the distance at the last iterate
    diff: Float[Array, ""]  # the last update, s
    lower: Float[Array, ""]  # the bracket of the root, s
    upper: Float[Array, ""]
    lower_positive: Bool[Array, ""]  # the distance's sign at `lower`


def _distance(fn, t, args):
    f, aux = fn(t, args)
    return sum(jax.tree_util.tree_leaves(f)), aux


class EventNewton(optx.AbstractRootFinder):
    """Newton's iteration t ← t − f(t)/f′(t) for a scalar time t (s), f′ by forward mode,
    kept inside a bracket of the root.

    The bracket starts as [`lower`, `upper`] (the step's ends, which diffrax passes as
    options) and shrinks to the iterates on each side of the root; an update that would
    leave it, or is not finite, bisects it instead. Where Newton stays inside, its iterates
    are those of `optimistix.Newton`. Stops when the update is below `atol` + `rtol`·|t|
    and |f| below `atol` (the Cauchy test of `optimistix.Newton`). The output f may be a
    pytree of scalars (several event functions, all but the triggered one zero, as diffrax
    passes them): their sum is the distance.
    """

    rtol: Float[Array, ""] | float
    atol: Float[Array, ""] | float
    norm: ClassVar[Callable[[PyTree], Scalar]] = jnp.abs

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        del f_struct, aux_struct, tags
        if jnp.shape(y) != ():
            raise ValueError(f"EventNewton finds scalar roots; y has shape {jnp.shape(y)}")
        dtype = jnp.result_type(y)
        lower = jnp.asarray(options["lower"], dtype)
        upper = jnp.asarray(options["upper"], dtype)
        inf = jnp.full((), jnp.inf, dtype)
        f_lower, _ = _distance(fn, lower, args)
        return _NewtonState(f=inf, diff=inf, lower=lower, upper=upper,
                            lower_positive=f_lower > 0)  # fmt: skip

    def step(self, fn, y, args, options, state, tags):
        del options, tags
        f, slope, aux = jax.jvp(
            lambda t: _distance(fn, t, args), (y,), (jnp.ones_like(y),), has_aux=True
        )
        below = (f > 0) == state.lower_positive  # y is on the lower side of the root
        lower = jnp.where(below, y, state.lower)
        upper = jnp.where(below, state.upper, y)
        newton = y - f / slope
        inside = (newton >= lower) & (newton <= upper)  # False where not finite
        new_y = jnp.where(inside, newton, lower + 0.5 * (upper - lower))
        state = _NewtonState(f=f, diff=new_y - y, lower=lower, upper=upper,
                             lower_positive=state.lower_positive)  # fmt: skip
        return new_y, state, aux

    def terminate(self, fn, y, args, options, state, tags):
        del fn, args, options, tags
        small_step = jnp.abs(state.diff) < self.atol + self.rtol * jnp.abs(y)
        small_value = jnp.abs(state.f) < self.atol
        return small_step & small_value, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        del fn, args, options, state, tags, result
        return y, aux, {}

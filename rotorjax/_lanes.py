"""Branches taken for a whole batch: a `lax.cond` that `vmap` keeps a branch."""

import jax
import jax.numpy as jnp


@jax.custom_batching.custom_vmap
def any_lane(flag):
    """`flag` (bool), reduced with `any` over every batch axis that `vmap` adds: so that a
    `lax.cond` on it stays a branch under `vmap` (taken if some lane needs it) instead of
    becoming a select that computes both sides. Inside `shard_map` the reduction is over
    the device's own lanes: no device waits for another."""
    return flag


@any_lane.def_vmap
def _any_lane_vmap(axis_size, in_batched, flag):
    del axis_size
    return (jnp.any(flag, axis=0) if in_batched[0] else flag), False

"""Batched entry points over every local device: fixed-size chunks, sharded along a 1-D mesh.

Each compiled call runs `chunk` points on each device: the batch of n_devices × chunk points
is sharded along the mesh, and every device runs the same one-device program on its chunk.
One compiled program serves the whole batch: the points are spread evenly over the fewest
calls that `chunk_size` allows, in chunks that fill the CPU's vectors (`chunk_layout`), the
last call padded with the last point (fewer than `VECTOR_LANES` points per device and call),
and the padding dropped. A point's result does not depend on the number of devices or the
chunk, to the last bit, as long as every chunk holds at least two points: a batch of one
compiles to another program, whose last bits differ.

Lanes that run in lockstep (the event path: a lane's contact change makes every lane's
Dopri8 step evaluate its first stage afresh, which may change their last bits) are chunked
as on one device whatever the number of devices (`lockstep=True`), so that each chunk holds
the same points on any number of devices, and their results still do not depend on it.
"""

from functools import partial

import equinox as eqx
import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ._program_cache import disk_cached_jit

#: The most points per device and call, by default: XLA's CPU loops ran 1.6–2.8× faster a
#: point on 208 points a device than on 56 (BENCHMARKS.md).
DEFAULT_CHUNK = 256

#: The default for programs whose lanes run in lockstep, each waiting for the slowest (adaptive
#: steps, optimistix root finds), so their batches stay smaller: W9's event path in full ran
#: in 80 s in chunks of 64, 87 s in chunks of 32 and 135 s in one of 201 a device
#: (BENCHMARKS.md).
DEFAULT_CHUNK_LOCKSTEP = 64

#: float64 lanes of a 512-bit vector (two 256-bit ones): chunks are a multiple of it.
VECTOR_LANES = 8


def chunk_layout(total: int, n_devices: int, chunk_size: int | None = None) -> tuple[int, int]:
    """(chunk, n_calls): `total` points in the fewest calls of at most `chunk_size` (default
    `DEFAULT_CHUNK`) points per device, spread evenly over them.

    Where `chunk_size` and `total` allow, the chunk is a multiple of `VECTOR_LANES`: XLA's CPU
    loops ran 1.3–2× slower a point on 201 points a device than on 200 (BENCHMARKS.md), and
    the padding stays under `VECTOR_LANES` points per device and call. A chunk of several
    points is padded to whole vectors even past a smaller `chunk_size`: a lane past the last
    whole 256-bit vector runs in scalar code with other last bits (on AVX2, the fifth of
    five), and a loop compiled as one kernel (the default, `ROTORJAX_CPU_LOOP_KERNELS`)
    rounds a chunk of two otherwise. It holds at least two points where `chunk_size`
    allows: a batch of one compiles to another program, with other last bits.
    """
    limit = min(chunk_size or DEFAULT_CHUNK, total)
    lanes = VECTOR_LANES if limit >= VECTOR_LANES else 1
    limit -= limit % lanes
    n_calls = -(-total // (n_devices * limit))
    chunk = max(-(-total // (n_devices * n_calls)), min(2, chunk_size or DEFAULT_CHUNK))
    if chunk > 1:
        chunk = -(-chunk // VECTOR_LANES) * VECTOR_LANES
    return chunk, n_calls


def local_mesh() -> Mesh:
    """A 1-D mesh ("batch") of this process's devices."""
    return Mesh(np.array(jax.local_devices()), ("batch",))


def _every_point(point, shared, batched):
    return jax.vmap(point, in_axes=(None, 0))(shared, batched)


@disk_cached_jit
def _sharded_call(point, mesh, shared, batched):
    # check_vma off: the solvers' loops start from constants not marked per-device.
    run = jax.shard_map(partial(_every_point, point), mesh=mesh,
                        in_specs=(PartitionSpec(), PartitionSpec("batch")),
                        out_specs=PartitionSpec("batch"), check_vma=False)  # fmt: skip
    return run(shared, batched)


@disk_cached_jit
def _one_device_call(point, shared, batched):
    return _every_point(point, shared, batched)


@disk_cached_jit(loop_kernels=False)
def _one_device_newton_call(point, shared, batched):
    """`_one_device_call` whose loops stay XLA's CPU thunks (`disk_cached_jit`)."""
    return _every_point(point, shared, batched)


def map_in_chunks(
    point,
    shared,
    batched,
    *,
    then=None,
    chunk_size: int | None = None,
    progress=None,
    shard: bool = True,
    lockstep: bool = False,
    loop_kernels: bool = True,
):
    """`vmap(point, in_axes=(None, 0))(shared, batched)`, run in chunks over every local device.

    **Arguments:**

    - `point`: point(shared, one_point) -> a pytree of arrays; a hashable function (it is
      part of the compiled program's key), pure and traceable.
    - `shared`: a pytree used by every point (e.g. `RotorParams`), replicated.
    - `batched`: a pytree of arrays with a leading batch axis of size n.
    - `then`: None, or (`then_point`, `then_shared`): each chunk then runs
      then_point(then_shared, (one_point, its_output)) as a second program on the same
      devices and chunks; both return dicts, and the result joins them. Inside
      `keep_programs` the second program compiles beside the first
      (`disk_cached_jit.compile_ahead`), and beside its run.
    - `chunk_size`: the most points per device and call (default `DEFAULT_CHUNK`, or
      `DEFAULT_CHUNK_LOCKSTEP` with `lockstep` or without `shard`); the points are spread
      evenly over the calls (`chunk_layout`).
    - `progress`: a callable given the number of points finished after each call, or None.
    - `shard`: shard over the devices. Programs with optimistix root finds inside do not
      trace under `jax.shard_map` (lineax 0.1.1 compares a vector's structure with its
      operator's, shardings included, which differ there: lineax issue #185), so their
      callers pass False: the chunks then run one after another on the default device.
    - `lockstep`: the lanes of a chunk may change each other's last bits (the event path): the
      chunks are then those of one device, `chunk_layout(n, 1, chunk_size)`, whatever the
      number of devices, each call running one on every device (a last call short of
      chunks runs copies of the last point on the rest).
    - `loop_kernels`: False for Newton's programs (shooting, sensitivities; `shard=False`
      only): their loops then stay XLA's CPU thunks, which compile in less time
      (`disk_cached_jit`).

    **Returns:** the outputs as NumPy arrays with the leading batch axis n.
    """
    if shard and not loop_kernels:
        raise ValueError("loop_kernels=False is not allowed with shard=True: Newton's programs "
                         "run on one device")  # fmt: skip
    leaves = jax.tree_util.tree_leaves(batched)
    total = int(leaves[0].shape[0])
    mesh = local_mesh() if shard else Mesh(np.array(jax.local_devices()[:1]), ("batch",))
    default = DEFAULT_CHUNK_LOCKSTEP if lockstep or not shard else DEFAULT_CHUNK
    if lockstep:
        chunk, n_chunks = chunk_layout(total, 1, chunk_size or default)
        n_calls = -(-n_chunks // mesh.size)
    else:
        chunk, n_calls = chunk_layout(total, mesh.size, chunk_size or default)
    per_call = mesh.size * chunk
    index = np.minimum(np.arange(n_calls * per_call), total - 1)  # pad with the last point
    host = jax.tree_util.tree_map(np.asarray, batched)
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    replicated = NamedSharding(mesh, PartitionSpec())
    shared = jax.device_put(shared, replicated)
    if then is not None:
        then_point, then_shared = then[0], jax.device_put(then[1], replicated)
    if shard:
        program, bound = _sharded_call, {"mesh": mesh}
    else:
        program, bound = (_one_device_call if loop_kernels else _one_device_newton_call), {}

    def run(stage_point, stage_shared, inputs):
        out = program(stage_point, **bound, shared=stage_shared, batched=inputs)
        return jax.tree_util.tree_map(np.asarray, out)

    results, done = [], 0
    for k in range(n_calls):
        rows = jax.tree_util.tree_map(lambda x, r=index[k * per_call : (k + 1) * per_call]: x[r],
                                      host)  # fmt: skip
        inputs = jax.device_put(rows, sharding)
        if k == 0 and then is not None:
            _compile_ahead(program, bound, (point, shared, inputs), (then_point, then_shared),
                           rows, sharding)  # fmt: skip
        out = run(point, shared, inputs)
        if then is not None:
            out = {**out, **run(then_point, then_shared, jax.device_put((rows, out), sharding))}
        results.append(out)
        done = min(total, done + per_call)
        if progress is not None:
            progress(done)
    return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs)[:total], *results)


def _compile_ahead(program, bound, first, then, rows, sharding):
    """Inside `keep_programs`, start compiling both programs in threads: `first`'s
    (point, shared, inputs) on a call's inputs, `then`'s (point, shared) on `rows` and
    zeros shaped as the first's output (what a call transfers: NumPy arrays put on
    `sharding`). Nothing where the first's program is kept already."""
    point, shared, inputs = first
    output = program.compile_ahead(point, **bound, shared=shared, batched=inputs)
    if output is None:
        return
    zeros = jax.tree_util.tree_map(lambda s: np.zeros(s.shape, s.dtype), output)
    program.compile_ahead(then[0], **bound, shared=then[1],
                          batched=jax.device_put((rows, zeros), sharding))  # fmt: skip


def runs_in_lockstep(cfg) -> bool:
    """Whether the lanes of a batch of `SolverConfig` `cfg`'s solves may change each other's
    last bits: the event-located exact ones (under `vmap`, a lane's contact change makes
    Dopri8 evaluate every lane's first stage afresh, diffrax's `made_jump`). A chunk of them
    runs as long as its lane with the most steps."""
    return cfg.is_adaptive and cfg.contact in ("exact", "smooth_then_exact")


def point_function(fn, **static):
    """`partial(fn, **static)`, hashable by `fn` and the static values (so that equal
    settings share one compiled program)."""
    return _Point(fn, tuple(sorted(static.items())))


class _Point(eqx.Module):
    fn: object = eqx.field(static=True)
    static: tuple = eqx.field(static=True)

    def __call__(self, shared, batched):
        return partial(self.fn, **dict(self.static))(shared, batched)

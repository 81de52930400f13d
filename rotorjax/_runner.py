"""Run a `GridStudy`: fixed-size chunks of the flattened grid, sharded over the devices.

Every chunk has the same shape (the last one padded, the padding dropped), and one compiled
call runs one chunk on each device of a 1-D mesh: the batch of n_devices × chunk_size points
is sharded along it, so every device always computes a batch of `chunk_size` and the results
do not depend on the number of devices, to the last bit. One compiled function serves the
whole grid. The next call is dispatched before the last one's chunks are written, so store
writes overlap the compute; at most two calls' results are held at any time.
"""

import time
from functools import partial

import jax
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from . import _store
from ._batching import local_mesh
from ._classify import classify
from ._grid import set_fields
from ._limits import UNCHECKED, mask_attrs, violations
from ._simulate import run_simulation, strobe_config
from ._study import IC_AXIS, GridStudy
from ._variables import attrs

#: name: (output that stores it, trailing dims); `status` is always stored. Attributes
#: come from the variables table, plus the fill value of unfinished integer points.
_STORED = {
    "status": (None, ()),
    "contact_fraction": ("diagnostics", ()),
    "max_penetration": ("diagnostics", ()),
    "max_deflection": ("diagnostics", ()),
    "max_normal_force": ("diagnostics", ()),
    "n_contact_changes": ("diagnostics", ()),
    "first_contact_time": ("diagnostics", ()),
    "poincare": ("poincare", ("revolution", "state")),
    "rub_form": ("rub_form", ()),
    "lyapunov": ("lyapunov", ()),
    "chaos_threshold": ("lyapunov", ()),
    "period": ("motion", ()),
    "motion": ("motion", ()),
}
_INTEGER = ("status", "n_contact_changes", "rub_form", "period", "motion", "violations")
VARIABLES = {
    name: (group, dims, {**attrs(name), **({"missing": -1} if name in _INTEGER else {})})
    for name, (group, dims) in _STORED.items()
}
#: With the diagnostics, the validity mask (`rotorjax.Limits`), computed on the host from
#: them as each chunk is written; -1 (`UNCHECKED`) where no chunk has been written yet.
VARIABLES["violations"] = ("diagnostics", (), {**mask_attrs(), "missing": UNCHECKED})


def _point(params, omega, y0, values, *, names, cfg, outputs, n_lyapunov):
    """One grid point: simulate, then the requested diagnostics and classes."""
    params = set_fields(params, names, values)
    sol = run_simulation(params, omega, y0, strobe_config(cfg))
    classes = classify(sol, params, cfg, lyapunov="lyapunov" in outputs, n_lyapunov=n_lyapunov)
    out = {
        "status": sol.status,
        "contact_fraction": sol.contact_fraction,
        "max_penetration": sol.max_penetration,
        "max_deflection": sol.max_deflection,
        "max_normal_force": sol.max_normal_force,
        "n_contact_changes": sol.n_contact_changes,
        "first_contact_time": sol.first_contact_time,
        "poincare": sol.poincare,
        "rub_form": classes.rub_form,
        "lyapunov": classes.lyapunov,
        "chaos_threshold": classes.chaos_threshold,
        "period": classes.period,
        "motion": classes.motion,
    }
    wanted = [n for n, (group, *_) in VARIABLES.items() if group is None or group in outputs]
    return {n: out[n] for n in wanted if n in out}  # `violations` is the host's


def _batch(params, omega, y0, values, **static):
    return jax.vmap(partial(_point, **static), in_axes=(None, 0, 0, 0))(params, omega, y0, values)


def _chunk_index(study: GridStudy, k: int):
    """Flat point indices of chunk k, padded to `chunk_size` with its last point."""
    start = k * study.chunk_size
    stop = min(start + study.chunk_size, study.n_points)
    return np.minimum(np.arange(start, start + study.chunk_size), stop - 1)


def _inputs(study: GridStudy, index):
    """(omega, y0, values of the other axes) at the flat point indices `index`."""
    batch = index.size
    columns = dict(zip(study.dims, np.unravel_index(index, study.shape), strict=True))
    omega = study.axes["omega"][columns["omega"]]
    if IC_AXIS in columns:
        y0 = study.initial_states[columns[IC_AXIS]]
    else:
        y0 = np.zeros((batch, 8))
    names = _param_axes(study)
    values = tuple(study.axes[n][columns[n]] for n in names)
    return omega, y0, values


def _param_axes(study):
    return tuple(n for n in study.dims if n not in ("omega", IC_AXIS))


def run_grid_study(
    study: GridStudy,
    store,
    *,
    progress: bool = True,
    process_index: int | None = None,
    process_count: int | None = None,
) -> dict:
    """Run `study` into the zarr store at `store`, resuming whatever is already there.

    **Arguments:**

    - `study`: the `GridStudy` (see `load_grid_study`).
    - `store`: the zarr store's path; created, or resumed if it holds this study.
    - `progress`: show a progress bar.
    - `process_index`, `process_count`: this process and the number sharing the store
      (default `jax.process_index()` and `jax.process_count()`, e.g. after
      `jax.distributed.initialize`); process i runs the chunks k with k mod count = i.

    Each compiled call runs one chunk of `study.chunk_size` points on each of this
    process's devices, sharded along a 1-D mesh (the last call padded). A chunk's points
    are the study's, on any number of devices: so the event-located exact solves, whose
    lanes run in lockstep, give the same bits too. A store of other settings is refused
    untouched.

    **Returns:** a summary: chunks computed and skipped, failures by status name, wall time
    and time spent writing the store (s), and trajectories computed per second.
    """
    t_start = time.perf_counter()
    index = jax.process_index() if process_index is None else process_index
    count = jax.process_count() if process_count is None else process_count
    if not (isinstance(count, int) and count >= 1 and isinstance(index, int)):
        raise ValueError(f"process {index!r} of {count!r}: need integers, count >= 1")
    if not 0 <= index < count:
        raise ValueError(f"process index {index} is not allowed: must be in [0, {count})")
    exists = _store.check_store(store, study)
    mesh = local_mesh()
    mine = np.arange(index, study.n_chunks, count)
    done = _store.done_mask(_store.open_group(store, writable=False)) if exists else None
    lowered = None
    if done is None or not done[mine].all():
        lowered = _lower(study, mesh)  # traces: model errors surface here, before any write
    if not exists:
        variables = {
            name: (VARIABLES[name][1], info.shape[1:], info.dtype, VARIABLES[name][2])
            for name, info in lowered.out_info.items()
        }
        if "diagnostics" in study.outputs:
            variables["violations"] = ((), (), np.dtype(np.int64), VARIABLES["violations"][2])
        _store.create_store(store, study, variables)
    store_group = _store.open_group(store, writable=True)
    done = _store.done_mask(store_group)
    todo = [int(k) for k in mine if not done[k]]
    skipped = len(mine) - len(todo)

    compile_s, computed_points, write_s, t_loop = 0.0, 0, 0.0, time.perf_counter()
    if todo:
        t0 = time.perf_counter()
        compiled = lowered.compile()
        compile_s = time.perf_counter() - t0
        sizes = np.minimum(study.chunk_size, study.n_points - mine * study.chunk_size)
        bar = _progress_bar(int(sizes.sum()), int(sizes[done[mine]].sum()), progress)
        t_loop = time.perf_counter()
        try:
            computed_points, write_s = _loop(compiled, study, todo, mesh, store_group, bar)
        finally:
            bar.close()
    t_end = time.perf_counter()
    done = _store.done_mask(store_group)
    counts = _store.status_counts(store_group)
    return {
        "store": str(store),
        "points": study.n_points,
        "chunks": study.n_chunks,
        "chunks_computed": len(todo),
        "chunks_skipped": skipped,
        "chunks_missing": int(study.n_chunks - done.sum()),
        "process": f"{index} of {count}",
        "devices": mesh.size,
        "failures": {name: n for name, n in counts.items() if name != "success" and n},
        "compile_s": round(compile_s, 3),
        "wall_s": round(t_end - t_start, 3),
        "store_write_s": round(write_s, 3),
        "trajectories_per_s": round(computed_points / max(t_end - t_loop, 1e-9), 3),
    }


def _lower(study, mesh):
    """The compiled call, lowered: one chunk per device of `mesh`, sharded on its axis."""
    static = dict(
        names=_param_axes(study), cfg=study.config, outputs=study.outputs,
        n_lyapunov=study.n_lyapunov,
    )  # fmt: skip
    batched = NamedSharding(mesh, PartitionSpec("batch"))
    # shard_map: each device runs the one-device program on its own chunk. (check_vma off:
    # the solver's scans start from constants that are not marked per-device.)
    per_device = jax.shard_map(
        partial(_batch, **static), mesh=mesh,
        in_specs=(PartitionSpec(), *[PartitionSpec("batch")] * 3),
        out_specs=PartitionSpec("batch"), check_vma=False,
    )  # fmt: skip
    run = jax.jit(
        per_device,
        in_shardings=(NamedSharding(mesh, PartitionSpec()), batched, batched, batched),
        out_shardings=batched,
    )
    example = _inputs(study, np.zeros(mesh.size * study.chunk_size, dtype=int))
    return run.lower(study.params, *example)


def _loop(compiled, study, todo, mesh, store_group, bar):
    """Run the chunks `todo`, `mesh.size` per call; returns (points written, s spent writing).

    Each call is dispatched before the previous call's chunks are written (JAX dispatches
    asynchronously), so writing overlaps computing."""
    batched = NamedSharding(mesh, PartitionSpec("batch"))
    params = jax.device_put(study.params, NamedSharding(mesh, PartitionSpec()))
    written, write_s, in_flight = 0, 0.0, None
    for first in range(0, len(todo), mesh.size):
        group = todo[first : first + mesh.size]
        padded = group + group[-1:] * (mesh.size - len(group))
        points = np.concatenate([_chunk_index(study, k) for k in padded])
        result = compiled(params, *jax.device_put(_inputs(study, points), batched))
        if in_flight is not None:
            n, t = _finish(store_group, study, *in_flight, bar)
            written, write_s = written + n, write_s + t
        in_flight = (group, result)
    n, t = _finish(store_group, study, *in_flight, bar)
    return written + n, write_s + t


def _finish(store_group, study, chunks, result, bar):
    """Write the chunks of one call's result (chunk j of the call is rows j*chunk_size...).

    Returns (points written, seconds spent writing, not waiting for the result)."""
    host = {name: np.asarray(value) for name, value in result.items()}
    if "diagnostics" in study.outputs:
        points = np.concatenate([_chunk_index(study, k) for k in chunks])
        swept = dict(zip(_param_axes(study), _inputs(study, points)[2], strict=True))
        host["violations"] = violations(
            host["max_deflection"][: points.size], host["max_penetration"][: points.size],
            host["contact_fraction"][: points.size], study.params, at=swept,
        )  # fmt: skip
    t0 = time.perf_counter()
    size, written = study.chunk_size, 0
    for j, k in enumerate(chunks):
        start = k * size
        n_valid = min(size, study.n_points - start)
        rows = {name: value[j * size : j * size + n_valid] for name, value in host.items()}
        _store.write_chunk(store_group, k, start, rows)
        bar.update(n_valid)
        written += n_valid
    return written, time.perf_counter() - t0


def _progress_bar(total, initial, enabled):
    from tqdm.auto import tqdm

    return tqdm(
        total=total, initial=initial, unit="traj", desc="grid", disable=not enabled,
        smoothing=0.1, dynamic_ncols=True,
    )  # fmt: skip

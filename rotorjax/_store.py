"""The labelled store of a grid study: a zarr (v3) group that xarray reads.

The grid is stored flattened, in C order over the study's dimensions, along `point`; each
chunk of the study is one zarr chunk of every variable, so chunks never share a file. A
chunk's entry in `done` (dim `chunk`) is set only after all its variables are written: a
run killed at any moment leaves at worst a chunk that is recomputed. Points not computed
yet read as NaN (floats) or -1 (integer codes). `open_grid` gives the labelled N-D view.
"""

import json
import os
import shutil
import uuid
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
import zarr

from ._limits import is_valid, limit_attrs, valid_attrs
from ._solution import STATUS_NAMES
from ._variables import AXIS_UNITS as _UNITS
from ._vector_field import STATE_NAMES

#: Bump when the layout changes; a store of another format is refused.
STORE_FORMAT = 1


def _version():
    from . import __version__

    return __version__


def _attrs(study) -> dict:
    settings = study.settings()
    return {
        "rotorjax_store": STORE_FORMAT,
        "rotorjax_version": _version(),
        "description": study.description,
        "study": study.text,
        "study_sha256": study.digest,
        "settings": json.dumps(settings, sort_keys=True),
        "solver_settings": json.dumps(
            {**settings["solver"], "n_lyapunov": study.n_lyapunov}, sort_keys=True
        ),
        "outputs": " ".join(study.outputs),
        "grid_dims": " ".join(study.dims),
        "grid_shape": list(study.shape),
        "chunk_size": study.chunk_size,
        "n_points": study.n_points,
        **limit_attrs(study.params),
        "n_chunks": study.n_chunks,
    }


def _flatten(d, prefix=""):
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _differences(old: dict, new: dict) -> str:
    old, new = _flatten(old), _flatten(new)
    lines = []
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            a, b = (json.dumps(x.get(key)) for x in (old, new))
            shorten = [s if len(s) <= 60 else s[:57] + "..." for s in (a, b)]
            lines.append(f"{key}: {shorten[0]} in the store, {shorten[1]} in the study")
    return "; ".join(lines[:6]) + ("; ..." if len(lines) > 6 else "")


def check_store(path, study) -> bool:
    """True if `path` holds this study's store, False if nothing is there yet.

    Refuses (`ValueError`, nothing touched) a store of other settings or another rotorjax
    version, anything else at `path`, and a path that cannot be created."""
    path = Path(path)
    if path.is_dir() and not any(path.iterdir()):
        return False  # an empty folder made for the store: the store takes its place
    if not path.exists():
        parent = path.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise ValueError(f"--store {str(path)!r} is not writable: {str(parent)!r} is not a "
                             "writable folder")  # fmt: skip
        return False
    try:
        attrs = dict(zarr.open_group(path, mode="r").attrs)
    except Exception:  # zarr raises several kinds for "not a group"
        attrs = {}
    if attrs.get("rotorjax_store") != STORE_FORMAT:
        raise ValueError(
            f"--store {str(path)!r} exists and is not a rotorjax grid store (format "
            f"{STORE_FORMAT}): give a new path"
        )
    if attrs["rotorjax_version"] != _version():
        raise ValueError(
            f"--store {str(path)!r} was made by rotorjax {attrs['rotorjax_version']}, this is "
            f"{_version()}: results could differ, so it is left as it is; use a new path"
        )
    if attrs["study_sha256"] != study.digest:
        diff = _differences(json.loads(attrs["settings"]), study.settings())
        raise ValueError(
            f"--store {str(path)!r} holds a study with different settings ({diff}); it is "
            "left as it is: use a new path, or delete the store to start over"
        )
    return True


def create_store(path, study, variables: dict) -> None:
    """Create the full-size store of `study` at `path`, empty but for its coordinates.

    `variables` maps a name to (trailing dims, trailing shape, dtype, attrs); every variable
    has the leading dim `point`. The store appears at `path` atomically (built aside, then
    renamed); if another process made it first, that one is checked and kept."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"--store {str(path)!r} is not writable: {error.strerror}") from None
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        _build(tmp, study, variables)
        try:
            os.rename(tmp, path)
        except OSError:
            if not path.exists():
                raise
            check_store(path, study)  # made meanwhile by another process
    except OSError as error:
        raise ValueError(f"--store {str(path)!r} is not writable: {error.strerror}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _build(root, study, variables):
    group = zarr.open_group(root, mode="w-", zarr_format=3, attributes=_attrs(study))
    chunk = study.chunk_size

    def array(name, dims, shape, dtype, chunks, fill, attrs=None, **kw):
        return group.create_array(
            name, shape=shape, chunks=chunks, dtype=dtype, fill_value=fill,
            dimension_names=dims, attributes=attrs or {}, **kw,
        )  # fmt: skip

    for name, values in study.axes.items():
        attrs = {"units": _UNITS.get(name, "")}
        if name == "ic":
            attrs = {"long_name": "index into y0, the starting states"}
        a = array(name, (name,), values.shape, values.dtype, values.shape, 0, attrs)
        a[:] = values
    a = array("state", ("state",), (8,), str, (8,), "")
    a[:] = np.asarray(STATE_NAMES)
    if study.initial_states is not None:
        states = study.initial_states
        a = array("y0", ("ic", "state"), states.shape, float, states.shape, np.nan,
                  {"long_name": "starting state at t = 0", "units": "m, m/s"})  # fmt: skip
        a[:] = states
    for name, (dims, shape, dtype, attrs) in variables.items():
        dtype = np.dtype(dtype)
        fill = np.nan if dtype.kind == "f" else False if dtype.kind == "b" else -1
        array(name, ("point", *dims), (study.n_points, *shape), dtype, (chunk, *shape), fill,
              attrs)  # fmt: skip
    array("done", ("chunk",), (study.n_chunks,), bool, (1,), False,
          {"long_name": f"chunk finished (chunk k holds points k*{chunk} ...)"},
          compressors=None)  # fmt: skip
    with warnings.catch_warnings():  # consolidated metadata is not in the v3 spec yet
        warnings.simplefilter("ignore")
        zarr.consolidate_metadata(root)


def open_group(path, *, writable: bool) -> zarr.Group:
    return zarr.open_group(path, mode="r+" if writable else "r")


def done_mask(group: zarr.Group) -> np.ndarray:
    """Which chunks are finished, shape (n_chunks,)."""
    return np.asarray(group["done"][:])


def write_chunk(group: zarr.Group, k: int, start: int, results: dict) -> None:
    """Write chunk `k` (points start ...) of every variable, then mark it done."""
    for name, values in results.items():
        group[name][start : start + len(values)] = values
    group["done"][k] = True


def status_counts(group: zarr.Group) -> dict[str, int]:
    """Trajectories of the finished chunks by `STATUS_NAMES`, read a block at a time."""
    status, done = group["status"], done_mask(group)
    chunk = status.chunks[0]
    counts = np.zeros(len(STATUS_NAMES), dtype=int)
    block = 256  # chunks per read
    for first in range(0, done.size, block):
        codes = status[first * chunk : (first + block) * chunk]
        mine = np.repeat(done[first : first + block], chunk)[: codes.size]
        counts += np.bincount(codes[mine], minlength=len(STATUS_NAMES))
    return dict(zip(STATUS_NAMES, counts.tolist(), strict=True))


def open_grid(path) -> xr.Dataset:
    """The store at `path` as a labelled `xarray.Dataset` with one dim per study axis.

    **Arguments:**

    - `path`: the zarr store that `run_grid_study` writes.

    **Returns:** the dataset, loaded into memory; `computed` marks the finished points
    (unfinished ones read as NaN, or -1 for integer codes); with the diagnostics, `valid`
    (`violations` == 0, against the limits in the `limit_*` attributes).
    `xarray.open_zarr(path)` is the lazy flat view (dim `point`, C order over `attrs["grid_dims"]`).
    """
    flat = xr.open_zarr(path)
    dims = flat.attrs["grid_dims"].split()
    shape = tuple(flat.attrs["grid_shape"])
    chunk = flat.attrs["chunk_size"]
    data = {}
    for name, var in flat.data_vars.items():
        if var.dims[:1] == ("point",):
            values = var.values.reshape(shape + var.shape[1:])
            data[name] = ((*dims, *var.dims[1:]), values, var.attrs)
    done = np.repeat(flat.done.values, chunk)[: int(np.prod(shape))].reshape(shape)
    data["computed"] = (dims, done, {"long_name": "point computed"})
    if "violations" in data:
        dims_v, mask, _ = data["violations"]
        data["valid"] = (dims_v, is_valid(mask), valid_attrs())
    coords = {d: flat[d] for d in dims}
    coords["state"] = flat["state"]
    if "y0" in flat:
        coords["y0"] = flat["y0"]
    return xr.Dataset(data, coords=coords, attrs=flat.attrs)

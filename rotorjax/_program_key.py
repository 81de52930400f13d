"""The key of a kept program (`_program_cache`): everything that decides it, named the same
in every process, or `_Unnameable`.

The function, the shapes, dtypes and shardings of its array arguments, the values of all
the others, rotorjax's source, the versions of Python, JAX and the libraries it traces
through, JAX's configuration, XLA's flags, the CPU and the devices.
"""

import enum
import functools
import hashlib
import inspect
import os
import platform
import sys
from pathlib import Path

import equinox as eqx
import jax
import numpy as np

#: Bumped when what `_program_cache` writes, or how it is named, changes.
_FORMAT = 2
#: The libraries whose code a rotorjax program is traced through.
_LIBRARIES = ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy")
#: Where the types, functions and objects of a nameable argument come from.
_TRUSTED_MODULES = ("rotorjax", "builtins", *_LIBRARIES)
#: JAX settings that change no traced program (logging, the compilation cache).
_IGNORED_CONFIG = (
    "jax_log_compiles", "jax_explain_cache_misses", "jax_logging_level",
    "jax_debug_log_modules", "jax_compilation_cache_dir", "jax_enable_compilation_cache",
    "jax_persistent_cache_min_compile_time_secs", "jax_persistent_cache_min_entry_size_bytes",
)  # fmt: skip
#: Environment variables that can change a traced or compiled program: XLA's flags (where
#: rotorjax's own settings end up), equinox's and CUDA's. JAX's are in its configuration.
_ENVIRONMENT_PREFIXES = ("XLA_", "EQX_", "CUDA_")


class _Unnameable(Exception):
    """An argument whose value cannot be named safely in a program's key."""


class NamedByItsFunction:
    """A wrapper (`disk_cached_jit`'s) named in a key by the function `_fn` it wraps."""

    _fn: object


def program_key(fn, leaves, treedef, compiler_options=None) -> str:
    """The key of `fn` called on the flattened arguments `leaves`, `treedef` and compiled
    with `compiler_options`: a hex digest. Raises `_Unnameable` if some argument cannot be
    named safely."""
    parts = [
        _FORMAT, _environment(), _name_function(fn), _name_treedef(treedef),
        sorted((compiler_options or {}).items()),
        [_name_array(leaf) if eqx.is_array(leaf) else _name_value(leaf) for leaf in leaves],
        sorted((k, repr(v)) for k, v in jax.config.values.items() if k not in _IGNORED_CONFIG),
        sorted((k, v) for k, v in os.environ.items() if k.startswith(_ENVIRONMENT_PREFIXES)),
        [(d.platform, d.device_kind, d.id, d.client.platform_version)
         for d in jax.local_devices()],
    ]  # fmt: skip
    return hashlib.sha256(repr(parts).encode()).hexdigest()[:32]


def _environment() -> tuple:
    """`_ENVIRONMENT`; `_Unnameable` where the CPU could not be told (a program built for
    another CPU could crash)."""
    if _ENVIRONMENT[2] is None:
        raise _Unnameable("the CPU")
    return _ENVIRONMENT


def _read_environment() -> tuple:
    """Python, the libraries' versions, the CPU's model and features (the executables are
    compiled for them) and a digest of rotorjax's source files. Read when this module is
    imported (7 ms), so that the digest is of the code this process runs, not of what the
    files hold when a program is first kept."""
    from importlib import metadata

    versions = []
    for name in _LIBRARIES:
        try:
            versions.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            versions.append((name, None))
    source = hashlib.sha256()
    package = Path(__file__).parent
    for file in sorted(package.rglob("*.py")):
        source.update(str(file.relative_to(package)).encode())
        source.update(file.read_bytes())
    try:
        cpu = sorted({line for line in Path("/proc/cpuinfo").read_text().splitlines()
                      if line.startswith(("model name", "flags"))})  # fmt: skip
    except OSError:
        cpu = None
    return sys.version, platform.machine(), cpu, tuple(versions), source.hexdigest()


_ENVIRONMENT = _read_environment()


def _name_array(leaf):
    weak = bool(getattr(leaf, "weak_type", False))
    sharding = getattr(leaf, "sharding", None)
    return ("array", type(leaf).__name__, tuple(leaf.shape), str(leaf.dtype), weak,
            None if sharding is None else _name_sharding(sharding))  # fmt: skip


def _name_sharding(sharding):
    memory = getattr(sharding, "memory_kind", None)
    if isinstance(sharding, jax.sharding.NamedSharding):
        return ("named", _name_mesh(sharding.mesh), str(sharding.spec), memory)
    if isinstance(sharding, jax.sharding.SingleDeviceSharding):
        return ("single", sorted(_name_device(d) for d in sharding.device_set), memory)
    raise _Unnameable(type(sharding))


def _name_device(device):
    return (device.platform, device.device_kind, int(device.id))


def _name_mesh(mesh):
    return ("mesh", tuple(mesh.axis_names), tuple(mesh.devices.shape),
            tuple(_name_device(d) for d in mesh.devices.flat),
            repr(getattr(mesh, "axis_types", None)))  # fmt: skip


def _name_treedef(treedef):
    """The structure, with every node's type and auxiliary data (equinox: static fields)."""
    data = treedef.node_data()
    if data is None:
        return "*"
    node_type, aux = data
    return (_name_type(node_type), _name_value(aux),
            [_name_treedef(child) for child in treedef.children()])  # fmt: skip


def _trusted(module: str | None) -> bool:
    return module is not None and module.split(".")[0] in _TRUSTED_MODULES


def _name_type(kind):
    if not _trusted(kind.__module__) or "<" in kind.__qualname__:
        raise _Unnameable(kind)
    return f"{kind.__module__}.{kind.__qualname__}"


def _name_function(fn):
    if isinstance(fn, functools.partial):
        return ("partial", _name_function(fn.func), _name_value(fn.args),
                _name_value(fn.keywords))  # fmt: skip
    if isinstance(fn, NamedByItsFunction):
        fn = fn._fn
    qualname = getattr(fn, "__qualname__", "<unknown>")
    closure = getattr(fn, "__closure__", None)
    bound = getattr(fn, "__self__", None)  # a method's object (a module for builtins)
    if (
        not _trusted(getattr(fn, "__module__", None))
        or "<" in qualname
        or closure
        or (bound is not None and not inspect.ismodule(bound))
    ):
        raise _Unnameable(fn)
    return f"{fn.__module__}.{qualname}"


def _name_value(value):
    """A name for a static value, the same in every process; `_Unnameable` if there is none."""
    if value is None or type(value) in (bool, int, float, complex, str, bytes):
        return (type(value).__name__, repr(value))
    if type(value) in (tuple, list):
        return (type(value).__name__, [_name_value(v) for v in value])
    if type(value) is dict:
        return ("dict", [(_name_value(k), _name_value(v)) for k, v in value.items()])
    if isinstance(value, np.generic | np.dtype):
        return (type(value).__name__, repr(value))
    if isinstance(value, enum.Enum):
        return (_name_type(type(value)), value.name)
    if isinstance(value, type):
        return ("type", _name_type(value))
    if isinstance(value, jax.sharding.Mesh):
        return _name_mesh(value)
    if isinstance(value, functools.partial | NamedByItsFunction) or inspect.isroutine(value):
        return ("function", _name_function(value))
    if isinstance(value, eqx.Module):  # a Module as a static value: named by its fields
        return (_name_type(type(value)),
                [(f, _name_value(v)) for f, v in sorted(vars(value).items())])  # fmt: skip
    if type(value).__module__.startswith("equinox.") and type(value).__name__ == "_Missing":
        return ("marker", _name_type(type(value)))  # equinox's sentinel for a missing field
    raise _Unnameable(type(value))

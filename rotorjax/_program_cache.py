"""Compiled programs kept on disk, so that a warm command-line run neither traces nor lowers.

JAX's persistent compilation cache keeps the XLA executables, but every run still traces
and lowers its programs first, to find them in that cache: about 2 s of the README main
job's warm run, 1 s of one `simulate` point. `disk_cached_jit(fn)` is `eqx.filter_jit(fn)`
that, inside `keep_programs(folder)` (the command line opens it in its cache folder),
writes each executable it compiles to `folder` (`jax.experimental.serialize_executable`),
and on a later run with the same key loads and calls it. It is the executable JAX would
build, so the results are the same to the last bit.

The key (`rotorjax._program_key`) is everything that decides the program: the function,
the shapes, dtypes and shardings of its array arguments, the values of all the others,
rotorjax's source, the versions of Python, JAX and the libraries it traces through, JAX's
configuration, XLA's flags, the CPU and the devices. A call is traced as usual, and nothing
is written, when an argument's value cannot be named safely: an object, class or function
from outside rotorjax and the libraries it builds on (a user's own contact law, say), a
lambda or a closure. A program is kept only from a fresh compile, and only if a new process
can run it: its custom calls are LAPACK's or the partitioner's (a host callback is not).
`compile_ahead` compiles a program in a thread, so that two compile side by side. Outside
`keep_programs`, and inside another trace, it is `eqx.filter_jit`.
"""

import contextlib
import contextvars
import functools
import os
import pickle
import re
import threading
import zlib
from concurrent.futures import Future
from pathlib import Path

import equinox as eqx
import jax

from ._program_key import _is_dynamic, _Unnameable, program_key

_FOLDER: contextvars.ContextVar[Path | None] = contextvars.ContextVar(
    "rotorjax_program_folder", default=None
)
#: JAX settings under which a call runs as `eqx.filter_jit` would: no jit, or the NaN and
#: infinity checks (which rerun a failing program op by op).
_AS_USUAL_CONFIG = ("jax_disable_jit", "jax_debug_nans", "jax_debug_infs")
#: A program's file name ends with this.
SUFFIX = ".program"


@contextlib.contextmanager
def keep_programs(folder: Path | None):
    """Within the block, `disk_cached_jit` functions keep their compiled programs in
    `folder` and load them from there (None: they do not)."""
    token = _FOLDER.set(folder)
    try:
        yield
    finally:
        _FOLDER.reset(token)


def disk_cached_jit(fn):
    """`eqx.filter_jit(fn)`, whose compiled programs `keep_programs` keeps on disk."""
    return _DiskCachedJit(fn)


class _DiskCachedJit:
    def __init__(self, fn):
        self._fn = fn
        self._jitted = eqx.filter_jit(fn)
        functools.update_wrapper(self, fn)

    def __call__(self, *args, **kwargs):
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        path = self._path(leaves, treedef)
        if path is None:
            return self._jitted(*args, **kwargs)
        program = _LOADED.get(path)
        if isinstance(program, Future):  # compiling or loading ahead (`compile_ahead`)
            program = program.result()
        if program is None:
            program = _load(path)
        if program is None:  # none yet, or unreadable
            program = _compile_and_write(*self._lower(leaves, treedef), path)
        _remember(path, program)
        if program is _NOT_SERIALIZABLE:  # a host callback, say: traced as usual
            return self._jitted(*args, **kwargs)
        compiled, out_treedef, out_static, _ = program
        out_dynamic = iter(compiled(*[leaf for leaf in leaves if eqx.is_array(leaf)]))
        out = [next(out_dynamic) if leaf is _DYNAMIC else leaf for leaf in out_static]
        return jax.tree_util.tree_unflatten(out_treedef, out)

    def compile_ahead(self, *args, **kwargs):
        """Trace and lower the call on `args`, `kwargs` here and compile it in a thread, or
        load its kept program in a thread, for a later call with arrays of these shapes,
        dtypes and shardings. An array argument may be a `jax.ShapeDtypeStruct`.

        **Returns:** the abstract output (`jax.ShapeDtypeStruct` for its arrays), or None
        where the call would not keep a program (outside `keep_programs`, an argument that
        cannot be named, a host callback): it then compiles when called.

        XLA compiles and loads without Python's lock, so two programs compiled ahead compile
        side by side, and the caller meanwhile traces the next.
        """
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        path = self._path(leaves, treedef)
        if path is None:
            return None
        program = _LOADED.get(path)
        if isinstance(program, Future):
            program = program.result()
        if program is not None:
            if program is _NOT_SERIALIZABLE:
                return None
            _, out_treedef, out_static, shapes = program
            return _abstract_output((jax.tree_util.tree_unflatten(out_treedef, out_static), shapes))
        entry = _read(path)
        if entry is _NOT_SERIALIZABLE:
            _remember(path, entry)
            return None
        if entry is None:  # none yet, or unreadable
            lowered, skeleton = self._lower(leaves, treedef)
            work = (_compile_and_write, lowered, skeleton, path)
        else:
            skeleton, work = entry[-1], (_deserialize, entry)
        _remember(path, _in_a_thread(*work))
        return _abstract_output(skeleton)

    def _path(self, leaves, treedef) -> Path | None:
        """The file of the call's program; None where it is traced as usual."""
        folder = _FOLDER.get()
        if (folder is None or _inside_a_trace(leaves)
                or any(jax.config.values.get(flag) for flag in _AS_USUAL_CONFIG)):  # fmt: skip
            return None
        try:
            key = program_key(self._fn, leaves, treedef)
        except _Unnameable:
            return None
        return folder / f"{_function_name(self._fn)}-{key}{SUFFIX}"

    def _lower(self, leaves, treedef):
        """(lowered, skeleton): the call traced and lowered on its array leaves (arrays or
        `jax.ShapeDtypeStruct`s); the skeleton is (its output with `_DYNAMIC` for each array,
        the `jax.ShapeDtypeStruct`s of those arrays, weak types included)."""
        dynamic_index = [i for i, leaf in enumerate(leaves) if _is_dynamic(leaf)]
        outputs = {}

        def flat(*dynamic):
            filled = list(leaves)
            for i, value in zip(dynamic_index, dynamic, strict=True):
                filled[i] = value
            args, kwargs = jax.tree_util.tree_unflatten(treedef, filled)
            out_leaves, out_treedef = jax.tree_util.tree_flatten(self._fn(*args, **kwargs))
            # The output with a marker for each array, kept as an object: a pickled treedef
            # loses the identity of equinox's sentinels.
            marked = [_DYNAMIC if eqx.is_array(x) else x for x in out_leaves]
            arrays = [x for x in out_leaves if eqx.is_array(x)]
            shapes = [jax.ShapeDtypeStruct(x.shape, x.dtype, weak_type=jax.typeof(x).weak_type)
                      for x in arrays]  # fmt: skip
            outputs["skeleton"] = (jax.tree_util.tree_unflatten(out_treedef, marked), shapes)
            return arrays

        flat.__name__ = _function_name(self._fn)  # JAX's log names the function
        # Tracing, lowering and compiling raise as `jax.jit` would; only serializing may fail.
        lowered = jax.jit(flat).lower(*[leaves[i] for i in dynamic_index])
        return lowered, outputs["skeleton"]


def _abstract_output(skeleton):
    """The output of a `skeleton`, with a `jax.ShapeDtypeStruct` for each array."""
    marked, shapes = skeleton
    shapes = iter(shapes)
    return jax.tree_util.tree_map(lambda leaf: next(shapes) if leaf is _DYNAMIC else leaf,
                                  marked, is_leaf=lambda leaf: leaf is _DYNAMIC)  # fmt: skip


def _in_a_thread(fn, *args) -> Future:
    """`fn(*args)` in a new thread, in this context (`keep_programs`'s folder): its future."""
    future = Future()

    def work():
        try:
            future.set_result(fn(*args))
        except BaseException as error:  # raised where the program is called
            future.set_exception(error)

    threading.Thread(target=contextvars.copy_context().run, args=(work,), daemon=True).start()
    return future


def _compile_and_write(lowered, skeleton, path: Path):
    """Compile `lowered`, write it to `path` where a new process can run it, and return it
    (`_program`): this process uses it either way."""
    from jax.experimental.serialize_executable import serialize

    with _fresh_compile() as fresh:
        compiled = lowered.compile()
    targets = _custom_call_targets(lowered)
    blob = pickle.dumps(None)  # not kept: later processes trace it as usual
    if fresh and all(_loadable(target) for target in targets):
        try:
            devices = [d.id for d in compiled.runtime_executable().local_devices()]
            blob = pickle.dumps((serialize(compiled), devices, targets, skeleton))
        except Exception:  # not serializable
            pass
    _write(path, zlib.compress(blob))
    return _program(compiled, skeleton)


class _FreshCompiles:
    """JAX's record of its persistent cache set aside while any thread compiles."""

    lock = threading.Lock()
    depth = 0
    saved: list = []  # noqa: RUF012 (the one record, shared by the threads)


@contextlib.contextmanager
def _fresh_compile():
    """Yields whether the compiles inside it are fresh: JAX's persistent compilation cache
    is set aside, since an executable that JAX loaded from it serializes to one that cannot
    run ("Function ... not found", JAX 0.10). JAX reads `jax_enable_compilation_cache` once
    per process, so its record of that is set aside instead, from the first thread in to the
    last out; where that record is not there, the compile may not be fresh and the program
    is not kept."""
    from jax._src import compilation_cache

    state = ("_cache_checked", "_cache_used")
    if not all(hasattr(compilation_cache, name) for name in state):
        yield False
        return
    with _FreshCompiles.lock, compilation_cache._cache_initialized_mutex:
        if _FreshCompiles.depth == 0:
            _FreshCompiles.saved = [getattr(compilation_cache, name) for name in state]
            compilation_cache._cache_checked, compilation_cache._cache_used = True, False
        _FreshCompiles.depth += 1
    try:
        yield True
    finally:
        with _FreshCompiles.lock, compilation_cache._cache_initialized_mutex:
            _FreshCompiles.depth -= 1
            if _FreshCompiles.depth == 0:
                for name, value in zip(state, _FreshCompiles.saved, strict=True):
                    setattr(compilation_cache, name, value)


#: Custom calls a loaded program may make: the partitioner's markers, and LAPACK's kernels
#: (set up before loading). Any other (a host callback, a GPU library's kernel) may hold
#: what only the compiling process has, and its programs are not kept.
_MARKER_TARGETS = ("Sharding", "SPMDFullToShardShape", "SPMDShardToFullShape")


def _loadable(target: str) -> bool:
    return target in _MARKER_TARGETS or target.startswith("lapack_")


def _custom_call_targets(lowered) -> list[str]:
    """The custom calls of a lowered program, from its StableHLO text (0.05 s for the README
    main job's program)."""
    text = lowered.as_text()
    calls = re.findall(r"stablehlo\.custom_call @(\S+?)\(", text)
    calls += re.findall(r'call_target_name = "([^"]+)"', text)
    names = [name.strip('"') for name in calls]
    if len(names) < text.count("custom_call"):  # one not read: taken as not loadable
        names.append("<unread>")
    return sorted(set(names))


def _inside_a_trace(leaves) -> bool:
    """Whether the call is part of another trace (its arguments traced, or all concrete)."""
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return True
    try:
        from jax._src.core import trace_state_clean
    except ImportError:  # cannot tell: only traced arguments count
        return False
    return not trace_state_clean()


def _function_name(fn) -> str:
    return getattr(fn, "__name__", None) or _function_name(getattr(fn, "func", "program"))


class _Dynamic:
    """Marks an output leaf that the compiled program returns."""

    def __reduce__(self):
        return "_DYNAMIC"


_DYNAMIC = _Dynamic()
_NOT_SERIALIZABLE = "not serializable"


def _write(path: Path, blob: bytes) -> None:
    """Write `blob` to `path` atomically; a folder that cannot be written is skipped."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        partial_path = path.with_name(f"{path.name}.{os.getpid()}.partial")
        partial_path.write_bytes(blob)
        os.replace(partial_path, path)
    except OSError:
        pass


#: The programs this process has loaded or compiled, by path, the most recent last.
_LOADED: dict[Path, tuple] = {}
_MOST_LOADED = 32


def _remember(path: Path, program) -> None:
    _LOADED.pop(path, None)
    _LOADED[path] = program
    while len(_LOADED) > _MOST_LOADED:
        _LOADED.pop(next(iter(_LOADED)))


def _load(path: Path):
    """The program in `path` (`_program`); `_NOT_SERIALIZABLE` if it was found not to be;
    None if there is none or it cannot be read."""
    entry = _read(path)
    return entry if entry is None or entry is _NOT_SERIALIZABLE else _deserialize(entry)


def _read(path: Path):
    """The entry in `path`: (executable, devices, custom calls, skeleton);
    `_NOT_SERIALIZABLE` if it was found not to be; None if there is none or it cannot be
    read."""
    try:
        entry = pickle.loads(zlib.decompress(path.read_bytes()))
    except Exception:  # missing, partial or stale: compiled again
        return None
    if entry is None:
        return _NOT_SERIALIZABLE
    return entry if isinstance(entry, tuple) and len(entry) == 4 else None


def _deserialize(entry):
    """The program (`_program`) of an entry of `_read`; None if it cannot be loaded."""
    try:
        (executable, in_tree, out_tree), device_ids, targets, skeleton = entry
        from jax.experimental.serialize_executable import deserialize_and_load

        if any(target.startswith("lapack_") for target in targets):
            # Tracing a LAPACK call sets up jaxlib's kernels; a loaded program does not trace.
            from jax._src.lax.linalg import initialize_lapack

            initialize_lapack()

        devices = {d.id: d for d in jax.local_devices()}
        execution_devices = [devices[i] for i in device_ids]
        compiled = deserialize_and_load(executable, in_tree, out_tree,
                                        execution_devices=execution_devices)  # fmt: skip
    except Exception:  # missing, partial or stale: compiled again
        return None
    return _program(compiled, skeleton)


def _program(compiled, skeleton):
    """(compiled, out_treedef, out_static, shapes): the executable, the structure and static
    leaves of its output (`_DYNAMIC` where the executable returns an array) and the shapes
    of the arrays it returns (`_lower`'s skeleton)."""
    marked, shapes = skeleton
    out_static, out_treedef = jax.tree_util.tree_flatten(marked)
    return compiled, out_treedef, out_static, shapes

"""Compiled programs kept on disk, so that a warm command-line run neither traces nor lowers.

JAX's persistent compilation cache keeps the XLA executables, but every run still traces
and lowers its programs first, to find them in that cache: about 2 s of the README main
job's warm run, 1 s of one `simulate` point. `disk_cached_jit(fn)` is `eqx.filter_jit(fn)`
that, inside `keep_programs(folder)` (the command line opens it in its cache folder),
writes each executable it compiles to `folder` (`jax.experimental.serialize_executable`),
and on a later run with the same key loads and calls it. It is the executable JAX would
build, so the results are the same to the last bit.

The key is everything that decides the program: the function, the shapes, dtypes and
shardings of its array arguments, the values of all the others, rotorjax's source, the
versions of Python, JAX and the libraries it traces through, JAX's configuration, XLA's
flags, the CPU and the devices. A call is traced as usual, and nothing is written, when an
argument's value cannot be named safely: an object, class or function from outside
rotorjax and the libraries it builds on (a user's own contact law, say), a lambda or a
closure. A program is kept only from a fresh compile, and only if a new process can run
it: its custom calls are LAPACK's or the partitioner's (a host callback is not). Outside
`keep_programs`, and inside another trace, it is `eqx.filter_jit`.

`meanwhile(task)` runs a task (the command line's imports for writing its results) in a
thread once a kept program starts to compile or run, while XLA holds no GIL. A function's
`compile_ahead(*args)` traces and lowers a call and compiles it in a thread, so that two
programs compile side by side (`map_in_chunks(then=...)`); the key is `_program_key`'s.
"""

import contextlib
import contextvars
import functools
import os
import pickle
import re
import threading
import zlib
from pathlib import Path

import equinox as eqx
import jax

from ._platform import without_loop_kernels
from ._program_key import NamedByItsFunction, _Unnameable, program_key

_FOLDER: contextvars.ContextVar[Path | None] = contextvars.ContextVar(
    "rotorjax_program_folder", default=None
)
#: The task `meanwhile` has yet to start, in a one-item list (empty once started).
_MEANWHILE: contextvars.ContextVar[list | None] = contextvars.ContextVar(
    "rotorjax_meanwhile", default=None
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


@contextlib.contextmanager
def meanwhile(task):
    """Within the block, `task()` runs once, in a background thread, from the moment the
    first kept program starts to compile or to run: XLA then holds no GIL, so Python work
    that the results need later (the command line's imports for writing them) overlaps it.
    An exception in `task` is dropped: the work is done again, and raises, where needed."""
    token = _MEANWHILE.set([task])
    try:
        yield
    finally:
        _MEANWHILE.reset(token)


def _start_meanwhile():
    pending = _MEANWHILE.get()
    if pending:
        task = pending.pop()
        threading.Thread(target=_quietly, args=(task,), daemon=True, name="meanwhile").start()


def _quietly(task):
    try:
        task()
    except Exception:
        pass


def disk_cached_jit(fn=None, *, loop_kernels: bool = True):
    """`eqx.filter_jit(fn)`, whose compiled programs `keep_programs` keeps on disk. With
    `loop_kernels=False` its loops stay XLA's CPU thunks under the default
    `ROTORJAX_CPU_LOOP_KERNELS=on` (`_platform.without_loop_kernels`). Also a decorator
    with arguments."""
    if fn is None:
        return functools.partial(disk_cached_jit, loop_kernels=loop_kernels)
    return _DiskCachedJit(fn, loop_kernels)


class _DiskCachedJit(NamedByItsFunction):
    def __init__(self, fn, loop_kernels=True):
        self._fn = fn
        self._options = {} if loop_kernels else without_loop_kernels()
        self._jitted = eqx.filter_jit(fn, compiler_options=self._options or None)
        # Staged into another program JAX takes no options: `fn` traced into it.
        self._nested = eqx.filter_jit(fn) if self._options else self._jitted
        functools.update_wrapper(self, fn)

    def __call__(self, *args, **kwargs):
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        if _inside_a_trace(leaves):
            staged = self._options and _staged_into_another_program()
            return (self._nested if staged else self._jitted)(*args, **kwargs)
        path = self._path(leaves, treedef)
        if path is None:
            return self._jitted(*args, **kwargs)
        program = _LOADED.get(path) or _wait_for(path) or _load(path)
        if program is None:  # none yet, or unreadable
            program = self._compile_and_write(*self._lower(leaves, treedef), path)
        _remember(path, program)
        if program is _NOT_SERIALIZABLE:  # a host callback, say: traced as usual
            return self._jitted(*args, **kwargs)
        compiled, out_treedef, out_static = program
        _start_meanwhile()
        out_dynamic = iter(compiled(*[leaf for leaf in leaves if eqx.is_array(leaf)]))
        out = [next(out_dynamic) if leaf is _DYNAMIC else leaf for leaf in out_static]
        return jax.tree_util.tree_unflatten(out_treedef, out)

    def compile_ahead(self, *args, **kwargs):
        """Inside `keep_programs`, trace and lower this call now and compile it in a thread:
        the call itself, later, waits for that compile (so that XLA compiles one program
        beside another, or beside a run). Returns the output's structure, its arrays as
        `jax.ShapeDtypeStruct`s, or None where nothing was started: the call is not kept,
        or its program is kept already (the call loads it)."""
        leaves, treedef = jax.tree_util.tree_flatten((args, kwargs))
        path = None if _inside_a_trace(leaves) else self._path(leaves, treedef)
        if path is None or path in _LOADED or path in _PENDING or path.exists():
            return None
        lowered, skeleton = self._lower(leaves, treedef)
        _PENDING[path] = pending = _Pending()
        work = (self._compile_and_write, lowered, skeleton, path)
        threading.Thread(target=pending.run, args=work, name="compile_ahead", daemon=True).start()
        static, structure = jax.tree_util.tree_flatten(skeleton)
        arrays = iter(lowered.out_info)
        return jax.tree_util.tree_unflatten(
            structure, [next(arrays) if leaf is _DYNAMIC else leaf for leaf in static]
        )

    def _path(self, leaves, treedef) -> Path | None:
        """The file of this call's program, or None where it is not kept."""
        folder = _FOLDER.get()
        if folder is None or any(jax.config.values.get(flag) for flag in _AS_USUAL_CONFIG):
            return None
        try:
            key = program_key(self._fn, leaves, treedef, self._options)
        except _Unnameable:
            return None
        return folder / f"{_function_name(self._fn)}-{key}{SUFFIX}"

    def _lower(self, leaves, treedef):
        """(lowered, skeleton): the call traced and lowered, and its output's structure with
        `_DYNAMIC` for each array the program returns."""
        dynamic_index = [i for i, leaf in enumerate(leaves) if eqx.is_array(leaf)]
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
            outputs["skeleton"] = jax.tree_util.tree_unflatten(out_treedef, marked)
            return [x for x in out_leaves if eqx.is_array(x)]

        flat.__name__ = _function_name(self._fn)  # JAX's log names the function
        # Tracing, lowering and compiling raise as `jax.jit` would; only serializing may fail.
        lowered = jax.jit(flat).lower(*[leaves[i] for i in dynamic_index])
        return lowered, outputs["skeleton"]

    def _compile_and_write(self, lowered, skeleton, path):
        from jax.experimental.serialize_executable import serialize

        _start_meanwhile()
        with _fresh_compile() as fresh:
            compiled = lowered.compile(self._options or None)
        targets = _custom_call_targets(lowered)
        blob = pickle.dumps(None)  # not kept: later processes trace it as usual
        if fresh and all(_loadable(target) for target in targets):
            try:
                devices = [d.id for d in compiled.runtime_executable().local_devices()]
                blob = pickle.dumps((serialize(compiled), devices, targets, skeleton))
            except Exception:  # not serializable
                pass
        _write(path, zlib.compress(blob))
        return _program(compiled, skeleton)  # this process uses it either way


#: Programs `compile_ahead` is compiling, by path.
_PENDING: dict = {}


class _Pending:
    """A compile in another thread: its program, or the exception it raised."""

    def __init__(self):
        self.done = threading.Event()
        self.program = self.error = None

    def run(self, compile_and_write, *args):
        try:
            self.program = compile_and_write(*args)
        except BaseException as error:  # raised again where the call waits for it
            self.error = error
        finally:
            self.done.set()


def _wait_for(path: Path):
    """The program `compile_ahead` compiles for `path` once done (None if there is none);
    its exception, raised here."""
    pending = _PENDING.get(path)
    if pending is None:
        return None
    # Not before: its imports would hold the GIL against the tracing of the next program.
    _start_meanwhile()
    pending.done.wait()
    del _PENDING[path]
    if pending.error is not None:
        raise pending.error
    return pending.program


#: How many `_fresh_compile` blocks are open (compiles side by side), under its lock.
_FRESH = {"depth": 0, "saved": None, "lock": threading.Lock()}


@contextlib.contextmanager
def _fresh_compile():
    """Yields whether the compiles inside it are fresh: JAX's persistent compilation cache
    is set aside, since an executable that JAX loaded from it serializes to one that cannot
    run ("Function ... not found", JAX 0.10). JAX reads `jax_enable_compilation_cache` once
    per process, so its record of that is set aside instead, from the first open block to
    the last one closed; where that record is not there, the compile may not be fresh and
    the program is not kept."""
    from jax._src import compilation_cache

    state = ("_cache_checked", "_cache_used")
    if not all(hasattr(compilation_cache, name) for name in state):
        yield False
        return
    with _FRESH["lock"], compilation_cache._cache_initialized_mutex:
        if _FRESH["depth"] == 0:
            _FRESH["saved"] = [getattr(compilation_cache, name) for name in state]
            compilation_cache._cache_checked, compilation_cache._cache_used = True, False
        _FRESH["depth"] += 1
    try:
        yield True
    finally:
        with _FRESH["lock"], compilation_cache._cache_initialized_mutex:
            _FRESH["depth"] -= 1
            if _FRESH["depth"] == 0:
                for name, value in zip(state, _FRESH["saved"], strict=True):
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


def _staged_into_another_program() -> bool:
    """Whether a call may be staged into an enclosing program, where JAX refuses compiler
    options: anywhere but under `jax.jvp` and `jax.vmap` alone, where it is a program of
    its own (`jax.grad` stages its tangent; so do `jax.jit` and a loop's body)."""
    try:
        from jax._src.core import trace_ctx, unsafe_get_trace_stack
    except ImportError:  # cannot tell
        return True
    own = ("EvalTrace", "JVPTrace", "BatchTrace")
    return any(type(t).__name__ not in own for t in unsafe_get_trace_stack(trace_ctx.trace))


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
    try:
        entry = pickle.loads(zlib.decompress(path.read_bytes()))
        if entry is None:
            return _NOT_SERIALIZABLE
        (executable, in_tree, out_tree), device_ids, targets, skeleton = entry
        from jax.experimental.serialize_executable import deserialize_and_load

        if any(target.startswith("lapack_") for target in targets):
            _initialize_lapack()

        devices = {d.id: d for d in jax.local_devices()}
        execution_devices = [devices[i] for i in device_ids]
        compiled = deserialize_and_load(executable, in_tree, out_tree,
                                        execution_devices=execution_devices)  # fmt: skip
    except Exception:  # missing, partial or stale: compiled again
        return None
    return _program(compiled, skeleton)


def _initialize_lapack():
    """Set up jaxlib's LAPACK kernels, as tracing a LAPACK call does (a loaded program does
    not trace): `initialize_lapack` where JAX has it (0.10.2 does, 0.7.2 does not), else the
    call it wraps."""
    try:
        from jax._src.lax.linalg import initialize_lapack
    except ImportError:
        from jax._src.lib import lapack

        initialize_lapack = lapack._lapack.initialize
    initialize_lapack()


def _program(compiled, skeleton):
    """(compiled, out_treedef, out_static): the executable, and the structure and static
    leaves of its output (`_DYNAMIC` where the executable returns an array)."""
    out_static, out_treedef = jax.tree_util.tree_flatten(skeleton)
    return compiled, out_treedef, out_static

"""How rotorjax sets JAX up before it starts: every CPU core as a host device, 512-bit
vectors on a CPU with AVX-512, every loop one CPU kernel, LLVM's instruction schedulers
skipped, XLA's LLVM IR fusion emitters, XLA's memory-minimizing scheduler, and the command
line's persistent compilation cache; and the compiler options of Newton's programs
(`without_loop_kernels`).

Nothing here changes JAX once its backend has started, and the user's own settings win:
an `XLA_FLAGS` that already sets `--xla_force_host_platform_device_count`,
`--xla_cpu_prefer_vector_width`, `--xla_backend_extra_options`,
`--xla_cpu_use_fusion_emitters` or `--xla_cpu_enable_concurrency_optimized_scheduler`, a
`JAX_COMPILATION_CACHE_DIR`, or the variables below. A flag or LLVM option the installed
jaxlib does not know, on which XLA would abort, is never set (`xla_knows`).
"""

import functools
import importlib.util
import mmap
import os
import re
import struct
import sys
from pathlib import Path

#: `auto` (default: one host device per core), a number of devices, or `off`.
ENV_HOST_DEVICES = "ROTORJAX_HOST_DEVICES"
#: `auto` (default: 512 where the CPU has AVX-512), a vector width in bits, or `off`.
ENV_VECTOR_WIDTH = "ROTORJAX_CPU_VECTOR_WIDTH"
#: `on` (default: every loop one CPU kernel, but in the Newton programs of
#: `without_loop_kernels`), `all` (theirs too), `off` (XLA's own threshold) or a byte threshold.
ENV_LOOP_KERNELS = "ROTORJAX_CPU_LOOP_KERNELS"
#: `on` (default: LLVM's instruction schedulers skipped where no JAX plugin is installed, and
#: XLA's LLVM IR fusion emitters) or `off`.
ENV_FAST_COMPILE = "ROTORJAX_CPU_FAST_COMPILE"
#: The command line's compilation cache folder, or `off`.
ENV_CACHE_DIR = "ROTORJAX_CACHE_DIR"
_DEVICE_FLAG = "--xla_force_host_platform_device_count"
_VECTOR_FLAG = "--xla_cpu_prefer_vector_width"
_EXTRA_OPTIONS_FLAG = "--xla_backend_extra_options"
#: XLA's CPU compiler makes a while loop one kernel (`SmallWhileLoopHoistingPass`) when an
#: iteration reads and writes fewer bytes than this option (default 1024).
LOOP_KERNEL_OPTION = "xla_cpu_small_while_loop_byte_threshold"
#: `on`'s threshold: every loop rotorjax runs, whatever its batch (2^40 bytes).
LOOP_KERNEL_BYTES = 2**40
#: The LLVM options of `ROTORJAX_CPU_FAST_COMPILE=on`: no machine (pre-RA) and no post-RA
#: instruction scheduling. They only reorder instructions, so no result changes.
FAST_COMPILE_OPTIONS = ("-enable-misched=false", "-post-RA-scheduler=false")
_OFF = ("0", "off", "no", "false", "none")


def host_device_count(environ=os.environ) -> int | None:
    """The host devices `ROTORJAX_HOST_DEVICES` asks for (None: leave JAX alone)."""
    value = environ.get(ENV_HOST_DEVICES, "auto").strip().lower()
    if value in ("", "auto"):
        return os.cpu_count() or 1
    if value in _OFF:
        return None
    try:
        count = int(value)
    except ValueError:
        count = 0
    if count < 1:
        raise ValueError(
            f"{ENV_HOST_DEVICES} = {value!r} is not allowed: must be 'auto', 'off' or an "
            "integer >= 1"
        )
    return count


def backend_started() -> bool:
    """Whether JAX's backend has started (then nothing may be changed)."""
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):  # pragma: no cover - cannot tell: change nothing
        return True


def use_all_cores(environ=os.environ) -> int | None:
    """Expose every CPU core as a JAX host device, so that rotorjax's batched entry points
    shard over them; a GPU is unaffected. Sets `XLA_FLAGS` before JAX's backend starts,
    unless the user's `XLA_FLAGS` already sets the device count or `ROTORJAX_HOST_DEVICES`
    says otherwise. Returns the count it set, or None."""
    if not _ours_to_set(environ, _DEVICE_FLAG):
        return None
    count = host_device_count(environ)
    return _add_xla_flag(environ, _DEVICE_FLAG, None if count == 1 else count)


def _ours_to_set(environ, flag: str) -> bool:
    """Whether rotorjax may set `flag`: the user's `XLA_FLAGS` does not, JAX's backend has
    not started, and the installed XLA knows it (`xla_knows`)."""
    return flag not in environ.get("XLA_FLAGS", "") and not backend_started() and xla_knows(flag)


def xla_knows(option: str) -> bool:
    """Whether the installed jaxlib knows `option`: an XLA flag (`--xla_...`, with or
    without `=value`) or an LLVM option (`-enable-misched=false`). XLA aborts the process
    at backend start on a flag it does not know, LLVM on an option, and both come and go
    between jaxlib releases; so rotorjax sets only those this one has. Read from jaxlib's
    native library without loading it: each name is a NUL-terminated string of its
    read-only data (`_read_only_ranges`). True where there is no jaxlib to read."""
    return _library_has(option.lstrip("-").split("=", 1)[0].encode() + b"\0")


@functools.cache
def _library_has(name: bytes) -> bool:
    library = _native_library()
    if library is None:
        return True
    try:
        with (
            open(library, "rb") as file,
            mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) as data,
        ):
            ranges = _read_only_ranges(data) or [(0, len(data))]  # not ELF: the whole file
            return any(data.find(name, start, start + size) >= 0 for start, size in ranges)
    except (OSError, ValueError, struct.error):  # unreadable: cannot tell, as before
        return True


@functools.cache
def _native_library() -> Path | None:
    """jaxlib's XLA: the largest shared library in its folder (`libjax_common.so`, earlier
    `xla_extension.so`), or None."""
    spec = importlib.util.find_spec("jaxlib")
    if spec is None or spec.origin is None:
        return None
    libraries = [p for p in Path(spec.origin).parent.iterdir()
                 if p.suffix in (".so", ".dylib", ".pyd")]  # fmt: skip
    return max(libraries, key=lambda p: p.stat().st_size, default=None)


def _read_only_ranges(data) -> list[tuple[int, int]]:
    """(offset, size) of the read-only data sections (`.rodata*`, `.lrodata*`) of a 64-bit
    little-endian ELF file's bytes, [] for any other file."""
    if data[:6] != b"\x7fELF\x02\x01":
        return []
    table = struct.unpack_from("<Q", data, 0x28)[0]
    entry_size, count, names_index = struct.unpack_from("<HHH", data, 0x3A)
    # Each section header: name (offset in the names section), type, flags, address, offset, size.
    headers = [struct.unpack_from("<IIQQQQ", data, table + k * entry_size) for k in range(count)]
    names = headers[names_index][4]
    ranges = []
    for name, _, _, _, offset, size in headers:
        if data[names + name : data.find(b"\0", names + name)].startswith(
            (b".rodata", b".lrodata")
        ):
            ranges.append((offset, size))
    return ranges


def _add_xla_flag(environ, flag: str, value: int | str | None) -> int | str | None:
    """Append `flag=value` to `XLA_FLAGS` (nothing for None); returns `value`."""
    if value is not None:
        environ["XLA_FLAGS"] = f"{environ.get('XLA_FLAGS', '')} {flag}={value}".strip()
    return value


def cpu_has_avx512(cpuinfo: str | None = None) -> bool:
    """Whether the CPU has AVX-512 (the `avx512f` flag of /proc/cpuinfo; False where there
    is none to read)."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return False
    return any(line.startswith("flags") and " avx512f" in f"{line} " for line in
               cpuinfo.splitlines())  # fmt: skip


def vector_width(environ=os.environ, avx512: bool | None = None) -> int | None:
    """The CPU vector width (bits) `ROTORJAX_CPU_VECTOR_WIDTH` asks for (None: leave XLA's
    default, 256 bits on x86). `auto`: 512 where the CPU has AVX-512 (`avx512` overrides
    the check), which makes the smooth fixed-step path about 1.25× faster (BENCHMARKS.md)
    and changes no result."""
    value = environ.get(ENV_VECTOR_WIDTH, "auto").strip().lower()
    if value in ("", "auto"):
        return 512 if (cpu_has_avx512() if avx512 is None else avx512) else None
    if value in _OFF:
        return None
    if value not in ("128", "256", "512"):
        raise ValueError(
            f"{ENV_VECTOR_WIDTH} = {value!r} is not allowed: must be 'auto', 'off', 128, 256 or 512"
        )
    return int(value)


def use_wide_vectors(environ=os.environ, avx512: bool | None = None) -> int | None:
    """Ask XLA's CPU compiler for `vector_width` bits, before JAX's backend starts, unless
    the user's `XLA_FLAGS` already sets it. Returns the width it set, or None."""
    if not _ours_to_set(environ, _VECTOR_FLAG):
        return None
    return _add_xla_flag(environ, _VECTOR_FLAG, vector_width(environ, avx512))


def loop_kernel_bytes(environ=os.environ) -> int | None:
    """The byte threshold `ROTORJAX_CPU_LOOP_KERNELS` asks for (None: leave XLA's 1024).
    `on`, the default: `LOOP_KERNEL_BYTES`. Below it XLA compiles a whole while loop as one
    kernel, not as a kernel launch per fusion and step: one trajectory's event path runs
    about 3× faster and W9's smooth steps 1.13× on two devices (BENCHMARKS.md). What shares
    a kernel decides where a*b + c becomes one FMA, so `off` changes the last bits."""
    value = _loop_kernel_setting(environ)
    if value in _OFF:
        return None
    if value in ("", "on", "all"):
        return LOOP_KERNEL_BYTES
    try:
        threshold = int(value)
    except ValueError:
        threshold = -1
    if threshold < 0:
        raise ValueError(
            f"{ENV_LOOP_KERNELS} = {value!r} is not allowed: must be 'off', 'on', 'all' or "
            "an integer >= 0 (bytes)"
        )
    return threshold


#: XLA's CPU pass that makes a while loop one kernel (`LOOP_KERNEL_OPTION`).
LOOP_KERNEL_PASS = "small-while-loop-hoisting"


def without_loop_kernels(environ=os.environ) -> dict[str, str]:
    """Compiler options (`jax.jit`'s `compiler_options`) that leave one program's loops as
    XLA's CPU thunks, a kernel launch per fusion and step: `LOOP_KERNEL_PASS` joins the
    passes the user's `XLA_FLAGS` disables. rotorjax gives them to its Newton programs
    (shooting, periodic sensitivities, special points), whose loops carry Jacobians of
    second order: as one kernel LLVM compiled them for up to 1.5× as long, and they run a
    few times, unbatched (BENCHMARKS.md, session 26). Only under the default
    `ROTORJAX_CPU_LOOP_KERNELS=on`: `all`, `off` or a byte threshold holds for every
    program. Other backends have no such pass and ignore it."""
    if _loop_kernel_setting(environ) not in ("", "on"):
        return {}
    disabled = re.findall(r"--xla_disable_hlo_passes=(\S+)", environ.get("XLA_FLAGS", ""))
    passes = [name for names in disabled for name in names.split(",") if name]
    return {"xla_disable_hlo_passes": ",".join(dict.fromkeys([*passes, LOOP_KERNEL_PASS]))}


#: XLA's CPU flag for its concurrency-optimized HLO scheduler (on by default).
SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler"


def use_lane_independent_scheduler(environ=os.environ) -> bool:
    """Put XLA's CPU memory-minimizing HLO scheduler in place of its concurrency-optimized
    one, before JAX's backend starts, unless the user's `XLA_FLAGS` sets it. Under the
    latter, a loop kernel with a revolution map's stage loop (`rk4_stage_loop`: the
    Lyapunov tangent) rounded the exponents of a chunk of 8 lanes otherwise than those of
    one of 16 (by up to 6e-13 1/s), so results would depend on the number of devices
    (BENCHMARKS.md, session 28). A program's own `compiler_options` do not reach a hoisted
    loop's kernel, hence the flag. Returns whether it set it."""
    if not _ours_to_set(environ, SCHEDULER_FLAG):
        return False
    _add_xla_flag(environ, SCHEDULER_FLAG, "false")
    return True


def _loop_kernel_setting(environ) -> str:
    return environ.get(ENV_LOOP_KERNELS, "on").strip().lower()


def fast_compile_options(environ=os.environ, plugins: bool | None = None) -> tuple[str, ...]:
    """The LLVM options `ROTORJAX_CPU_FAST_COMPILE` asks for: `on`, the default,
    `FAST_COMPILE_OPTIONS`, which cut XLA's CPU compile of the README main job's program by
    0.2–2.2 s and change no result (BENCHMARKS.md, session 25); `off`, none. LLVM's options
    are global, and a GPU's compiler is LLVM too, so none are set where a JAX plugin (a
    GPU's: the `jax_plugins` package) is installed (`plugins` overrides the check), nor
    any this jaxlib's LLVM does not know (`xla_knows`)."""
    if not _fast_compile(environ):
        return ()
    if plugins is None:
        plugins = importlib.util.find_spec("jax_plugins") is not None
    return () if plugins else tuple(filter(xla_knows, FAST_COMPILE_OPTIONS))


def _fast_compile(environ) -> bool:
    """Whether `ROTORJAX_CPU_FAST_COMPILE` is on (the default)."""
    value = environ.get(ENV_FAST_COMPILE, "on").strip().lower()
    if value in _OFF:
        return False
    if value not in ("", "on"):
        raise ValueError(f"{ENV_FAST_COMPILE} = {value!r} is not allowed: must be 'on' or 'off'")
    return True


#: XLA's CPU flag for its MLIR fusion emitters (on by default).
FUSION_EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters"


def use_fast_fusion_emitters(environ=os.environ) -> bool:
    """Under `ROTORJAX_CPU_FAST_COMPILE=on` (the default), have XLA's CPU compiler emit its
    fusions with its LLVM IR emitters, not its MLIR fusion emitters, before JAX's backend
    starts, unless the user's `XLA_FLAGS` sets `FUSION_EMITTERS_FLAG`. They compile a small
    kernel in about a third of the time (3.4 against 11.3 ms of CPU), and the README main
    job's two programs, with some 110 kernels beside their loops, in a quarter less
    (BENCHMARKS.md, session 31). Where every loop is one kernel (the default) the results
    are the same to the last bit; Newton's programs (a kernel launch per fusion and step)
    and the paper's scheme round otherwise in the last bits. The flag is XLA:CPU's alone.
    Returns whether it set it."""
    if not _fast_compile(environ) or not _ours_to_set(environ, FUSION_EMITTERS_FLAG):
        return False
    _add_xla_flag(environ, FUSION_EMITTERS_FLAG, "false")
    return True


def use_backend_options(environ=os.environ, plugins: bool | None = None) -> list[str]:
    """Set XLA's backend options before JAX's backend starts: every loop one CPU kernel
    (`loop_kernel_bytes`) and LLVM's fast compile (`fast_compile_options`), unless the
    user's `XLA_FLAGS` already sets `--xla_backend_extra_options`. Returns the options set
    (a byte threshold as `xla_cpu_small_while_loop_byte_threshold=N`). Other backends
    ignore the loop option."""
    if not _ours_to_set(environ, _EXTRA_OPTIONS_FLAG):
        return []
    threshold = loop_kernel_bytes(environ)
    options = [] if threshold is None else [f"{LOOP_KERNEL_OPTION}={threshold}"]
    options += fast_compile_options(environ, plugins)
    _add_xla_flag(environ, _EXTRA_OPTIONS_FLAG, ",".join(options) if options else None)
    return options


def default_cache_dir(environ=os.environ) -> Path:
    """The per-user cache folder: $XDG_CACHE_HOME/rotorjax/xla, else ~/.cache/rotorjax/xla."""
    base = environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "rotorjax" / "xla"


def cache_dir(flag: str | None, disabled: bool, environ=os.environ) -> Path | None:
    """The command line's compilation cache folder: `--no-cache` or
    `ROTORJAX_CACHE_DIR=off` turn it off; `--cache-dir`, then `ROTORJAX_CACHE_DIR`, then
    `JAX_COMPILATION_CACHE_DIR` move it; else `default_cache_dir`."""
    if disabled:
        return None
    value = flag or environ.get(ENV_CACHE_DIR) or environ.get("JAX_COMPILATION_CACHE_DIR")
    if value is not None and value.strip().lower() in _OFF:
        return None
    return Path(value) if value else default_cache_dir(environ)


def use_compilation_cache(folder: Path | None) -> Path | None:
    """Point JAX's persistent compilation cache at `folder` (before anything compiles);
    returns it, or None where there is none (no folder, or one that cannot be created)."""
    if folder is None:
        return None
    import warnings

    import jax

    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        warnings.warn(f"no compilation cache: cannot create {str(folder)!r} ({error.strerror})",
                      RuntimeWarning, stacklevel=2)  # fmt: skip
        return None
    jax.config.update("jax_compilation_cache_dir", str(folder))
    if "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:  # the user's wins
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return folder

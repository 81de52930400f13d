"""The command line's programs kept on disk (`rotorjax._program_cache`): the same bits as
`eqx.filter_jit`, loaded instead of traced, one per key, and nothing kept that cannot be
named safely."""

import os
import pickle
import subprocess
import sys
import threading
import zlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import CompileLog

import rotorjax as rj
from rotorjax import _batching, _program_cache, _program_key
from rotorjax._batching import map_in_chunks, point_function
from rotorjax._contact import normal_force
from rotorjax._program_cache import disk_cached_jit, keep_programs, program_key

#: A cheap rotorjax function (a trusted module, no closure), kept on disk.
cached_force = disk_cached_jit(normal_force)
PENETRATION = jnp.linspace(-1e-6, 3e-5, 7)
K_H, K_C = jnp.asarray(9.27e11), jnp.asarray(1.2e8)


@pytest.fixture
def new_process(monkeypatch):
    """Forget the programs this process loaded, as a new process would."""
    monkeypatch.setattr(_program_cache, "_LOADED", {})


def _files(folder):
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


def _bits(values):
    return [float(v).hex() for v in np.asarray(values).ravel()]


def test_a_kept_program_is_loaded_not_traced_and_gives_the_same_bits(tmp_path, caplog, new_process):
    expected = eqx.filter_jit(normal_force)(PENETRATION, K_H, K_C, epsilon=1e-6)
    with keep_programs(tmp_path):
        first = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    written = _files(tmp_path)
    assert len(written) == 1 and written[0].startswith("normal_force-")
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        again = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    assert log.names == []  # loaded from the file: nothing traced or compiled
    assert _files(tmp_path) == written
    assert _bits(first) == _bits(again) == _bits(expected)


def test_new_values_share_a_program_and_new_settings_or_shapes_do_not(tmp_path, new_process):
    with keep_programs(tmp_path):
        cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
        other = cached_force(PENETRATION * 2, jnp.asarray(5e11), K_C, epsilon=1e-6)
        assert len(_files(tmp_path)) == 1  # two floats, one program
        cached_force(PENETRATION, K_H, K_C, epsilon=2e-6)  # a static value
        cached_force(PENETRATION[:3], K_H, K_C, epsilon=1e-6)  # a shape
        cached_force(PENETRATION, K_H, K_C)  # epsilon None: the exact law
    assert len(_files(tmp_path)) == 4
    expected = eqx.filter_jit(normal_force)(PENETRATION * 2, jnp.asarray(5e11), K_C, epsilon=1e-6)
    assert _bits(other) == _bits(expected)


def test_an_unreadable_program_is_compiled_and_written_again(tmp_path, new_process):
    with keep_programs(tmp_path):
        expected = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    (path,) = tmp_path.iterdir()
    path.write_bytes(b"not a program")
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path):
        again = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    assert _bits(again) == _bits(expected)
    assert _program_cache._load(path) not in (None, _program_cache._NOT_SERIALIZABLE)


def test_a_program_with_a_host_callback_is_marked_and_traced_as_usual(tmp_path, new_process):
    checked = disk_cached_jit(eqx.error_if)  # a runtime check: a host callback on the CPU
    with keep_programs(tmp_path):
        out = checked(PENETRATION, PENETRATION > 1.0, "too deep")
    (path,) = tmp_path.iterdir()
    assert pickle.loads(zlib.decompress(path.read_bytes())) is None  # marked: not kept
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path):
        again = checked(PENETRATION, PENETRATION > 1.0, "too deep")
        with pytest.raises(Exception, match="too deep"):
            checked(PENETRATION, PENETRATION > 0.0, "too deep").block_until_ready()
    assert _bits(out) == _bits(again) == _bits(PENETRATION)


def _user_law(penetration, k_h, k_c):
    return normal_force(penetration, k_h, k_c, epsilon=1e-6)


class _UserSetting(eqx.Module):
    width: float = eqx.field(static=True)


@pytest.mark.parametrize(
    "fn", [_user_law, lambda p, k_h, k_c: normal_force(p, k_h, k_c)],
    ids=["a user's function", "a lambda"],
)  # fmt: skip
def test_a_function_from_outside_rotorjax_is_traced_as_usual_and_never_kept(fn, tmp_path):
    with keep_programs(tmp_path):
        out = disk_cached_jit(fn)(PENETRATION, K_H, K_C)
    assert _files(tmp_path) == []
    assert _bits(out) == _bits(eqx.filter_jit(fn)(PENETRATION, K_H, K_C))


def _closure(width):
    return lambda p: normal_force(p, K_H, K_C, epsilon=width)


@pytest.mark.parametrize(
    "value",
    [_UserSetting(1e-6), _UserSetting, _user_law, _closure(1e-6), object(),
     np.random.default_rng(0).random],
    ids=["a user's Module", "a user's class", "a user's function", "a closure", "an object",
         "a bound method"],
)  # fmt: skip
def test_a_static_value_that_cannot_be_named_safely_has_no_key(value):
    with pytest.raises(_program_key._Unnameable):
        program_key(normal_force, *jax.tree_util.tree_flatten(((PENETRATION, value), {})))


KEY_SCRIPT = """
import jax, jax.numpy as jnp
import rotorjax as rj
from rotorjax._contact import normal_force
from rotorjax._program_cache import program_key
args = ((jnp.zeros(7), jnp.asarray(1.0), jnp.asarray(2.0)), {"epsilon": 1e-6})
print(program_key(normal_force, *jax.tree_util.tree_flatten(args)))
"""


def test_a_programs_key_is_the_same_in_every_process():
    keys = [subprocess.run([sys.executable, "-c", KEY_SCRIPT], capture_output=True, text=True,
                           check=True).stdout.strip() for _ in range(2)]  # fmt: skip
    assert len(keys[0]) == 32 and keys[0] == keys[1]


def test_simulate_inside_keep_programs_gives_the_same_solution(tmp_path, caplog, new_process):
    settings = dict(n_transient=3, n_record=2, samples_per_rev=32)
    expected = rj.simulate(rj.RotorParams(), 131.0, **settings)
    with keep_programs(tmp_path):
        rj.simulate(rj.RotorParams(), 130.0, **settings)
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        kept = rj.simulate(rj.RotorParams(), 131.0, **settings)
    assert "jit(run_simulation)" not in log.names
    for name in ("poincare", "ys", "y_final", "max_penetration", "n_contact_changes", "status"):
        assert _bits(getattr(kept, name)) == _bits(getattr(expected, name)), name


def test_a_continuation_inside_keep_programs_loads_its_programs_and_the_same_branch(
    tmp_path, caplog, new_process
):
    """The branch, its tests and its special points: every program a continuation runs
    is kept (the command line's `continuation` then neither traces nor lowers them)."""
    settings = dict(steps_per_rev=64, n_transient=20, max_points=40)
    with keep_programs(tmp_path):
        first = rj.continuation(rj.RotorParams(), "omega", 134.0, 142.0, **settings)
    kept = {name.split("-")[0] for name in _files(tmp_path)}
    assert {"_transient", "_continue", "branch_tests", "_locate"} <= kept
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        again = rj.continuation(rj.RotorParams(), "omega", 134.0, 142.0, **settings)
    assert not {f"jit({name})" for name in kept} & set(log.names)
    assert int(first.sizes["point"]) > 3 and first.identical(again)


def test_a_lyapunov_exponent_inside_keep_programs_is_loaded_and_gives_the_same_bits(
    tmp_path, caplog, new_process
):
    """`rotorjax sensitivity`'s chaos test (and `simulate --json`'s) is kept too."""
    settings = dict(n_rev=6, n_discard=2, steps_per_rev=64)
    y0 = jnp.asarray([2e-4, 1e-4, 0, 0, 0, 0, 0, 0], dtype=float)
    expected = rj.lyapunov_exponent(rj.RotorParams(), 141.0, y0, **settings)
    with keep_programs(tmp_path):
        rj.lyapunov_exponent(rj.RotorParams(), 140.0, y0, **settings)
    assert [name.split("-")[0] for name in _files(tmp_path)] == ["_lyapunov_exponent"]
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        kept = rj.lyapunov_exponent(rj.RotorParams(), 141.0, y0, **settings)
    assert "jit(_lyapunov_exponent)" not in log.names
    assert _bits(kept) == _bits(expected)


#: argv: the programs' folder, and "older" to load as with a JAX that has no
#: `initialize_lapack` (0.7.2 and before).
LAPACK_SCRIPT = """
import sys
from pathlib import Path
import jax.numpy as jnp
import jax._src.lax.linalg
import rotorjax
from rotorjax._program_cache import disk_cached_jit, keep_programs
if sys.argv[2] == "older" and hasattr(jax._src.lax.linalg, "initialize_lapack"):
    del jax._src.lax.linalg.initialize_lapack  # (JAX 0.7.2 and before have none to delete)
matrix = jnp.array([[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]])
with keep_programs(Path(sys.argv[1])):
    x = disk_cached_jit(jnp.linalg.solve)(matrix, jnp.array([1.0, 2.0, 3.0]))
print([float(v).hex() for v in x])
"""


@pytest.mark.parametrize("jax_lapack", ["current", "older"])
def test_a_kept_program_with_lapack_calls_runs_in_a_new_process(tmp_path, jax_lapack):
    # A new process that loads the program has not traced it, and so has not set up
    # jaxlib's LAPACK kernels (it crashed before the loader did; with JAX 0.7.2, which
    # names their set-up otherwise, every load failed and the program compiled again).
    env = {**os.environ, "JAX_LOG_COMPILES": "1"}
    runs = [subprocess.run([sys.executable, "-c", LAPACK_SCRIPT, str(tmp_path), mode],
                           capture_output=True, text=True, env=env)
            for mode in ("current", jax_lapack)]  # fmt: skip
    assert [run.returncode for run in runs] == [0, 0], runs[1].stderr[-2000:]
    (path,) = tmp_path.iterdir()
    assert pickle.loads(zlib.decompress(path.read_bytes())) is not None  # kept
    assert "solve" in runs[0].stderr and "solve" not in runs[1].stderr  # loaded, not compiled
    assert runs[0].stdout == runs[1].stdout


JAX_CACHE_SCRIPT = """
import sys
from pathlib import Path
import jax, jax.numpy as jnp
import rotorjax
from rotorjax._contact import normal_force
from rotorjax._program_cache import disk_cached_jit, keep_programs
jax.config.update("jax_compilation_cache_dir", sys.argv[1])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
with keep_programs(Path(sys.argv[2])):
    force = disk_cached_jit(normal_force)(jnp.linspace(0, 3e-5, 5), 9.27e11, 1.2e8)
print([float(v).hex() for v in force])
"""


def test_a_program_is_kept_from_a_fresh_compile_even_when_jaxs_cache_holds_it(tmp_path):
    # An executable that JAX loads from its persistent cache serializes to one that cannot
    # run: a program compiled again (its file lost) must not come from there.
    jax_cache, programs = tmp_path / "jax", tmp_path / "programs"

    def run():
        return subprocess.run([sys.executable, "-c", JAX_CACHE_SCRIPT, str(jax_cache),
                               str(programs)], capture_output=True, text=True)  # fmt: skip

    first = run()
    for path in programs.iterdir():
        path.unlink()
    runs = [first, run(), run()]  # compiled, compiled again, loaded
    assert [r.returncode for r in runs] == [0, 0, 0], runs[-1].stderr[-2000:]
    assert runs[0].stdout == runs[1].stdout == runs[2].stdout


def test_without_jit_a_call_runs_as_usual_and_keeps_nothing(tmp_path):
    with keep_programs(tmp_path), jax.disable_jit():
        out = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    assert _files(tmp_path) == []
    # As usual is as the function itself runs without jit: op by op (the smoothed law is
    # jitted inside, and compiled it rounds some results apart).
    with jax.disable_jit():
        assert _bits(out) == _bits(normal_force(PENETRATION, K_H, K_C, epsilon=1e-6))


def _decay(y0, rate):
    return jax.lax.fori_loop(0, 50, lambda i, y: y - rate * y * y, y0)


#: The same loop, compiled as one kernel (the default) and as XLA's thunks.
decay_kernel = disk_cached_jit(_decay)
decay_thunks = disk_cached_jit(_decay, loop_kernels=False)
DECAY_Y0, DECAY_RATE = jnp.linspace(0.1, 1.0, 16), jnp.asarray(0.01)


def _one_kernel(compiled) -> bool:
    """Whether XLA hoisted the loop into one kernel (a JAX or an equinox `Compiled`)."""
    return "xla_cpu_small_call" in getattr(compiled, "compiled", compiled).as_text()


def test_loop_kernels_false_compiles_the_loop_as_thunks(tmp_path, new_process, monkeypatch):
    assert _one_kernel(decay_kernel._jitted.lower(DECAY_Y0, DECAY_RATE).compile())
    assert not _one_kernel(decay_thunks._jitted.lower(DECAY_Y0, DECAY_RATE).compile())
    monkeypatch.setattr(_program_key, "_trusted", lambda module: True)  # keep this test's
    with keep_programs(tmp_path):
        decay_thunks(DECAY_Y0, DECAY_RATE)
    (kept,) = _program_cache._LOADED.values()  # the program this call compiled and wrote
    assert len(_files(tmp_path)) == 1 and not _one_kernel(kept[0])


def test_a_program_kept_with_loop_kernels_is_not_loaded_for_one_without(
    tmp_path, new_process, monkeypatch
):
    monkeypatch.setattr(_program_key, "_trusted", lambda module: True)  # keep this test's
    monkeypatch.setenv("ROTORJAX_CPU_LOOP_KERNELS", "all")
    decay_all = disk_cached_jit(_decay, loop_kernels=False)  # its options read now: none
    with keep_programs(tmp_path):
        decay_all(DECAY_Y0, DECAY_RATE)
        decay_thunks(DECAY_Y0, DECAY_RATE)  # the same function and arguments, other options
    assert len(_files(tmp_path)) == 2


def test_loop_kernels_false_under_jit_is_traced_into_the_enclosing_program():
    # JAX refuses compiler options on a nested jit: the enclosing program decides.
    outer = jax.jit(lambda rate: decay_thunks(DECAY_Y0, rate))
    assert _one_kernel(outer.lower(DECAY_RATE).compile())
    expected = [float(y) for y in _decay(DECAY_Y0, 0.02)]
    assert [float(y) for y in outer(jnp.asarray(0.02))] == pytest.approx(expected, rel=1e-14)


def test_loop_kernels_false_under_jvp_alone_keeps_its_options(caplog):
    # Under `jax.jvp` without jit the derivative is a program of its own (JAX would refuse
    # the options if it were staged): the same values as without jit, to rounding.
    with CompileLog(caplog) as log:
        value, slope = jax.jvp(lambda r: decay_thunks(DECAY_Y0, r), (DECAY_RATE,), (1.0,))
    assert any("_decay" in name for name in log.names)
    expected = jax.jvp(lambda r: _decay(DECAY_Y0, r), (DECAY_RATE,), (1.0,))
    assert np.allclose(value, expected[0], rtol=1e-14) and np.allclose(
        slope, expected[1], rtol=1e-12
    )


def _decay_point(rate, y0):
    return _decay(y0, rate)


def test_map_in_chunks_without_loop_kernels_runs_the_points_as_thunks():
    point = point_function(_decay_point)
    program = _batching._one_device_newton_call._jitted.lower(point, DECAY_RATE, DECAY_Y0)
    assert not _one_kernel(program.compile())
    out = map_in_chunks(point, DECAY_RATE, DECAY_Y0, shard=False, loop_kernels=False)
    assert np.allclose(out, _decay(DECAY_Y0, DECAY_RATE), rtol=1e-14, atol=0)


def test_map_in_chunks_refuses_a_sharded_call_without_loop_kernels():
    with pytest.raises(ValueError, match="loop_kernels=False is not allowed with shard=True"):
        map_in_chunks(point_function(_decay_point), DECAY_RATE, DECAY_Y0, loop_kernels=False)


@pytest.mark.parametrize("kept_before", [False, True], ids=["compiled", "loaded"])
def test_meanwhile_runs_its_task_once_in_another_thread_when_a_program_starts(
    tmp_path, new_process, kept_before
):
    if kept_before:
        with keep_programs(tmp_path):
            cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
        _program_cache._LOADED.clear()
    runs, done = [], threading.Event()

    def task():
        runs.append(threading.current_thread() is threading.main_thread())
        done.set()

    with keep_programs(tmp_path), _program_cache.meanwhile(task):
        cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
        cached_force(PENETRATION * 2, K_H, K_C, epsilon=1e-6)
        assert done.wait(timeout=10)
    for thread in threading.enumerate():
        if thread.name == "meanwhile":
            thread.join(timeout=10)
    assert runs == [False]


def test_meanwhile_does_not_run_its_task_where_no_program_is_kept():
    runs = []
    with keep_programs(None), _program_cache.meanwhile(lambda: runs.append(1)):
        cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    assert runs == []


def test_compile_ahead_gives_the_outputs_structure_and_the_call_waits_for_its_compile(
    tmp_path, caplog, new_process
):
    expected = eqx.filter_jit(normal_force)(PENETRATION, K_H, K_C, epsilon=1e-6)
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        structure = cached_force.compile_ahead(PENETRATION, K_H, K_C, epsilon=1e-6)
        out = cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    assert isinstance(structure, jax.ShapeDtypeStruct)
    assert (structure.shape, structure.dtype) == (out.shape, out.dtype)
    assert log.names == ["jit(normal_force)"]  # once, ahead: the call waited for it
    assert len(_files(tmp_path)) == 1 and _bits(out) == _bits(expected)


def test_compile_ahead_starts_nothing_where_the_call_is_not_compiled_and_kept(
    tmp_path, new_process
):
    assert cached_force.compile_ahead(PENETRATION, K_H, K_C, epsilon=1e-6) is None  # no folder
    with keep_programs(tmp_path):
        cached_force(PENETRATION, K_H, K_C, epsilon=1e-6)
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path):  # kept already: the call loads it
        assert cached_force.compile_ahead(PENETRATION, K_H, K_C, epsilon=1e-6) is None
    assert _program_cache._PENDING == {}


def test_fresh_compiles_side_by_side_set_jaxs_cache_aside_until_the_last_ends(monkeypatch):
    from jax._src import compilation_cache

    monkeypatch.setattr(compilation_cache, "_cache_checked", True)
    monkeypatch.setattr(compilation_cache, "_cache_used", True)
    with _program_cache._fresh_compile() as first:
        with _program_cache._fresh_compile() as second:
            assert compilation_cache._cache_used is False
        assert compilation_cache._cache_used is False  # the first still compiles
    assert first and second and compilation_cache._cache_used is True


def _decay_out(rate, y0):
    return {"y": _decay(y0, rate)}


def _decay_drop(rate, batched):
    y0, out = batched
    return {"drop": (y0 - out["y"]) / rate}


def test_map_in_chunks_then_runs_a_second_program_on_each_points_output(
    tmp_path, caplog, new_process, monkeypatch
):
    monkeypatch.setattr(_program_key, "_trusted", lambda module: True)  # keep this test's
    first, then = point_function(_decay_out), (point_function(_decay_drop), DECAY_RATE)
    y = _decay(DECAY_Y0, DECAY_RATE)
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        out = map_in_chunks(first, DECAY_RATE, DECAY_Y0, then=then)
    assert sorted(out) == ["drop", "y"] and log.names == ["jit(_sharded_call)"] * 2
    np.testing.assert_allclose(out["y"], y, rtol=1e-14, atol=0)
    np.testing.assert_allclose(out["drop"], (DECAY_Y0 - y) / DECAY_RATE, rtol=1e-12, atol=0)
    assert len(_files(tmp_path)) == 2
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        again = map_in_chunks(first, DECAY_RATE, DECAY_Y0, then=then)
    assert log.names == [] and all(_bits(again[k]) == _bits(out[k]) for k in out)


def test_a_bifurcation_inside_keep_programs_compiles_its_two_programs_ahead_to_the_same_bits(
    tmp_path, caplog, new_process, monkeypatch
):
    import xarray as xr

    compiled_in, run = [], _program_cache._Pending.run

    def spied(pending, *args):
        compiled_in.append(threading.current_thread().name)
        return run(pending, *args)

    monkeypatch.setattr(_program_cache._Pending, "run", spied)

    settings = dict(n_transient=5, n_record=4, samples_per_rev=64, n_lyapunov=3)
    omegas = np.linspace(150.0, 450.0, 8)
    expected = rj.bifurcation(rj.RotorParams(), omegas, **settings)  # as jax.jit compiles
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        kept = rj.bifurcation(rj.RotorParams(), omegas, **settings)
    assert log.names.count("jit(_sharded_call)") == 2  # the solves, then the exponents
    assert compiled_in == ["compile_ahead"] * 2 and len(_files(tmp_path)) == 2
    xr.testing.assert_identical(kept, expected)
    _program_cache._LOADED.clear()
    with keep_programs(tmp_path), CompileLog(caplog) as log:
        again = rj.bifurcation(rj.RotorParams(), omegas, **settings)
    assert "jit(_sharded_call)" not in log.names
    xr.testing.assert_identical(again, expected)

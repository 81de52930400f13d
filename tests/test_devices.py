"""Every core by default, the same results on any number of devices, and the command line's
warm start from its persistent compilation cache."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import hypothesis
import hypothesis.strategies as st
import jax
import pytest
from helpers import run_on_host_devices

import rotorjax as rj
from rotorjax._batching import DEFAULT_CHUNK, VECTOR_LANES, chunk_layout
from rotorjax._cli._main import PROGRAM_FOLDER
from rotorjax._platform import (
    FAST_COMPILE_OPTIONS,
    FUSION_EMITTERS_FLAG,
    LOOP_KERNEL_BYTES,
    cache_dir,
    cpu_has_avx512,
    fast_compile_options,
    host_device_count,
    loop_kernel_bytes,
    use_all_cores,
    use_backend_options,
    use_fast_fusion_emitters,
    use_lane_independent_scheduler,
    use_wide_vectors,
    vector_width,
    without_loop_kernels,
    xla_knows,
)

#: As hex floats: `bifurcation` (sharded fixed steps, exponents included), `grid` (sharded),
#: an adaptive smooth `bifurcation` (sharded), an event-located exact one (sharded, its chunk
#: of five points, eight lanes, in lockstep) and an event-located grid study (the grid
#: runner, sharded, chunks of two points). The first two split their points into chunks of
#: other sizes on one and two devices (`CHUNKS`); the event-located ones keep theirs.
SCRIPT = """
import json, os, sys, tempfile
from pathlib import Path
import jax, numpy as np, xarray as xr
import rotorjax as rj
from rotorjax._runner import run_grid_study
hexes = lambda a: [float(v).hex() for v in np.asarray(a).ravel()]
ds = rj.bifurcation(rj.RotorParams(), np.linspace(100, 200, 16), n_transient=10, n_record=4,
                    samples_per_rev=64, n_lyapunov=5, batch_size=16)
smooth = rj.grid(rj.RotorParams(), {"omega": [120.0, 140.0, 160.0, 180.0],
                 "k_s": [2e7, 3e7, 4e7, 5e7]}, n_transient=5, n_record=2, samples_per_rev=64)
adaptive = rj.bifurcation(rj.RotorParams(), [150.0, 300.0, 400.0], adaptive=True, n_transient=2,
                          n_record=2, samples_per_rev=16, steps_per_rev=64, batch_size=1,
                          n_lyapunov=3, max_steps=20000)
exact = rj.bifurcation(rj.RotorParams(), [140.0, 150.0, 300.0, 400.0, 500.0], contact="exact",
                       n_transient=3, n_record=2, samples_per_rev=16, lyapunov=False)
study = rj.GridStudy.from_toml('''
[axes]
omega = [140.0, 150.0, 300.0, 500.0]
[solver]
contact = "exact"
n_transient = 3
n_record = 2
samples_per_rev = 1
[outputs]
keep = ["poincare", "diagnostics"]
[run]
chunk_size = 2
''')
with tempfile.TemporaryDirectory() as folder:
    summary = run_grid_study(study, Path(folder) / "exact.zarr", progress=False)
    store = xr.open_zarr(Path(folder) / "exact.zarr").load()
print(json.dumps({"devices": len(jax.devices()), "study_devices": summary["devices"],
                  "flags": os.environ.get("XLA_FLAGS", ""),
                  "exact_study": hexes(store.poincare) + hexes(store.status),
                  "bifurcation": hexes(ds.poincare) + hexes(ds.lyapunov) + hexes(ds.motion),
                  "grid": hexes(smooth.poincare) + hexes(smooth.max_penetration),
                  "adaptive_bifurcation": hexes(adaptive.poincare) + hexes(adaptive.status),
                  "exact_bifurcation": hexes(exact.poincare) + hexes(exact.status)}))
"""

#: (points, chunk_size) of SCRIPT's `bifurcation` and `grid`.
CHUNKS = {"bifurcation": (16, 16), "grid": (16, None)}


def _run(devices):
    return run_on_host_devices(SCRIPT, devices)


@pytest.fixture(scope="module")
def one_and_two():
    return _run(1), _run(2)


def test_the_library_uses_the_devices_it_was_given(one_and_two):
    one, two = one_and_two
    assert (one["devices"], two["devices"]) == (1, 2)
    assert (one["study_devices"], two["study_devices"]) == (1, 2)  # event-located, too


def test_every_contact_mode_runs_in_bifurcation(one_and_two):
    one, _ = one_and_two
    for result, n in (("adaptive_bifurcation", 3), ("exact_bifurcation", 5), ("exact_study", 4)):
        statuses = [float.fromhex(h) for h in one[result][-n:]]
        assert statuses == [0.0] * n, result


@pytest.mark.parametrize(
    "result", ["bifurcation", "grid", "adaptive_bifurcation", "exact_bifurcation", "exact_study"]
)
def test_results_do_not_depend_on_the_number_of_devices(one_and_two, result):
    one, two = one_and_two
    assert one[result] == two[result]  # to the last bit


@pytest.mark.parametrize("result", list(CHUNKS))
def test_the_device_comparison_splits_into_other_chunks(result):
    # So that the comparison above also finds any dependence on the chunk's size.
    total, chunk_size = CHUNKS[result]
    chunks = [chunk_layout(total, n, chunk_size)[0] for n in (1, 2)]
    assert chunks[0] != chunks[1]


@hypothesis.settings(deadline=None, max_examples=300)
@hypothesis.given(
    total=st.integers(1, 5000),
    n_devices=st.integers(1, 8),
    chunk_size=st.none() | st.integers(1, 600),
)
def test_chunk_layout_covers_every_point_in_the_fewest_calls(total, n_devices, chunk_size):
    chunk, n_calls = chunk_layout(total, n_devices, chunk_size)
    limit = min(chunk_size or DEFAULT_CHUNK, total)
    lanes = VECTOR_LANES if limit >= VECTOR_LANES else 1
    usable = limit - limit % lanes  # the largest chunk allowed
    assert n_calls * n_devices * chunk >= total  # every point
    assert (n_calls - 1) * n_devices * usable < total  # no fewer calls would do
    # Several points: whole vectors, one of VECTOR_LANES where the limit is smaller.
    assert chunk <= max(usable, VECTOR_LANES)
    assert chunk >= min(2, chunk_size or DEFAULT_CHUNK)
    if chunk > 1:
        assert chunk % VECTOR_LANES == 0
        assert n_calls * n_devices * chunk - total < n_calls * n_devices * VECTOR_LANES


def test_host_device_count_follows_the_variable():
    assert host_device_count({}) == (os.cpu_count() or 1)
    assert host_device_count({"ROTORJAX_HOST_DEVICES": "off"}) is None
    assert host_device_count({"ROTORJAX_HOST_DEVICES": "3"}) == 3
    with pytest.raises(ValueError, match="ROTORJAX_HOST_DEVICES = 'many'"):
        host_device_count({"ROTORJAX_HOST_DEVICES": "many"})


def test_a_users_xla_flags_win_and_a_started_backend_is_left_alone():
    flags = {"XLA_FLAGS": "--xla_force_host_platform_device_count=5"}
    assert use_all_cores(flags) is None and flags["XLA_FLAGS"].endswith("=5")
    jax.devices()  # JAX's backend starts
    environ = {"ROTORJAX_HOST_DEVICES": "4"}
    assert use_all_cores(environ) is None and "XLA_FLAGS" not in environ


#: A smooth and a located exact trajectory (hex floats), and the XLA_FLAGS rotorjax set.
WIDTH_SCRIPT = """
import json, os
import numpy as np
import rotorjax as rj
hexes = lambda a: [float(v).hex() for v in np.asarray(a).ravel()]
kw = dict(n_transient=20, n_record=2, samples_per_rev=64)
smooth = rj.simulate(rj.RotorParams(), 500.0, **kw)
exact = rj.simulate(rj.RotorParams(), 140.0, contact="exact", adaptive=False, **kw)
print(json.dumps({"flags": os.environ.get("XLA_FLAGS", ""),
                  "results": hexes(smooth.ys) + hexes(exact.ys) + hexes(exact.max_penetration)}))
"""


def _run_with(environ, script=WIDTH_SCRIPT):
    return run_on_host_devices(script, 1, environ)


def test_vector_width_follows_the_variable_and_the_cpu():
    assert vector_width({}, avx512=True) == 512 and vector_width({}, avx512=False) is None
    assert vector_width({"ROTORJAX_CPU_VECTOR_WIDTH": "256"}, avx512=True) == 256
    assert vector_width({"ROTORJAX_CPU_VECTOR_WIDTH": "off"}, avx512=True) is None
    with pytest.raises(ValueError, match="ROTORJAX_CPU_VECTOR_WIDTH = '300'"):
        vector_width({"ROTORJAX_CPU_VECTOR_WIDTH": "300"})
    assert cpu_has_avx512("flags\t\t: fpu sse2 avx2 avx512f avx512dq\n")
    assert not cpu_has_avx512("flags\t\t: fpu sse2 avx2 avx512_vnni_like\n")


def test_results_do_not_depend_on_the_vector_width():
    narrow = _run_with({"ROTORJAX_CPU_VECTOR_WIDTH": "256"})
    wide = _run_with({"ROTORJAX_CPU_VECTOR_WIDTH": "512"})
    assert "--xla_cpu_prefer_vector_width=256" in narrow["flags"]
    assert "--xla_cpu_prefer_vector_width=512" in wide["flags"]
    assert narrow["results"] == wide["results"]  # to the last bit


def test_a_users_vector_width_wins():
    script = "import json, os, rotorjax; print(json.dumps({'flags': os.environ['XLA_FLAGS']}))"
    user = _run_with({"XLA_FLAGS": "--xla_cpu_prefer_vector_width=128",
                      "ROTORJAX_CPU_VECTOR_WIDTH": "512"}, script)  # fmt: skip
    widths = [f for f in user["flags"].split() if f.startswith("--xla_cpu_prefer_vector_width")]
    assert widths == ["--xla_cpu_prefer_vector_width=128"]


def test_loop_kernels_follow_the_variable():
    assert loop_kernel_bytes({}) == LOOP_KERNEL_BYTES  # the default: every loop
    assert loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": ""}) == LOOP_KERNEL_BYTES
    assert loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": "off"}) is None  # XLA's own
    assert loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": "on"}) == LOOP_KERNEL_BYTES
    assert loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": "all"}) == LOOP_KERNEL_BYTES
    assert loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": "4096"}) == 4096
    for bad in ("-1", "big"):
        with pytest.raises(ValueError, match=f"ROTORJAX_CPU_LOOP_KERNELS = '{bad}'"):
            loop_kernel_bytes({"ROTORJAX_CPU_LOOP_KERNELS": bad})


#: Whether XLA made the step loop of a short solve one kernel (its hoisted call).
LOOP_SCRIPT = """
import json, os, jax, rotorjax as rj
solve = jax.jit(lambda w: rj.simulate(rj.RotorParams(), w, n_transient=2, n_record=2))
one_kernel = "xla_cpu_small_call" in solve.lower(140.0).compile().as_text()
print(json.dumps({"flags": os.environ.get("XLA_FLAGS", ""), "one_kernel": one_kernel}))
"""


@pytest.mark.parametrize("setting", [None, "off"])
def test_the_step_loop_is_one_kernel_unless_turned_off(setting):
    asked = {} if setting is None else {"ROTORJAX_CPU_LOOP_KERNELS": setting}
    run = _run_with(asked, LOOP_SCRIPT)
    assert run["one_kernel"] is (setting is None)
    assert ("xla_cpu_small_while_loop_byte_threshold" in run["flags"]) is (setting is None)


def test_newton_programs_without_loop_kernels_add_the_pass_to_the_users_disabled_ones():
    assert without_loop_kernels({}) == {"xla_disable_hlo_passes": "small-while-loop-hoisting"}
    user = {"XLA_FLAGS": "--xla_disable_hlo_passes=algsimp,cse --xla_foo=1"}
    assert without_loop_kernels(user) == {
        "xla_disable_hlo_passes": "algsimp,cse,small-while-loop-hoisting"
    }
    user = {"XLA_FLAGS": "--xla_disable_hlo_passes=small-while-loop-hoisting"}
    assert without_loop_kernels(user) == {"xla_disable_hlo_passes": "small-while-loop-hoisting"}
    for setting in ("all", "off", "4096"):  # one setting for every program
        assert without_loop_kernels({"ROTORJAX_CPU_LOOP_KERNELS": setting}) == {}


def test_a_users_backend_options_win():
    user = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"
    run = _run_with({"XLA_FLAGS": user}, LOOP_SCRIPT)  # rotorjax's default is on
    extra = [f for f in run["flags"].split() if f.startswith("--xla_backend_extra_options")]
    assert extra == [user] and not run["one_kernel"]


def test_fast_compile_follows_the_variable_and_the_plugins():
    assert fast_compile_options({}, plugins=False) == FAST_COMPILE_OPTIONS  # the default
    assert fast_compile_options({"ROTORJAX_CPU_FAST_COMPILE": "on"}, plugins=False)
    assert fast_compile_options({"ROTORJAX_CPU_FAST_COMPILE": "off"}, plugins=False) == ()
    assert fast_compile_options({}, plugins=True) == ()  # a GPU's compiler is LLVM too
    with pytest.raises(ValueError, match="ROTORJAX_CPU_FAST_COMPILE = 'fast'"):
        fast_compile_options({"ROTORJAX_CPU_FAST_COMPILE": "fast"})


def test_backend_options_join_the_loop_threshold_and_the_llvm_options(monkeypatch):
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: False)
    environ = {"ROTORJAX_CPU_LOOP_KERNELS": "4096"}
    options = use_backend_options(environ, plugins=False)
    assert options == ["xla_cpu_small_while_loop_byte_threshold=4096", *FAST_COMPILE_OPTIONS]
    assert environ["XLA_FLAGS"] == f"--xla_backend_extra_options={','.join(options)}"
    environ = {"ROTORJAX_CPU_LOOP_KERNELS": "off", "ROTORJAX_CPU_FAST_COMPILE": "off"}
    assert use_backend_options(environ, plugins=False) == [] and "XLA_FLAGS" not in environ


def test_the_lane_independent_scheduler_is_set_unless_the_user_sets_it(monkeypatch):
    # The 1-and-2-device comparison above runs under it (its exponents need it).
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: False)
    environ = {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"}
    assert use_lane_independent_scheduler(environ)
    flag = "--xla_cpu_enable_concurrency_optimized_scheduler"
    assert environ["XLA_FLAGS"] == f"--xla_cpu_prefer_vector_width=256 {flag}=false"
    user = {"XLA_FLAGS": f"{flag}=true"}
    assert not use_lane_independent_scheduler(user) and user["XLA_FLAGS"] == f"{flag}=true"
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: True)
    started = {}
    assert not use_lane_independent_scheduler(started) and "XLA_FLAGS" not in started


def test_results_do_not_depend_on_fast_compile():
    slow = _run_with({"ROTORJAX_CPU_FAST_COMPILE": "off"})
    fast = _run_with({"ROTORJAX_CPU_FAST_COMPILE": "on"})
    assert FAST_COMPILE_OPTIONS[0] not in slow["flags"]
    assert FUSION_EMITTERS_FLAG not in slow["flags"]
    assert all(option in fast["flags"] for option in FAST_COMPILE_OPTIONS)
    assert f"{FUSION_EMITTERS_FLAG}=false" in fast["flags"]
    assert slow["results"] == fast["results"]  # to the last bit


@pytest.mark.parametrize(
    "result", ["bifurcation", "grid", "adaptive_bifurcation", "exact_bifurcation", "exact_study"]
)
def test_batched_results_do_not_depend_on_fast_compile(one_and_two, slow_compile, result):
    # The exponents, the grid runner and the event path too, on one device.
    fast, _ = one_and_two
    assert f"{FUSION_EMITTERS_FLAG}=false" in fast["flags"]
    assert FUSION_EMITTERS_FLAG not in slow_compile["flags"]
    assert fast[result] == slow_compile[result]  # to the last bit


@pytest.fixture(scope="module")
def slow_compile():
    return run_on_host_devices(SCRIPT, 1, {"ROTORJAX_CPU_FAST_COMPILE": "off"})


def test_fast_fusion_emitters_follow_the_variable_and_a_users_flag(monkeypatch):
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: False)
    environ = {"XLA_FLAGS": "--xla_cpu_prefer_vector_width=256"}
    assert use_fast_fusion_emitters(environ)  # the default
    assert environ["XLA_FLAGS"] == f"--xla_cpu_prefer_vector_width=256 {FUSION_EMITTERS_FLAG}=false"
    off = {"ROTORJAX_CPU_FAST_COMPILE": "off"}
    assert not use_fast_fusion_emitters(off) and "XLA_FLAGS" not in off
    mine = f"{FUSION_EMITTERS_FLAG}=true"
    user = {"XLA_FLAGS": mine}
    assert not use_fast_fusion_emitters(user) and user["XLA_FLAGS"] == mine
    with pytest.raises(ValueError, match="ROTORJAX_CPU_FAST_COMPILE = 'fast'"):
        use_fast_fusion_emitters({"ROTORJAX_CPU_FAST_COMPILE": "fast"})
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: True)
    started = {}
    assert not use_fast_fusion_emitters(started) and "XLA_FLAGS" not in started


#: Starts JAX's backend: XLA reads its flags then, and LLVM's options at the first compile.
BACKEND_SCRIPT = "import jax; print(float((jax.numpy.ones(2) + 1).sum()))"


def _backend_starts_with(xla_flags):
    environ = {**os.environ, "XLA_FLAGS": xla_flags, "JAX_PLATFORMS": "cpu"}
    return subprocess.run([sys.executable, "-c", BACKEND_SCRIPT], env=environ,
                          capture_output=True, text=True).returncode == 0  # fmt: skip


@pytest.mark.parametrize(
    "xla_flags, option",
    [
        ("--xla_rotorjax_no_such_flag=1", "--xla_rotorjax_no_such_flag=1"),
        ("--xla_backend_extra_options=-rotorjax-no-such-option", "-rotorjax-no-such-option"),
        (f"{FUSION_EMITTERS_FLAG}=false", FUSION_EMITTERS_FLAG),
        ("--xla_backend_extra_options=-enable-misched=false", "-enable-misched=false"),
    ],
)
def test_xla_knows_the_flags_and_options_xla_accepts(xla_flags, option):
    # XLA aborts at backend start on a flag it does not know, LLVM on an unknown option.
    assert xla_knows(option) == _backend_starts_with(xla_flags)


def test_every_flag_and_option_rotorjax_sets_is_one_this_jaxlib_knows():
    flags = run_on_host_devices("import json, os, rotorjax; print(json.dumps("
                                "{'flags': os.environ['XLA_FLAGS']}))", 1)["flags"]  # fmt: skip
    extra = [f.split("=", 1)[1] for f in flags.split() if f.startswith("--xla_backend_extra")]
    options = [option for value in extra for option in value.split(",") if option.startswith("-")]
    assert options and all(xla_knows(o) for o in options)
    assert all(xla_knows(flag) for flag in flags.split())


def test_xla_knows_reads_a_library_that_is_not_elf_whole_and_an_unreadable_one_as_known(
    tmp_path, monkeypatch
):
    from rotorjax import _platform

    library = tmp_path / "libxla.dylib"
    monkeypatch.setattr(_platform, "_native_library", lambda: library)
    monkeypatch.setattr(_platform, "_library_has", _platform._library_has.__wrapped__)
    library.write_bytes(b"\xcf\xfa\xed\xfe" + b"\0" * 64 + b"xla_made_up_flag\0-made-up-option\0")
    assert xla_knows("--xla_made_up_flag=1") and xla_knows("-made-up-option=true")
    assert not xla_knows("--xla_made_up") and not xla_knows("--xla_other_flag")
    library.write_bytes(b"")  # nothing to map: cannot tell, so set as before
    assert xla_knows("--xla_other_flag")


def test_flags_and_options_xla_does_not_know_are_not_set(monkeypatch):
    monkeypatch.setattr("rotorjax._platform.backend_started", lambda: False)
    unknown = {FUSION_EMITTERS_FLAG, "--xla_cpu_prefer_vector_width", FAST_COMPILE_OPTIONS[0]}
    monkeypatch.setattr("rotorjax._platform.xla_knows", lambda option: option not in unknown)
    environ = {"ROTORJAX_HOST_DEVICES": "2"}
    assert use_all_cores(environ) == 2
    assert use_wide_vectors(environ, avx512=True) is None
    assert not use_fast_fusion_emitters(environ)
    assert use_lane_independent_scheduler(environ)
    assert use_backend_options(environ, plugins=False) == [
        f"xla_cpu_small_while_loop_byte_threshold={LOOP_KERNEL_BYTES}",
        *FAST_COMPILE_OPTIONS[1:],
    ]
    assert not any(option in environ["XLA_FLAGS"] for option in unknown)


def test_cache_folder_follows_flag_then_variables():
    home = {"XDG_CACHE_HOME": "/c"}
    assert cache_dir(None, False, home) == Path("/c/rotorjax/xla")
    assert cache_dir("/d", False, {"ROTORJAX_CACHE_DIR": "/e"}) == Path("/d")
    assert cache_dir(None, False, {"ROTORJAX_CACHE_DIR": "/e"}) == Path("/e")
    assert cache_dir(None, False, {"ROTORJAX_CACHE_DIR": "off"}) is None
    assert cache_dir("/d", True, {}) is None


def _tree(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_cli_writes_its_compilation_cache_and_reads_it_on_a_second_run(tmp_path):
    cache = tmp_path / "cache"
    cmd = [sys.executable, "-m", "rotorjax", "--cache-dir", str(cache), "simulate",
           "--omega", "123.4", "--n-transient", "3", "--n-record", "2", "--samples-per-rev",
           "48", "--n-lyapunov", "3", "--json"]  # fmt: skip
    env = {**os.environ, "JAX_LOG_COMPILES": "1"}
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    assert "Compiling jit(run_simulation)" in first.stderr
    programs = sorted(p.name for p in (cache / PROGRAM_FOLDER).iterdir())
    assert [name.split("-")[0] for name in programs] == ["classify", "run_simulation"]
    written = _tree(cache)
    # The second run loads its programs: it neither traces, lowers nor compiles them.
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    assert "run_simulation" not in second.stderr and "classify" not in second.stderr
    assert _tree(cache) == written  # nothing new to write
    # Without them, it compiles them again, under the same names (keys).
    shutil.rmtree(cache / PROGRAM_FOLDER)
    third = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    assert "Compiling jit(run_simulation)" in third.stderr
    assert sorted(p.name for p in (cache / PROGRAM_FOLDER).iterdir()) == programs
    plain = subprocess.run([*cmd[:3], "--no-cache", *cmd[5:]], capture_output=True, text=True,
                           check=True)  # fmt: skip
    outputs = [json.loads(run.stdout) for run in (first, second, third, plain)]
    assert all(out == outputs[0] for out in outputs)  # the same numbers, to the last bit


def test_cli_without_cache_writes_nothing(tmp_path):
    cache = tmp_path / "cache"
    cmd = [sys.executable, "-m", "rotorjax", "--cache-dir", str(cache), "--no-cache", "info"]
    subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert not cache.exists()


def test_importing_rotorjax_compiles_nothing_and_leaves_the_backend_unstarted():
    code = ("import rotorjax\nfrom jax._src import xla_bridge\n"
            "print(xla_bridge.backends_are_initialized())")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "JAX_LOG_COMPILES": "1"})  # fmt: skip
    assert out.stdout.strip() == "False" and "Compiling" not in out.stderr
    assert rj.__version__ != "0+unknown"


def test_importing_rotorjax_leaves_the_result_libraries_unloaded_until_used():
    # The public names are imported on first use: `import rotorjax` (and so every CLI
    # call) pays for xarray, zarr and optax only when a result needs them. `grid` imports
    # xarray only to build its Dataset (the CLI imports it beside XLA); a store needs it.
    code = ("import sys, rotorjax\nheavy = ('xarray', 'zarr', 'optax', 'matplotlib')\n"
            "before = [m for m in heavy if m in sys.modules]\nrotorjax.grid\n"
            "after_grid = 'xarray' in sys.modules\nrotorjax.open_grid\n"
            "print(before, after_grid, 'xarray' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == "[] False True"


def test_every_public_name_is_the_object_its_module_defines():
    import importlib

    from rotorjax import _PUBLIC

    assert {name for name in dir(rj) if not name.startswith("_")} == set(_PUBLIC)
    for name, (module, attribute) in _PUBLIC.items():
        defined = importlib.import_module(module, "rotorjax")
        assert getattr(rj, name) is (defined if attribute is None else getattr(defined, attribute))
    with pytest.raises(AttributeError, match="has no attribute 'simulation'"):
        rj.simulation  # noqa: B018

"""Grid studies: TOML parsing and validation, the chunked sharded runner, the store, resume."""

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import zarr

import rotorjax as rj
from rotorjax._cli import main
from rotorjax._runner import run_grid_study
from rotorjax._store import open_grid
from rotorjax._study import GridStudy, load_grid_study

ROOT = Path(__file__).parent.parent
TINY = ROOT / "studies" / "grids" / "tiny.toml"
TINY_TEXT = TINY.read_text()


def variant(text: str, old: str, new: str) -> str:
    """`text` with `old` (which must occur once) replaced by `new`."""
    assert text.count(old) == 1, f"{old!r} is not in the study once"
    return text.replace(old, new)


def grid_command(study, store, *extra):
    return [sys.executable, "-m", "rotorjax", "grid", str(study), "--store", str(store), *extra]


def two_device_env(cache):
    """Two forced CPU devices; compiled programs kept in `cache`, so reruns skip compiling."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    env.update(JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(cache))
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    return env


def load_flat(store) -> xr.Dataset:
    return xr.open_zarr(store).load()


def snapshot(folder: Path) -> dict:
    """Every file under `folder`: (modification time in ns, bytes)."""
    return {
        p: (p.stat().st_mtime_ns, p.read_bytes()) for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """The tiny study run in this process, on one device, uninterrupted."""
    store = tmp_path_factory.mktemp("tiny") / "tiny.zarr"
    summary = run_grid_study(load_grid_study(TINY), store, progress=False)
    return store, summary


@pytest.fixture(scope="module")
def tiny_two_devices(tmp_path_factory):
    """The tiny study run by the command line on two forced CPU devices, uninterrupted."""
    folder = tmp_path_factory.mktemp("tiny2")
    store, env = folder / "two.zarr", two_device_env(folder / "jax-cache")
    out = subprocess.run(
        grid_command(TINY, store, "--json"), env=env, capture_output=True, text=True, check=True
    )
    return store, json.loads(out.stdout), env


# --- the study file ----------------------------------------------------------------------


def test_range_forms_expand_like_numpy():
    text = """
    [axes]
    omega = { start = 100.0, stop = 900.0, num = 5 }
    E_coating = { start = 1e9, stop = 210e9, num = 4, log = true }
    k_s = [2e7, 2e6]
    [solver]
    steps_per_rev = 256
    """
    study = GridStudy.from_toml(text)
    assert study.dims == ("omega", "E_coating", "k_s") and study.shape == (5, 4, 2)
    np.testing.assert_array_equal(study.axes["omega"], np.linspace(100.0, 900.0, 5))
    np.testing.assert_array_equal(study.axes["E_coating"], np.geomspace(1e9, 210e9, 4))
    np.testing.assert_array_equal(study.axes["k_s"], [2e7, 2e6])


def test_digest_ignores_comments_and_follows_settings():
    commented = GridStudy.from_toml(TINY_TEXT + "\n# a comment\n")
    changed = GridStudy.from_toml(variant(TINY_TEXT, "n_record = 4", "n_record = 5"))
    assert commented.digest == load_grid_study(TINY).digest != changed.digest


def test_friction_is_a_study_setting():
    slip = GridStudy.from_toml(variant(BASE, "k_s = 2e7", 'k_s = 2e7\nfriction = "slip"'))
    paper = GridStudy.from_toml(BASE)
    assert (slip.params.friction, paper.params.friction) == ("slip", "paper")
    assert slip.settings()["params"]["friction"] == "slip"
    assert slip.digest != paper.digest


@pytest.mark.parametrize("path", sorted((ROOT / "studies" / "grids").glob("*.toml")))
def test_shipped_studies_are_valid(path):
    study = load_grid_study(path)
    assert study.n_points == np.prod([len(v) for v in study.axes.values()]) > 0


BASE = """
[axes]
omega = [100.0, 300.0]
beta = [0.0, 0.5]
[params]
k_s = 2e7
[solver]
n_transient = 5
n_record = 4
samples_per_rev = 1
steps_per_rev = 64
[outputs]
keep = ["poincare", "diagnostics"]
"""

BAD_INPUT = {
    "unknown axis": (("beta = [0.0, 0.5]", "gamma = [0.0, 0.5]"), "unknown grid axis 'gamma'"),
    "empty list": (("beta = [0.0, 0.5]", "beta = []"), "grid axis 'beta' is empty"),
    "empty range": (
        ("beta = [0.0, 0.5]", "beta = { start = 0.0, stop = 0.5, num = 0 }"),
        "axes.beta.num = 0 is not allowed",
    ),
    "non-numeric": (("beta = [0.0, 0.5]", 'beta = [0.0, "half"]'), "values must be numeric"),
    "invalid axis value": (
        ("beta = [0.0, 0.5]", "beta = [0.0, 1.2]"),
        "RotorParams.beta = [1.2] is not allowed",
    ),
    "invalid parameter": (("k_s = 2e7", "k_s = -1.0"), "RotorParams.k_s = -1.0 is not allowed"),
    "RK4 unstable": (("steps_per_rev = 64", "steps_per_rev = 8"), "too few for fixed-step RK4"),
    "unknown table": (("[solver]", "[solvr]"), "unknown key 'solvr'"),
    "typo in solver": (
        ("n_transient = 5", "n_transiet = 5"),
        "unknown key 'solver.n_transiet' (did you mean 'n_transient'?)",
    ),
    "typo in range": (
        ("beta = [0.0, 0.5]", "beta = { start = 0.0, stop = 0.5, nm = 3 }"),
        "unknown key 'axes.beta.nm'",
    ),
    "unknown output": (('"diagnostics"]', '"diagnostic"]'), "unknown output 'diagnostic'"),
    "bad solver value": (("n_record = 4", 'n_record = "4"'), "solver.n_record = '4'"),
    "invalid solver setting": (("[solver]", '[solver]\ncontact = "exat"'), "contact = 'exat'"),
    "invalid TOML": (("[params]", "[params"), "invalid TOML"),
    "unknown friction law": (
        ("k_s = 2e7", 'k_s = 2e7\nfriction = "viscous"'),
        "RotorParams.friction = 'viscous' is not allowed: must be 'paper' or 'slip'",
    ),
    "friction not a string": (("k_s = 2e7", "k_s = 2e7\nfriction = 1"), "params.friction = 1"),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input_exits_2_before_any_compute_and_writes_nothing(tmp_path, capsys, case):
    (old, new), message = BAD_INPUT[case]
    study = tmp_path / "study.toml"
    study.write_text(variant(BASE, old, new))
    store = tmp_path / "out" / "grid.zarr"
    assert main(["grid", str(study), "--store", str(store), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rotorjax: error: ") and message in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study.toml"]


def test_unwritable_store_exits_2_and_writes_nothing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    study = tmp_path / "study.toml"
    study.write_text(BASE)
    assert main(["grid", str(study), "--store", str(blocker / "grid.zarr"), "--quiet"]) == 2
    assert "is not writable" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "study.toml"]
    assert blocker.read_text() == ""


# --- the store ---------------------------------------------------------------------------


def test_store_metadata_holds_study_version_and_settings(tiny_run):
    store, _ = tiny_run
    attrs = xr.open_zarr(store).attrs
    assert attrs["study"] == TINY_TEXT
    assert attrs["rotorjax_version"] == rj.__version__
    solver = json.loads(attrs["solver_settings"])
    written = tomllib.loads(TINY_TEXT)
    for key, value in written["solver"].items():
        assert solver[key] == value
    assert solver["n_lyapunov"] == written["outputs"]["n_lyapunov"]
    assert solver["epsilon"] == rj.DEFAULT_EPSILON  # a default, not in the file


def test_store_is_labelled_like_simulate(tiny_run):
    store, summary = tiny_run
    assert summary["chunks_computed"] == 6 and summary["failures"] == {}
    ds = open_grid(store)
    assert dict(ds.sizes) == {"omega": 4, "beta": 2, "ic": 2, "revolution": 4, "state": 8}
    assert bool(ds.computed.all())
    settings = tomllib.loads(TINY_TEXT)["solver"]
    y0 = np.asarray(rj.initial_states(2))[1]
    # (300 rad/s, beta 0.5, ic 1) is inside a chunk; (700, 0.5, 1) is alone in the last one.
    for omega in (300.0, 700.0):
        params = rj.RotorParams(beta=0.5)
        sol = rj.simulate(params, omega, y0=y0, **settings)
        point = ds.sel(omega=omega, beta=0.5, ic=1)
        np.testing.assert_array_equal(point.y0, y0)
        # The grid traces beta, this solve folds it in: rounding differs at 1e-14.
        np.testing.assert_allclose(point.poincare, sol.poincare, rtol=1e-10, atol=1e-18)
        assert int(point.status) == int(sol.status)
        assert rj.RUB_FORMS[int(point.rub_form)] == rj.rub_form(sol)


def test_settings_mismatch_is_refused_and_the_store_left_untouched(tiny_run, tmp_path, capsys):
    store, _ = tiny_run
    before = snapshot(store)
    study = tmp_path / "changed.toml"
    study.write_text(variant(TINY_TEXT, "n_record = 4", "n_record = 3"))
    time.sleep(0.01)  # a rewrite would show in the modification times
    assert main(["grid", str(study), "--store", str(store), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "different settings" in err and "solver.n_record: 4 in the store, 3" in err
    assert snapshot(store) == before


# --- devices, interruption ---------------------------------------------------------------


def test_two_devices_give_the_results_of_one(tiny_run, tiny_two_devices):
    one, two, summary = tiny_run[0], tiny_two_devices[0], tiny_two_devices[1]
    assert summary["devices"] == 2 and tiny_run[1]["devices"] == 1
    one, two = load_flat(one), load_flat(two)
    assert list(one.data_vars) == list(two.data_vars)
    for name in one.data_vars:
        if name == "lyapunov":
            # XLA fuses the partitioned program's tangent dynamics differently: the exponent
            # (1/s) differs in its last bits, ~1e-13 relative; every other value is exact.
            np.testing.assert_allclose(two[name], one[name], rtol=1e-11, atol=0)
        else:
            np.testing.assert_array_equal(two[name], one[name], err_msg=name)


def test_killed_run_resumes_to_the_uninterrupted_result(tiny_two_devices, tmp_path):
    """SIGTERM, then SIGKILL, each after some chunks; the same command then finishes."""
    reference, reference_summary, env = tiny_two_devices
    store = tmp_path / "resumed.zarr"
    command = grid_command(TINY, store, "--json")

    def done_count():
        try:
            return int(zarr.open_group(store, mode="r")["done"][:].sum())
        except Exception:  # not created yet
            return 0

    def interrupt(sig):
        before = done_count()
        proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)  # fmt: skip
        deadline = time.monotonic() + 120
        while done_count() == before and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        return proc.returncode, err, done_count()

    rc, err, after_term = interrupt(signal.SIGTERM)
    assert rc == 130 and "run the same command to resume" in err
    rc, _, after_kill = interrupt(signal.SIGKILL)
    assert rc == -signal.SIGKILL
    n_chunks = reference_summary["chunks"]
    assert 0 < after_term < after_kill < n_chunks, "the run ended before it was interrupted"

    out = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    summary = json.loads(out.stdout)
    assert summary["chunks_skipped"] == after_kill
    assert summary["chunks_computed"] == n_chunks - after_kill
    assert summary["chunks_missing"] == 0
    assert summary["devices"] == reference_summary["devices"]
    xr.testing.assert_identical(load_flat(store), load_flat(reference))


def test_processes_sharing_a_store_give_the_uninterrupted_result(tiny_two_devices, tmp_path):
    """Two processes started together (as on two hosts): each runs its own chunks."""
    reference, _, env = tiny_two_devices
    store = tmp_path / "shared.zarr"
    commands = [
        grid_command(TINY, store, "--json", "--num-processes", "2", "--process-id", str(i))
        for i in range(2)
    ]
    pipes = dict(stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    procs = [subprocess.Popen(command, env=env, **pipes) for command in commands]
    summaries = [json.loads(p.communicate(timeout=300)[0]) for p in procs]
    assert [s["chunks_computed"] for s in summaries] == [3, 3]  # chunks 0, 2, 4 and 1, 3, 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared.zarr"]  # no leftovers
    xr.testing.assert_identical(load_flat(store), load_flat(reference))


def test_store_flags_each_point_like_its_own_solve(tiny_run):
    # The store's mask, made on the host per chunk with the swept β of each point, against
    # a solve of the same point by `rotorjax.simulate` (its own host check).
    store, _ = tiny_run
    ds = open_grid(store)
    study = load_grid_study(TINY)
    assert ds.violations.dtype == np.int64 and bool(ds.computed.all())
    np.testing.assert_array_equal(ds.valid.values, ds.violations.values == 0)
    point = dict(omega=2, beta=1, ic=1)
    sol = rj.simulate(study.params.replace(beta=float(ds.beta[1])), float(ds.omega[2]),
                      y0=study.initial_states[1], **study.solver)  # fmt: skip
    assert int(ds.violations.isel(point)) == int(sol.violations)
    assert float(ds.max_deflection.isel(point)) == pytest.approx(float(sol.max_deflection))
    assert ds.attrs["limit_yield_strength"] == float(rj.Limits().yield_strength)

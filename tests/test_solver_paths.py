"""Every solver path gives the Poincaré samples it gave before the solver family was made
(`tests/data/solver_paths_before_refactor.json`, recorded by `record_solver_paths.py`).

With the JAX version of the recording the fixed-step samples must agree to the last bit,
in the recording's setting (a kernel launch per fusion and step, XLA's MLIR fusion emitters:
`ROTORJAX_CPU_LOOP_KERNELS=off` and `ROTORJAX_CPU_FAST_COMPILE=off`, in a fresh process);
with another JAX XLA may fuse differently, and they must agree to 1e-12 relative. In today's
default (each loop one kernel) they must differ from the recording by far less than the
step's own error. The event-located paths have since changed how they step (one step loop,
restarted only at contact changes, where the recording restarted a solve 16 times a
revolution), so they must agree to their tolerance: `rtol` of the trajectory's scale.
"""

import json
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import SOLVER_PATHS, assert_agree_to_scale, run_on_host_devices

import rotorjax as rj
from rotorjax._solver._events import MIN_SOLVES_PER_REV, intervals_per_rev

sys.path.insert(0, str(Path(__file__).parent / "data"))
from record_solver_paths import N_RECORD, N_TRANSIENT, OMEGA, Y0, run, summary

PATHS = SOLVER_PATHS

GOLDEN = json.loads(
    (Path(__file__).parent / "data" / "solver_paths_before_refactor.json").read_text()
)
SAME_JAX = GOLDEN["jax"] == jax.__version__


def _floats(hexes):
    return np.array([float.fromhex(h) for h in hexes])


#: The paths whose samples come from the event-located adaptive solve.
EVENT_PATHS = ("exact_events", "smooth_then_exact_events")
#: The fixed-step paths: their last bits depend on what shares a kernel, so they are held to
#: the recording in the recording's setting. (The adaptive smooth path, diffrax's own loop
#: at the recording's rtol, gives the recording's bits in today's default too, and is held
#: to them in this process.)
FIXED_PATHS = ("smooth_rk4", "exact_located", "paper", "smooth_then_exact_located")
#: The recording's setting predates loops as kernels and rotorjax's fast compile: a kernel per
#: fusion, XLA's MLIR fusion emitters (whose kernels round otherwise than its LLVM IR
#: emitters' in the last bits) and LLVM's instruction schedulers.
RECORDED_SETTING = {"ROTORJAX_CPU_LOOP_KERNELS": "off", "ROTORJAX_CPU_FAST_COMPILE": "off"}
#: `record_solver_paths.record` of the fixed-step paths, as one JSON line.
RECORD_SCRIPT = f"""
import json, sys
sys.path[:0] = ["tests", "tests/data"]
from record_solver_paths import record
print(json.dumps(record({FIXED_PATHS!r})["paths"]))
"""


@pytest.fixture(scope="module")
def recorded_setting_runs():
    """The fixed-step paths' summaries in the recording's setting, from a fresh process."""
    return run_on_host_devices(RECORD_SCRIPT, 1, RECORDED_SETTING)


@pytest.fixture(scope="module", params=list(PATHS))
def path_run(request, recorded_setting_runs):
    """(path, its recording, its summary: in the recording's setting where it is fixed-step)."""
    name = request.param
    record = recorded_setting_runs[name] if name in FIXED_PATHS else summary(run(name))
    return name, GOLDEN["paths"][name], record


def _agree(actual, desired):
    if SAME_JAX:
        np.testing.assert_array_equal(actual, desired)
    else:
        np.testing.assert_allclose(actual, desired, rtol=1e-12, atol=1e-18)


def test_poincare_samples_are_unchanged(path_run):
    name, golden, record = path_run
    for samples in ("poincare", "transient_poincare"):
        actual, desired = _floats(record[samples]), _floats(golden[samples])
        if name in EVENT_PATHS:
            assert_agree_to_scale(actual, desired, rtol=1e-10)
        else:
            _agree(actual, desired)


def test_contact_diagnostics_are_unchanged(path_run):
    path, golden, record = path_run
    assert record["status"] == golden["status"] == 0
    assert record["n_contact_changes"] == golden["n_contact_changes"] > 0
    value = {name: float.fromhex(record[name]) for name in
             ("contact_fraction", "max_penetration", "first_contact_time")}  # fmt: skip
    if path in EVENT_PATHS:
        # The first change time to 1e-10 of a tight solve (rtol 1e-13): the recording, on
        # Tsit5 steps at rtol 1e-10, is itself 1.2e-10 off it, today's 1.9e-11 (exact_events).
        tight = run(path, rtol=1e-13, atol=1e-16).first_contact_time
        np.testing.assert_allclose(value["first_contact_time"], float(tight), rtol=1e-10)
        # The window's share in contact to 1e-9 of the recording's.
        share = float.fromhex(golden["contact_fraction"])
        np.testing.assert_allclose(value["contact_fraction"], share, rtol=0, atol=1e-9)
        return
    for name in value:
        _agree(np.asarray(value[name]), float.fromhex(golden[name]))


@pytest.mark.parametrize("samples_per_rev", [1, 3, 4, 16, 17, 32, 256])
def test_event_intervals_are_the_least_multiple_of_the_samples_from_sixteen(samples_per_rev):
    n = intervals_per_rev(samples_per_rev)
    assert n % samples_per_rev == 0 and n >= MIN_SOLVES_PER_REV
    assert n - samples_per_rev < MIN_SOLVES_PER_REV  # the least such multiple


@pytest.mark.parametrize("path", EVENT_PATHS)
def test_event_path_restarts_only_at_contact_changes(path):
    # From t = 0 straight into the recorded window: the integration starts once and
    # restarts at each contact change, never at a sample.
    settings = PATHS[path]
    sol = rj.simulate(rj.RotorParams(), OMEGA, y0=np.asarray(Y0), n_transient=0,
                      n_record=N_RECORD, **settings)  # fmt: skip
    assert int(sol.n_contact_changes) >= 3
    assert int(sol.n_solves) == int(sol.n_contact_changes) + 1


def test_event_path_extremes_are_those_of_a_dense_located_solve():
    # The largest penetration and deflection of each step's cubic through its ends (about
    # 350 steps a revolution here) are the trajectory's: a located fixed-step solve at 4096
    # steps a revolution agrees (3e-7 and 2e-8 apart). The steps' ends alone were 3e-4 off.
    settings = dict(n_transient=N_TRANSIENT, n_record=N_RECORD, y0=np.asarray(Y0))
    events = rj.simulate(rj.RotorParams(), OMEGA, **settings, **PATHS["exact_events"])
    dense = rj.simulate(rj.RotorParams(), OMEGA, **settings, contact="exact", adaptive=False,
                        samples_per_rev=4096)  # fmt: skip
    assert float(events.max_penetration) > 0
    for name in ("max_penetration", "max_deflection"):
        np.testing.assert_allclose(float(getattr(events, name)), float(getattr(dense, name)),
                                   rtol=1e-5)  # fmt: skip


@pytest.mark.parametrize("path", ["smooth_rk4", "exact_located"])
def test_one_loop_over_transient_and_window_gives_the_two_loops_bits(path):
    # At one sample a revolution a fixed-step scheme runs the transient and the window in
    # one loop (`AbstractFixedStep.run`); the two loops, one after the other, are the truth.
    from rotorjax._solver import SolverConfig, scheme_for
    from rotorjax._solver._base import AbstractScheme
    from rotorjax._vector_field import Coefficients

    settings = {**PATHS[path], "samples_per_rev": 1}
    cfg = SolverConfig(n_transient=20, n_record=4, **settings).resolved()
    scheme, coeffs = scheme_for(cfg), Coefficients.from_params(rj.RotorParams())
    omegas, y0 = jax.numpy.array([140.0, 300.0, 500.0]), jax.numpy.asarray(Y0)

    def runs(run):
        return jax.jit(jax.vmap(lambda w: run(scheme, coeffs, w, y0, cfg)))(omegas)

    one, two = runs(type(scheme).run), runs(AbstractScheme.run)
    assert type(scheme).run is not AbstractScheme.run
    assert int(np.sum(np.asarray(one[1].stats.changes))) > 0  # the window rubs
    for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(two), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_event_path_in_one_loop_agrees_with_its_two_parts():
    # `EventExact.run` steps through the transient and the window in one loop; its
    # `transient` then `record` restart the step-size control at the window: the same
    # trajectory to the solve's tolerance, and the same contact changes.
    from rotorjax._solver import SolverConfig, scheme_for
    from rotorjax._solver._base import AbstractScheme
    from rotorjax._vector_field import Coefficients

    cfg = SolverConfig(n_transient=N_TRANSIENT, n_record=N_RECORD,
                       **PATHS["exact_events"]).resolved()  # fmt: skip
    scheme, coeffs = scheme_for(cfg), Coefficients.from_params(rj.RotorParams())
    y0 = jax.numpy.asarray(Y0)
    one = type(scheme).run(scheme, coeffs, jax.numpy.asarray(OMEGA), y0, cfg)
    two = AbstractScheme.run(scheme, coeffs, jax.numpy.asarray(OMEGA), y0, cfg)
    assert type(scheme).run is not AbstractScheme.run
    assert int(one[1].stats.changes) == int(two[1].stats.changes) > 0
    assert_agree_to_scale(one[0].strobes, np.asarray(two[0].strobes), rtol=1e-10)
    assert_agree_to_scale(one[1].ys, np.asarray(two[1].ys), rtol=1e-10)


@pytest.fixture(scope="module", params=FIXED_PATHS)
def default_setting_run(request):
    """(path, its summary in today's default, each loop one kernel, in this process, and
    its samples at twice the steps)."""
    path = request.param
    halved = run(path, steps_per_rev=2 * PATHS[path]["steps_per_rev"])
    return path, summary(run(path)), np.asarray(halved.poincare).ravel()


def test_loops_as_one_kernel_change_the_samples_far_less_than_the_step_does(
    default_setting_run, recorded_setting_runs
):
    # Today's default rounds otherwise than the recording's kernel per fusion: the last
    # bits change (1e-15 m seen). The difference must stay six orders below the scheme's
    # own error, estimated by halving its step (it is about ten).
    path, record, halved = default_setting_run
    default = _floats(record["poincare"])
    truncation = np.max(np.abs(halved - default))
    difference = np.abs(_floats(recorded_setting_runs[path]["poincare"]) - default)
    assert np.max(difference) < 1e-6 * truncation


def test_loops_as_one_kernel_keep_the_recorded_contact_changes(default_setting_run):
    path, record, _ = default_setting_run
    golden = GOLDEN["paths"][path]
    assert record["status"] == golden["status"] == 0
    assert record["n_contact_changes"] == golden["n_contact_changes"] > 0

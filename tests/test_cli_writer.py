"""The command line's writer process (`rotorjax._cli._writer`)."""

import json
import os
import subprocess
import sys

import jax
import pytest

from rotorjax._cli import main
from rotorjax._cli._writer import WRITER_PROCESS_VARIABLE, can_fork, side_by_side, writer_process

# Run in a fresh process, where JAX's backend has not started: the writer is forked there.
_SCRIPT = """
import json, os, sys, time
from rotorjax._cli._writer import can_fork, side_by_side, writer_process

prepared = []

def prepare():
    prepared.append(os.getpid())

def write(job):
    if job == "fail":
        raise ValueError("the disk is full")
    return {"pid": os.getpid(), "prepared_here": prepared == [os.getpid()], "job": job}

report = {"parent": os.getpid(), "could_fork": can_fork(),
          "off": can_fork({"ROTORJAX_WRITER_PROCESS": "off"})}
with writer_process(prepare, write) as submit:
    report["written"] = submit([1, 2.5, "three"])
try:
    with writer_process(prepare, write) as submit:
        submit("fail")
except ValueError as error:
    report["error"] = str(error)

def note_pid_then_wait():
    with open(sys.argv[1], "w") as stream:
        stream.write(str(os.getpid()))
    time.sleep(600)  # the fixture times out unless the child is ended

report["side_by_side"] = side_by_side(os.getpid, lambda: ("there", os.getpid()))

def draw_fails():
    raise OSError("no room for the figure")

try:
    side_by_side(lambda: None, draw_fails)
except OSError as error:
    report["side_error"] = str(error)

with writer_process(note_pid_then_wait, write):
    while not (os.path.exists(sys.argv[1]) and os.path.getsize(sys.argv[1])):
        time.sleep(0.01)  # until the child is busy preparing
with open(sys.argv[1]) as stream:
    pid = int(stream.read())
try:
    os.kill(pid, 0)
    report["left_running"] = True
except ProcessLookupError:
    report["left_running"] = False
print(json.dumps(report))
"""


@pytest.fixture(scope="module")
def fresh_process(tmp_path_factory):
    pid_file = tmp_path_factory.mktemp("writer") / "pid"
    run = subprocess.run([sys.executable, "-c", _SCRIPT, str(pid_file)], capture_output=True,
                         text=True, check=True, timeout=300)  # fmt: skip
    return json.loads(run.stdout)


def test_the_job_is_written_by_a_child_that_prepared_first(fresh_process):
    written = fresh_process["written"]
    assert fresh_process["could_fork"]
    assert written["pid"] != fresh_process["parent"] and written["prepared_here"]
    assert written["job"] == [1, 2.5, "three"]  # the job went over, pickled


def test_the_childs_error_is_raised_in_the_parent(fresh_process):
    assert fresh_process["error"] == "the disk is full"


def test_a_block_left_without_a_job_ends_its_child_at_once(fresh_process):
    assert fresh_process["left_running"] is False


def test_side_by_side_runs_its_second_task_in_a_process_of_its_own(fresh_process):
    here, (tag, there) = fresh_process["side_by_side"]
    assert here == fresh_process["parent"] and tag == "there" and there != here


def test_the_second_tasks_error_is_raised_in_the_first_tasks_process(fresh_process):
    assert fresh_process["side_error"] == "no room for the figure"


def test_once_jax_has_started_both_tasks_run_in_this_process():
    jax.devices()  # the backend is running
    assert side_by_side(os.getpid, os.getpid) == (os.getpid(), os.getpid())


def test_the_variable_turns_the_writer_process_off(fresh_process):
    assert fresh_process["off"] is False


def test_once_jax_has_started_the_job_is_written_in_this_process():
    jax.devices()  # the backend is running
    assert not can_fork()
    with writer_process(lambda: None, lambda job: (os.getpid(), job)) as submit:
        assert submit("job") == (os.getpid(), "job")


def test_an_unknown_setting_of_the_variable_is_refused():
    with pytest.raises(ValueError, match=f"{WRITER_PROCESS_VARIABLE} = 'sometimes'"):
        can_fork({WRITER_PROCESS_VARIABLE: "sometimes"})


def test_the_writer_process_writes_the_files_this_process_writes(capsys, tmp_path):
    import xarray as xr

    argv = ["bifurcation", "--omega-min", "100", "--omega-max", "150", "--n", "4", "--json",
            "--n-transient", "20", "--n-record", "4", "--samples-per-rev", "64",
            "--no-lyapunov", "--batch-size", "3"]  # fmt: skip
    forked = subprocess.run([sys.executable, "-m", "rotorjax", "--no-cache", *argv, "--out",
                             str(tmp_path / "forked")], capture_output=True, text=True,
                            check=True)  # fmt: skip
    assert main([*argv, "--out", str(tmp_path / "here")]) == 0  # the backend has started
    here = json.loads(capsys.readouterr().out)
    there = json.loads(forked.stdout)
    assert {k: v for k, v in there.items() if k not in ("dataset", "figure")} == {
        k: v for k, v in here.items() if k not in ("dataset", "figure")
    }
    forked_ds = xr.open_dataset(there["dataset"], engine="h5netcdf")
    here_ds = xr.open_dataset(here["dataset"], engine="h5netcdf")
    forked_ds.attrs.pop("command"), here_ds.attrs.pop("command")  # the argv differ
    assert forked_ds.identical(here_ds)  # values (NaN as NaN), names, attributes
    assert (tmp_path / "forked" / "bifurcation_beta0.png").stat().st_size > 0


def test_the_unlabelled_bifurcation_takes_the_same_arguments_and_defaults():
    import inspect

    from rotorjax._bifurcation import bifurcation, bifurcation_arrays

    def parameters(fn):  # jaxtyping's annotations compare by identity: as text
        return [(p.name, p.kind, p.default, str(p.annotation))
                for p in inspect.signature(fn).parameters.values()]  # fmt: skip

    assert parameters(bifurcation) == parameters(bifurcation_arrays)


def test_the_writer_process_draws_the_figures_this_process_draws(capsys, tmp_path):
    argv = ["simulate", "--omega", "100", "--json", "--n-transient", "20", "--n-record", "2",
            "--samples-per-rev", "64", "--n-lyapunov", "20"]  # fmt: skip
    forked = subprocess.run([sys.executable, "-m", "rotorjax", "--no-cache", *argv, "--plot",
                             str(tmp_path / "forked")], capture_output=True, text=True,
                            check=True)  # fmt: skip
    assert main([*argv, "--plot", str(tmp_path / "here")]) == 0  # the backend has started
    assert json.loads(forked.stdout) == json.loads(capsys.readouterr().out)
    names = ["omega100_orbit.png", "omega100_spectrum.png", "omega100_waveform.png"]
    assert sorted(p.name for p in (tmp_path / "forked").iterdir()) == names
    for name in names:  # the same pixels, to the byte
        assert (tmp_path / "forked" / name).read_bytes() == (tmp_path / "here" / name).read_bytes()

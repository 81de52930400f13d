"""`rotorjax basins`: one JSON object with an `attractors` list, the dataset and figures."""

import json

import xarray as xr

from rotorjax._cli import main

ARGS = ["basins", "--omega", "500", "--grid", "3", "--radius", "0.03", "--n-transient", "200",
        "--n-record", "16", "--samples-per-rev", "128", "--no-lyapunov"]  # fmt: skip
KEYS = {"label", "fraction", "fraction_stderr", "motion", "period", "rub_form", "whirl",
        "whirl_frequency_ratio", "mean_radius_m"}  # fmt: skip


def test_cli_prints_the_attractors_and_writes_the_dataset_and_figures(tmp_path, capsys):
    assert main([*ARGS, "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_starts"] == 9
    assert all(KEYS <= set(entry) for entry in out["attractors"])
    assert sum(entry["fraction"] for entry in out["attractors"]) == 1.0
    ds = xr.open_dataset(out["dataset"], engine="h5netcdf")
    # The printed fractions are the dataset's, attractor by attractor.
    assert [e["fraction"] for e in out["attractors"]] == ds.fraction.values.tolist()
    assert [e["label"] for e in out["attractors"]] == ds.attractor.values.tolist()
    assert len(out["figures"]) == 2  # the fractions and the grid image
    assert all((tmp_path / f).stat().st_size > 0 for f in map(str, out["figures"]))


def test_cli_refuses_missing_starts_with_status_2(capsys):
    assert main(["basins", "--omega", "500", "--radius", "0.03"]) == 2
    assert "--grid N and/or --random M" in capsys.readouterr().err
    assert main(["basins", "--omega", "500", "--grid", "3", "--radius", "0"]) == 2
    assert "--radius = 0.0 is not allowed" in capsys.readouterr().err


def test_the_writer_process_writes_the_files_this_process_writes(capsys, tmp_path):
    import subprocess
    import sys

    forked = subprocess.run([sys.executable, "-m", "rotorjax", "--no-cache", *ARGS, "--json",
                             "--out", str(tmp_path / "forked")], capture_output=True, text=True,
                            check=True)  # fmt: skip
    assert main([*ARGS, "--json", "--out", str(tmp_path / "here")]) == 0  # JAX has started
    there, here = json.loads(forked.stdout), json.loads(capsys.readouterr().out)
    paths = ("dataset", "figures")
    assert {k: v for k, v in there.items() if k not in paths} == {
        k: v for k, v in here.items() if k not in paths
    }
    forked_ds = xr.open_dataset(there["dataset"], engine="h5netcdf")
    here_ds = xr.open_dataset(here["dataset"], engine="h5netcdf")
    forked_ds.attrs.pop("command"), here_ds.attrs.pop("command")  # the argv differ
    assert forked_ds.identical(here_ds)
    for mine, theirs in zip(here["figures"], there["figures"], strict=True):
        with open(mine, "rb") as a, open(theirs, "rb") as b:
            assert a.read() == b.read()  # the same pixels, to the byte

import json

import pytest

from rotorjax._cli import main

FAST = ["--n-transient", "20", "--n-record", "2", "--samples-per-rev", "64"]


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_info_prints_derived_quantities(capsys):
    out = run_json(capsys, ["info", "--beta", "0.5", "--json"])
    assert out["k_eq_N_per_m"] == pytest.approx(9.842650e5, rel=1e-6)


def test_simulate_json_has_the_documented_keys(capsys):
    out = run_json(capsys, ["simulate", "--omega", "150", "--json", *FAST])
    assert set(out) == {
        "omega", "beta", "contact_fraction", "max_penetration_m", "max_normal_force_N",
        "max_deflection_m", "valid", "violations", "n_contact_changes", "poincare_y1",
        "status", "rub_form", "period", "motion", "lyapunov", "lyapunov_scheme",
    }  # fmt: skip
    assert out["status"] == "success" and len(out["poincare_y1"]) == 2


def test_first_rub_json(capsys):
    argv = ["first-rub", "--omega-min", "137", "--omega-max", "141", "--json"]
    out = run_json(capsys, [*argv, "--n-transient", "300", "--n-record", "4"])
    assert out["first_rub_omega"] == 139.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--omega", "-5"], "omega"),
        (["simulate", "--omega", "100", "--k-s", "-1"], "RotorParams.k_s = -1.0"),
        (["simulate", "--omega", "100", "--beta", "1.2"], "RotorParams.beta"),
        (["simulate", "--omega", "100", "--contact", "paper", "--adaptive", "yes"], "adaptive"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_simulate_json_gains_classification(capsys, tmp_path):
    argv = ["simulate", "--omega", "100", "--json", "--n-lyapunov", "20", *FAST]
    out = run_json(capsys, [*argv, "--plot", str(tmp_path)])
    assert out["rub_form"] == "no_rub" and out["lyapunov"] < 0
    assert out["motion"] in ("period-1", "quasi-periodic")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "omega100_orbit.png", "omega100_spectrum.png", "omega100_waveform.png",
    ]  # fmt: skip


def test_bifurcation_writes_dataset_and_figure(capsys, tmp_path):
    import xarray as xr

    argv = ["bifurcation", "--omega-min", "100", "--omega-max", "150", "--n", "4", "--json"]
    argv += ["--n-transient", "20", "--n-record", "4", "--samples-per-rev", "64", "--no-lyapunov"]
    out = run_json(capsys, [*argv, "--batch-size", "3", "--out", str(tmp_path)])
    ds = xr.open_dataset(out["dataset"], engine="h5netcdf")
    assert ds.strobe.shape == (4, 1, 4) and out["failed"] == 0
    assert (tmp_path / "bifurcation_beta0.png").stat().st_size > 0


def test_bifurcation_refuses_an_unwritable_folder(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["bifurcation", "--out", str(blocker / "sub")]) == 2
    assert "not writable" in capsys.readouterr().err


def test_sensitivity_refuses_unknown_parameters(capsys):
    assert main(["sensitivity", "--omega", "500", "--wrt", "E_coating,ks"]) == 2
    assert "wrt = 'ks' is not allowed" in capsys.readouterr().err


def test_calibrate_recovers_a_synthetic_csv_curve(capsys, tmp_path):
    import numpy as np

    import rotorjax as rj
    from rotorjax import equations as eq

    truth = rj.RotorParams(beta=0.5, k_eq_factor=1.2, alpha_factor=0.6)
    delta_r = np.linspace(0.0, 0.016, 9)
    force = np.asarray(eq.restoring_force(delta_r, truth.k_eq, truth.alpha))
    path = tmp_path / "curve.csv"
    rows = "\n".join(f"{d:.17g},{f:.17g}" for d, f in zip(delta_r, force, strict=True))
    path.write_text("displacement_m,force_N\n" + rows + "\n")
    out = run_json(capsys, ["calibrate", "--curve", str(path), "--beta", "0.5", "--json"])
    assert out["k_eq_factor"] == pytest.approx(1.2, rel=1e-6)
    assert out["alpha_factor"] == pytest.approx(0.6, rel=1e-6)
    assert out["max_error_after"] < 1e-8 < out["max_error_before"]


def test_calibrate_against_the_fe_reference(capsys):
    argv = ["calibrate", "--reference", "fe", "--beta", "0.5", "--n-points", "9", "--json"]
    out = run_json(capsys, argv)
    # Eq. (18) is about 50% too stiff at 16 mm (REPRODUCTION.md, row 16); calibration fixes it.
    assert out["max_error_before"] > 0.4 and out["max_error_after"] < 0.03
    assert out["alpha_factor"] < 0.7 and out["converged"]


def test_calibrate_reports_a_malformed_csv(capsys, tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("displacement_m,force_N\n0.001,10\n0.002,abc\n0.003,30\n")
    assert main(["calibrate", "--curve", str(path)]) == 2
    assert "line 3" in capsys.readouterr().err


def test_simulate_and_bifurcation_classify_a_point_the_same_way(capsys, tmp_path):
    import xarray as xr

    # 600 rad/s without rub: still settling onto period 1 after 300 revolutions, so only
    # the settling test (which the old simulate command skipped) makes it period-1.
    settings = ["--n-transient", "300", "--n-record", "64", "--samples-per-rev", "128",
                "--n-lyapunov", "20"]  # fmt: skip
    point = run_json(capsys, ["simulate", "--omega", "600", "--json", *settings])
    argv = ["bifurcation", "--omega-min", "600", "--omega-max", "600", "--n", "1", "--json"]
    summary = run_json(capsys, [*argv, *settings, "--out", str(tmp_path)])
    ds = xr.open_dataset(summary["dataset"], engine="h5netcdf").isel(omega=0, ic=0)
    assert point["motion"] == "period-1" == rj_class(ds, "motion")
    assert point["rub_form"] == rj_class(ds, "rub_form") == "no_rub"
    assert point["period"] == int(ds.period) == 0
    assert point["lyapunov"] == pytest.approx(float(ds.lyapunov), rel=1e-12)  # batch rounding
    assert point["lyapunov_scheme"] == ds.attrs["lyapunov_scheme"] == "FixedRK4"


def rj_class(ds, name):
    return ds[name].attrs["flag_meanings"].split()[int(ds[name])]


def test_simulate_refuses_too_few_steps_for_the_exponent(capsys):
    # The event-located solve adapts its steps; the exponent after it takes 16 fixed ones.
    argv = ["simulate", "--omega", "150", "--contact", "exact", "--samples-per-rev", "16"]
    assert main([*argv, "--n-transient", "2", "--n-record", "2", "--json"]) == 2
    assert "steps_per_rev = 16 is too few" in capsys.readouterr().err


def test_an_uncreatable_cache_folder_warns_and_runs(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.warns(RuntimeWarning, match="no compilation cache"):
        assert main(["--cache-dir", str(blocker / "cache"), "info", "--json"]) == 0
    assert "k_eq_N_per_m" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "command"),
    [(["simulate", "--omega", "1"], "simulate"), (["--cache-dir", "info", "grid", "x"], "grid"),
     (["--no-cache", "continuation", "--start", "1"], "continuation"), (["--help"], None)],
)  # fmt: skip
def test_the_command_of_a_call_is_its_first_word_that_is_not_an_option(argv, command):
    from rotorjax._cli._main import _command_in

    assert _command_in(argv) == command


def test_a_call_builds_the_continuation_options_only_when_it_continues():
    # Its defaults come from `continuation`, whose module imports xarray (0.5 s a call).
    import subprocess
    import sys

    code = ("import sys\nfrom rotorjax._cli import main\nmain(['info', '--json'])\n"
            "print('xarray' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip().splitlines()[-1] == "False"
    from rotorjax._cli import build_parser

    def continuation_help(command):
        subcommands = build_parser(command)._subparsers._group_actions[0].choices
        return subcommands["continuation"].format_help()

    assert "--ds-max" in continuation_help("continuation")
    assert "--ds-max" not in continuation_help("info")


def test_the_command_sets_the_imports_aside_from_the_garbage_collector():
    import subprocess
    import sys

    code = ("import gc\nfrom rotorjax._cli import _main\n"
            "_main.main = lambda: print(gc.get_threshold()[0], gc.get_freeze_count() > 0) or 0\n"
            "_main.run()\n")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()  # fmt: skip
    from rotorjax._cli._main import GC_ALLOCATIONS

    assert out == [str(GC_ALLOCATIONS), "True"]


def test_simulate_refuses_an_unwritable_plot_folder_before_solving(capsys, tmp_path,
                                                                  monkeypatch):  # fmt: skip
    import rotorjax._simulate

    def solve(*args, **kwargs):
        raise AssertionError("solved before the folder was checked")

    monkeypatch.setattr(rotorjax._simulate, "simulate", solve)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["simulate", "--omega", "100", "--plot", str(blocker / "sub")]) == 2
    assert f"--plot {str(blocker / 'sub')!r} is not writable" in capsys.readouterr().err

"""The paper studies (`python -m studies`): every study runs in quick mode and writes its files;
the command line; the paper's quantitative claims."""

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import (
    STUDY_FILES,
    assert_run_wrote_only_its_files,
    assert_study_wrote_its_files,
    run_studies_quick,
)

import rotorjax as rj

ROOT = Path(__file__).parent.parent
sys.path.insert(0, str(ROOT))  # studies/ is a package beside rotorjax, not installed
common = importlib.import_module("studies._common")

FILES = STUDY_FILES


def test_the_registry_names_every_study():
    assert set(FILES) == set(common.FIGURES + common.EXTRAS)
    assert common.figure_names() == list(common.FIGURES)  # no names: the paper's figures


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """The paper's figures in quick mode (the studies beyond the paper run in
    `test_extra_studies.py`, so that the two halves run on two workers)."""
    out = tmp_path_factory.mktemp("studies")
    return out, run_studies_quick(common.FIGURES, out)


@pytest.mark.parametrize("name", list(common.FIGURES))
def test_study_runs_quick_and_writes_its_files(quick_run, name):
    assert_study_wrote_its_files(*quick_run, name, common.summary_key)


def test_the_summary_holds_every_study(quick_run):
    out, summary = quick_run
    assert_run_wrote_only_its_files(out, summary, common.FIGURES)
    # The keys are those of the former `rotorjax reproduce`: "fig6", "fig8" … "fig15".
    keys = ["fig6", *(f"fig{n}" for n in range(8, 16))]
    assert sorted(summary) == sorted(keys)


@pytest.mark.parametrize(
    ("names", "expected"),
    [
        (["9", "fig9", "fig09", "FIG10"], ["fig09", "fig10"]),
        (["6", "sensitivity_maps"], ["fig06", "sensitivity_maps"]),
    ],
)
def test_figure_names(names, expected):
    assert common.figure_names(names) == expected


def test_unknown_figure_exits_2_before_any_compute(tmp_path, monkeypatch, capsys):
    def must_not_run(name):
        raise AssertionError(f"{name} ran")

    monkeypatch.setattr(common, "figure_function", must_not_run)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        common.main(["fig09", "fig07", "--quick", "--out", str(out)])
    assert exit_info.value.code == 2
    message = capsys.readouterr().err
    assert "fig07" in message and "fig06" in message and "sensitivity_maps" in message
    with pytest.raises(ValueError, match="fig16"):
        common.run(["fig16"], out=out)
    assert not out.exists()


def test_studies_run_from_the_command_line(tmp_path):
    cmd = [sys.executable, "-m", "studies", "fig08", "--quick", "--out", str(tmp_path)]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["fig8"]["k_eq_decreasing"]
    assert (tmp_path / "fig08.png").stat().st_size > 0
    assert json.loads((tmp_path / "summary_quick.json").read_text()) == json.loads(out.stdout)


def test_fig8_trends(quick_run):
    fig8 = quick_run[1]["fig8"]
    assert fig8["k_eq_decreasing"] and fig8["alpha_increasing"]
    assert fig8["k_eq_ratio"] == pytest.approx(0.5, rel=1e-3)  # N π²/(2l) = P0 π²/(2 l) β


def test_fig6_eq18_against_the_fe_shaft(quick_run):
    loaded = quick_run[1]["fig6"]["beta=0.5"]
    p = rj.RotorParams(beta=0.5)
    # Eq. (16)'s α = (EA + N) 3π⁴/(16 l³) is 1.5 (1 + N/EA) times the one-sine-mode
    # Galerkin α with the ends held (uniform axial force), EA π⁴/(8 l³).
    ratio = loaded["alpha_eq16"] / loaded["alpha_sine_galerkin"]
    assert ratio == pytest.approx(1.5 * (1 + float(p.N / (p.E * p.A))), rel=1e-12)
    # The FE's own small-deflection cubic term is near the Galerkin one, not Eq. (16)'s.
    assert loaded["alpha_sine_over_fe_small"] == pytest.approx(1.0, abs=0.1)
    assert loaded["max_error_eq18"] > 0.3 > 0.03 > abs(loaded["max_error_calibrated"])
    assert loaded["alpha_factor"] < 1 and loaded["calibration"]["converged"]


def test_fig6_fe_shaft_against_the_beam_column(quick_run):
    fig6 = quick_run[1]["fig6"]
    # Cubic elements carry a midspan point load exactly: the FE's small-δr stiffness is the
    # beam-column's, to the fit at N = 0 and to the 16-element mesh under N.
    assert fig6["beta=0"]["k_fe_small"] == pytest.approx(fig6["beta=0"]["k_beam_column"], rel=1e-6)
    for case in fig6["beta=0"], fig6["beta=0.5"]:
        assert case["k_fe_small"] == pytest.approx(case["k_beam_column"], rel=1e-2)
        # The exact linear shape lowers the Galerkin cubic term towards the FE's.
        assert case["alpha_fe_small"] < case["alpha_linear_shape"] < case["alpha_sine_galerkin"]
        assert case["alpha_linear_shape"] == pytest.approx(case["alpha_fe_small"], rel=0.02)


FIRST_RUB = dict(n_transient=300, n_record=8)


@pytest.fixture(scope="module")
def loaded_first_rub():
    """First rub at β = 0.5 for k_s = 2 and 200 MN/m (Fig. 15), each speed from rest."""
    omegas = np.arange(95.0, 107.0)
    out = {}
    for k_s in (2e6, 200e6):
        speed, ds = rj.first_rub_speed(rj.RotorParams(beta=0.5, k_s=k_s), omegas, **FIRST_RUB)
        out[k_s] = (speed, float(ds.max_penetration.sel(omega=speed)))
    return out


def test_first_rub_unchanged_between_support_stiffnesses(loaded_first_rub):
    speeds = {k: v[0] for k, v in loaded_first_rub.items()}
    assert speeds[2e6] == speeds[200e6] == 101.0


def test_penetration_deeper_with_stiffer_support(loaded_first_rub):
    assert loaded_first_rub[200e6][1] > loaded_first_rub[2e6][1] > 0


@pytest.mark.parametrize(
    ("beta", "omega", "paper", "ours"),
    [
        # The paper reports full annular rub at the first rub without axial load; from rest we
        # find partial rub (contact about half of each revolution). REPRODUCTION.md says why.
        (0.0, 139.0, "full_annular_rub", "partial_rub"),
        (0.5, 101.0, "partial_rub", "partial_rub"),
    ],
)
def test_rub_form_at_first_rub(beta, omega, paper, ours):
    sol = rj.simulate(rj.RotorParams(beta=beta), omega, **FIRST_RUB)
    assert rj.rub_form(sol) == ours

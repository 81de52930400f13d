"""The studies beyond the paper (`python -m studies <extra>`), in quick mode: each writes its
files; the design study's derivatives; the friction laws where the slip never nears
reversal. (Beside `test_studies.py`, so that the two quick runs share the two workers.)"""

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_run_wrote_only_its_files, assert_study_wrote_its_files, run_studies_quick

ROOT = Path(__file__).parent.parent
sys.path.insert(0, str(ROOT))  # studies/ is a package beside rotorjax, not installed
common = importlib.import_module("studies._common")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("extras")
    return out, run_studies_quick(common.EXTRAS, out)


@pytest.mark.parametrize("name", list(common.EXTRAS))
def test_study_runs_quick_and_writes_its_files(quick_run, name):
    assert_study_wrote_its_files(*quick_run, name, common.summary_key)


def test_the_summary_holds_every_extra_study(quick_run):
    out, summary = quick_run
    assert_run_wrote_only_its_files(out, summary, common.EXTRAS)
    assert sorted(summary) == sorted(common.summary_key(name) for name in common.EXTRAS)


def test_ks_design_slope_is_the_central_difference_of_the_relocated_ends(quick_run):
    # dW/d ln k_s by the implicit function theorem on the Neimark–Sacker point's defining
    # system, against central differences of the point solved again at k_s (1 ± 1e-3).
    check = quick_run[1]["ks_design"]["slope_check"]
    assert check["ift"] == pytest.approx(check["central_fd"], rel=1e-5)
    assert check["ift"] < 0  # a stiffer support moves the restabilising NS up: W shrinks


def test_ks_design_ns_curve_meets_the_branch_continued_at_another_k_s(quick_run):
    # The two-parameter Neimark–Sacker curve against an independent one-parameter branch
    # at k_s = 10 MN/m, whose NS point is located on its own test function. The curve is
    # read at 10 MN/m by a quadratic through its three nearest points (error ~ h³).
    result = json.loads((quick_run[0] / "ks_design.json").read_text())
    curve, scan = result["ns_curve"], {row["k_s"]: row for row in result["scan"]}
    assert curve["reached_stop"]
    k_s, omega = np.asarray(curve["k_s"]), np.asarray(curve["omega"])
    nearest = np.argsort(np.abs(k_s - 10e6))[:3]
    on_curve = np.polyval(np.polyfit(k_s[nearest] / 1e6, omega[nearest], 2), 10.0)
    ends = zip(scan[10e6]["ends"], scan[10e6]["end_types"], strict=True)
    on_branch = [omega for omega, kind in ends if kind == "neimark_sacker"]
    assert on_curve == pytest.approx(on_branch[0], rel=1e-6)


@pytest.mark.parametrize("beta", ["0", "0.5"])
def test_friction_laws_agree_where_the_slip_never_nears_reversal(quick_run, beta):
    # Table 1's disc (R1 = 0.3 m): the slip stays near R1 ω, so the slip law is the
    # paper's up to (w/v_s)²/2 ≈ 1e-8 of the friction force.
    fig9 = quick_run[1]["friction"][f"fig09/beta={beta}"]
    assert min(fig9["min_slip_ratio"].values()) > 0.5
    assert fig9["same_motion_share"] == fig9["same_rub_form_share"] == 1.0
    assert fig9["max_strobe_difference_m"] < 1e-6

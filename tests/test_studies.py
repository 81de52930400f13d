"""The paper studies: every study runs in quick mode; the paper's quantitative claims."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import rotorjax as rj
from rotorjax._reproduce import STUDIES, reproduce

ROOT = Path(__file__).parent.parent


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("studies")
    return out, reproduce(out=out, quick=True)


@pytest.mark.parametrize("figure", list(STUDIES))
def test_study_runs_quick_and_writes_its_files(quick_run, figure):
    out, summary = quick_run
    pngs = sorted(out.glob(f"fig{int(figure):02d}*.png"))
    data = sorted(out.glob(f"fig{int(figure):02d}*.nc")) + sorted(
        out.glob(f"fig{int(figure):02d}*.json")
    )
    assert pngs and all(p.stat().st_size > 0 for p in pngs)
    assert data
    assert f"fig{figure}" in summary


def test_study_script_runs_from_the_command_line(tmp_path):
    cmd = [sys.executable, str(ROOT / "studies" / "fig08.py"), "--quick", "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout)["fig8"]["k_eq_decreasing"]
    assert (tmp_path / "fig08.png").exists()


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

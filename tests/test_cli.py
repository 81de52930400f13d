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
        "n_contact_changes", "poincare_y1", "status",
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
    ],
)
def test_bad_input_exits_2_with_a_clear_message(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err

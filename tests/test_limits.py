"""The validity envelope (issue 17): limits, the shaft stress, per-point flags, the command
line's `valid` and `violations`, and a contact fraction inside [0, 1] on every path."""

import json
import math

import numpy as np
import pytest
import xarray as xr
from helpers import NO_RUB, SOLVER_PATHS, CompileLog

import rotorjax as rj
from rotorjax._cli import main
from rotorjax._limits import LIMIT_BITS, shaft_stress, violation_names, violations

#: The command line's cheap settings (tests/test_cli.py's): its compiled programs are shared.
FAST = ["--n-transient", "20", "--n-record", "2", "--samples-per-rev", "64"]
CHEAP = dict(n_transient=20, n_record=2, samples_per_rev=64)
#: Limits none of the tests' solves come near, to lower one at a time.
LOOSE = dict(max_deflection=1.0, yield_strength=1e12, max_penetration=1.0)
#: The disc near the clearance, moving: it rubs within the first revolutions.
NEAR_CLEARANCE = np.array([2.3e-3, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0])


@pytest.fixture(scope="module")
def no_rub():
    """(params, solution) below the first rub: β = 0 at 100 rad/s, from rest."""
    params = NO_RUB.params
    return params, rj.simulate(params, NO_RUB.omega, **CHEAP)


@pytest.fixture(scope="module")
def rubbing():
    """(params, solution) of a rub: the disc started near the clearance at 140 rad/s."""
    params = rj.RotorParams()
    sol = rj.simulate(params, 140.0, y0=NEAR_CLEARANCE, **CHEAP)
    assert float(sol.max_penetration) > 0 and int(sol.status) == 0
    return params, sol


def test_a_point_below_the_first_rub_is_inside_every_limit(no_rub):
    _, sol = no_rub
    assert float(sol.max_penetration) < 0  # no contact: about 0.9 mm of a 2.5 mm clearance
    assert int(sol.violations) == 0 and bool(sol.valid) and sol.violation_names == []


def test_max_deflection_is_the_largest_radius_over_the_step_ends(no_rub):
    _, sol = no_rub  # one step per sample: the step ends are the samples after the first
    ends = np.concatenate([np.asarray(sol.ys)[1:], np.asarray(sol.y_final)[None]])
    assert float(sol.max_deflection) == pytest.approx(np.max(np.hypot(ends[:, 0], ends[:, 1])),
                                                      rel=1e-15)  # fmt: skip


@pytest.mark.parametrize("limit", ["max_deflection", "yield_strength", "max_penetration"])
def test_each_limit_passed_on_its_own_flags_exactly_that_limit_in_a_solve(rubbing, limit):
    params, sol = rubbing
    own = {
        "max_deflection": float(sol.max_deflection),
        "yield_strength": float(shaft_stress(sol.max_deflection, params)),
        "max_penetration": float(sol.max_penetration),
    }
    limits = rj.Limits(**{**LOOSE, limit: own[limit] / 2})
    flagged = sol.check_limits(params.replace(limits=limits))
    name = {"max_deflection": "shaft_deflection", "yield_strength": "shaft_stress",
            "max_penetration": "penetration"}[limit]  # fmt: skip
    assert flagged.violation_names == [name] and not bool(flagged.valid)
    assert sol.check_limits(params.replace(limits=rj.Limits(**LOOSE))).violation_names == []


@pytest.mark.parametrize(
    ("inputs", "name"),
    [
        # (max deflection m, max penetration m, contact fraction), Table 1, β = 0
        ((17e-3, 1e-4, 0.5), None),  # 17 mm: past 16 mm, and 2.9 GPa: two limits
        ((6e-3, -1e-3, 0.0), "shaft_stress"),  # 6 mm: 846 MPa > 750 MPa, inside 16 mm
        ((2.6e-3, 2e-3, 1.0), "penetration"),  # 2 mm > 1 mm
        ((1e-3, -1e-3, 1.0 + 1e-12), "contact_fraction"),
        ((1e-3, -1e-3, -1e-12), "contact_fraction"),
    ],
)
def test_each_limit_flags_its_own_bit_on_hand_made_inputs(params, inputs, name):
    mask = violations(*inputs, params)
    expected = ["shaft_deflection", "shaft_stress"] if name is None else [name]
    assert violation_names(mask) == expected
    assert int(mask) == sum(LIMIT_BITS[n] for n in expected)


def test_deflection_alone_is_flagged_with_a_lower_deflection_limit(params):
    lowered = params.replace(limits=rj.Limits(max_deflection=0.5e-3))
    assert violation_names(violations(1e-3, -1e-3, 0.0, lowered)) == ["shaft_deflection"]


def test_nan_inputs_of_a_failed_point_flag_nothing(params):
    assert int(violations(np.nan, np.nan, np.nan, params)) == 0


def test_nothing_is_clipped(rubbing):
    params, sol = rubbing
    flagged = sol.check_limits(params.replace(limits=rj.Limits(max_penetration=1e-9)))
    assert float(flagged.max_penetration) == float(sol.max_penetration) > 1e-9


def test_the_stress_closed_form_against_a_hand_computation():
    E, r, l = 210e9, 12.2e-3, 0.4488  # Table 1's shaft
    P0_over_A = 9.870 * E * (math.pi * r**4 / 4) / l**2 / (math.pi * r**2)  # Eq. (27) / A
    assert P0_over_A == pytest.approx(382.9e6, rel=1e-4)
    for beta, u, membrane in ((0.5, 16e-3, 467.1e6), (0.5, 1e-3, -188.9e6), (0.0, 16e-3, 658.6e6)):
        hand = math.pi**2 * E * u**2 / (4 * l**2) - beta * P0_over_A
        assert hand == pytest.approx(membrane, rel=2e-4)  # 430–620 MPa of FE: +6 to 9%
        bending = E * r * math.pi**2 * u / l**2  # 125.5 MPa per mm
        expected = abs(hand) + bending  # the compressed fibre where the membrane is < 0
        stress = shaft_stress(u, rj.RotorParams(beta=beta))
        assert float(stress) == pytest.approx(expected, rel=1e-12)


def test_the_stress_follows_a_swept_field():
    params = rj.RotorParams()
    swept = shaft_stress(1e-3, params, at={"beta": np.array([0.0, 0.5])})
    single = [float(shaft_stress(1e-3, rj.RotorParams(beta=b))) for b in (0.0, 0.5)]
    np.testing.assert_allclose(swept, single, rtol=1e-15)


@pytest.mark.parametrize("field", ["max_deflection", "yield_strength", "max_penetration"])
def test_a_negative_limit_is_refused_by_name(field):
    with pytest.raises(ValueError, match=rf"Limits\.{field} = -1\.0 is not allowed: must be"):
        rj.Limits(**{field: -1.0})


def test_a_limit_that_is_not_a_number_is_refused_by_name():
    with pytest.raises(ValueError, match=r"Limits\.max_penetration = 'abc' is not allowed"):
        rj.Limits(max_penetration="abc")


def test_a_new_limit_never_recompiles(no_rub, caplog):
    params, _ = no_rub
    strict = params.replace(limits=rj.Limits(max_deflection=1e-4, yield_strength=1e6))
    with CompileLog(caplog) as log:
        sol = rj.simulate(strict, NO_RUB.omega, **CHEAP)
    assert log.names == []
    assert sol.violation_names == ["shaft_deflection", "shaft_stress"]


def test_every_contact_mode_has_a_path_above():
    modes = {settings["contact"] for settings in SOLVER_PATHS.values()}
    assert modes == set(rj.CONTACT_MODES)


def test_simulate_at_1e9_rad_per_s_is_flagged_in_the_json(capsys):
    assert main(["simulate", "--omega", "1e9", "--json", *FAST]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["max_deflection_m"] > 0.1 and out["max_penetration_m"] > 0.1  # metres of orbit
    assert out["valid"] is False
    assert out["violations"] == ["shaft_deflection", "shaft_stress", "penetration"]
    assert 0.0 <= out["contact_fraction"] <= 1.0


def test_simulate_text_output_names_the_violations(capsys):
    assert main(["simulate", "--omega", "1e9", *FAST]) == 0
    line = next(t for t in capsys.readouterr().out.splitlines() if "violations" in t)
    assert "shaft_deflection, shaft_stress, penetration" in line


def test_simulate_json_of_a_valid_point(capsys):
    assert main(["simulate", "--omega", "100", "--json", *FAST]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] is True and out["violations"] == []


def test_grid_flags_each_point_as_simulate_does(no_rub):
    params, sol = no_rub
    strict = params.replace(limits=rj.Limits(yield_strength=50e6))  # 116 MPa at 100 rad/s
    ds = rj.grid(strict, {"omega": [NO_RUB.omega]}, keep=(), **CHEAP)
    assert int(ds.violations[0]) == int(sol.check_limits(strict).violations) == 2
    assert not bool(ds.valid[0])
    assert ds.violations.attrs["flag_meanings"].split() == list(rj.LIMIT_NAMES)
    assert float(ds.max_deflection[0]) == pytest.approx(float(sol.max_deflection), rel=1e-12)


def test_a_traced_solve_is_unchecked_until_checked(no_rub):
    import jax

    params, _ = no_rub
    batch = jax.vmap(lambda w: rj.simulate(params, w, **CHEAP))(np.array([NO_RUB.omega]))
    assert int(batch.violations[0]) == rj.UNCHECKED and not bool(batch.valid[0])
    assert int(batch.check_limits(params).violations[0]) == 0


def _diagram(valid):
    """A hand-made two-speed `bifurcation` dataset, `valid` per speed."""
    n = len(valid)
    return xr.Dataset(
        {"strobe": (("omega", "ic", "revolution"), np.ones((n, 1, 2)) * 1e-3, {"state": "y1"}),
         "valid": (("omega", "ic"), np.array(valid)[:, None])},
        coords={"omega": ("omega", np.arange(n) * 10.0 + 100, {"units": "rad/s"})},
    )  # fmt: skip


def test_plot_bifurcation_greys_out_invalid_points():
    import matplotlib

    matplotlib.use("Agg")
    from rotorjax._plots import ENVELOPE_GREY

    _, ax = rj.plot_bifurcation(_diagram([True, False]))
    grey = [line for line in ax.lines if line.get_label() == "outside validity envelope"]
    assert len(grey) == 1 and grey[0].get_color() == ENVELOPE_GREY
    np.testing.assert_array_equal(grey[0].get_xdata(), [110.0, 110.0])
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [100.0, 100.0])  # black, valid


def test_plot_bifurcation_of_valid_points_has_no_grey_entry():
    import matplotlib

    matplotlib.use("Agg")
    _, ax = rj.plot_bifurcation(_diagram([True, True]), color_by=None)
    assert all(line.get_label() != "outside validity envelope" for line in ax.lines)


def test_plot_branch_greys_out_invalid_points():
    import matplotlib

    matplotlib.use("Agg")
    n = 4
    branch = xr.Dataset(
        {"max_radius": ("point", np.linspace(1e-3, 4e-3, n)),
         "stable": ("point", np.ones(n, dtype=bool)),
         "valid": ("point", np.array([True, True, False, False])),
         "special_type": ("special_point", np.array([], dtype=str)),
         "special_value": ("special_point", np.zeros(0)),
         "special_after": ("special_point", np.zeros(0, dtype=int))},
        coords={"omega": ("point", 100.0 + np.arange(n), {"units": "rad/s"})},
        attrs={"param": "omega"},
    )  # fmt: skip
    _, ax = rj.plot_branch(branch)
    drawn = [line for line in ax.lines if line.get_xdata().size > 1]
    assert [line.get_color() for line in drawn] == ["C0", "0.55"]
    np.testing.assert_array_equal(drawn[1].get_xdata(), [102.0, 103.0])
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    assert "outside validity envelope" in labels

"""Reading force–displacement curves, and fitting Eq. (18) to them."""

import dataclasses

import numpy as np
import optax
import optimistix as optx
import pytest

import rotorjax as rj
from rotorjax._calibrate import calibrate, read_curve, relative_error
from rotorjax._fe import ForceDisplacementCurve
from rotorjax._shaft import restoring_force

DISPLACEMENT = np.linspace(0.0, 0.016, 17)  # m
TRUE_FACTORS = dict(k_eq_factor=1.3, alpha_factor=0.7)


def _write(path, header, rows):
    lines = [header] + [",".join(f"{v!r}" if isinstance(v, float) else v for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _eq18_rows(params):
    force = np.asarray(restoring_force(DISPLACEMENT, params.k_eq, params.alpha))
    return [(float(d), float(f)) for d, f in zip(DISPLACEMENT, force, strict=True)]


@pytest.fixture(scope="module")
def shaft():
    return rj.RotorParams(beta=0.5)


@pytest.fixture(scope="module")
def synthetic_csv(tmp_path_factory, shaft):
    """An Eq. (18) curve of a shaft whose k_eq and α are 1.3 and 0.7 times Eq. (16)'s."""
    path = tmp_path_factory.mktemp("curves") / "synthetic.csv"
    return _write(path, "displacement_m,force_N", _eq18_rows(shaft.replace(**TRUE_FACTORS)))


@pytest.fixture(scope="module")
def synthetic(synthetic_csv):
    return read_curve(synthetic_csv)


def test_csv_round_trip_is_exact(synthetic, shaft):
    truth = shaft.replace(**TRUE_FACTORS)
    np.testing.assert_array_equal(synthetic.displacement, DISPLACEMENT)
    np.testing.assert_array_equal(
        synthetic.force, restoring_force(DISPLACEMENT, truth.k_eq, truth.alpha)
    )


def test_calibration_recovers_known_factors(synthetic, shaft):
    fitted, report = calibrate(synthetic, shaft)
    assert float(fitted.k_eq_factor) == pytest.approx(1.3, rel=1e-6)
    assert float(fitted.alpha_factor) == pytest.approx(0.7, rel=1e-6)
    assert bool(report.converged)
    assert float(report.max_error_after) < 1e-6
    # Before: Eq. (16) itself, worst at the largest deflection (α is 1/0.7 too big).
    before = np.abs(relative_error(shaft, synthetic))
    assert float(report.max_error_before) == pytest.approx(before.max(), rel=1e-12)
    assert float(report.displacement_at_max_before) == DISPLACEMENT[before.argmax()]
    np.testing.assert_allclose(report.fitted, [fitted.k_eq, fitted.alpha], rtol=1e-12)
    np.testing.assert_allclose(report.initial, [shaft.k_eq, shaft.alpha], rtol=1e-12)
    summary = report.summary()
    assert summary["fit"] == ["k_eq", "alpha"] and summary["converged"] is True


def test_calibration_with_optax(synthetic, shaft):
    # Adam at a fixed rate: its second-moment estimate remembers the early, large gradients,
    # so the steps shrink as the gradient does and it converges linearly on this smooth
    # two-parameter problem (≈ 1e-10 after 2000 steps), but without LM's quadratic finish;
    # 1e-5 leaves room for that.
    fitted, report = calibrate(synthetic, shaft, optimizer=optax.adam(0.05), steps=2000)
    assert float(fitted.k_eq_factor) == pytest.approx(1.3, rel=1e-5)
    assert float(fitted.alpha_factor) == pytest.approx(0.7, rel=1e-5)
    assert float(report.max_error_after) < 1e-5 < 0.1 < float(report.max_error_before)
    assert int(report.iterations) == 2000


def test_calibration_of_a_field_holds_the_axial_load(shaft):
    # A curve from a shaft with E = 190 GPa under the same N (newtons): fit E alone.
    soft = rj.RotorParams.from_axial_load(float(shaft.N), E=190e9)
    curve = ForceDisplacementCurve(
        DISPLACEMENT, restoring_force(DISPLACEMENT, soft.k_eq, soft.alpha)
    )
    fitted, report = calibrate(curve, shaft, fit="E", optimizer=optx.GaussNewton(1e-10, 1e-10))
    assert float(fitted.E) == pytest.approx(190e9, rel=1e-6)
    assert float(fitted.N) == pytest.approx(float(shaft.N), rel=1e-12)
    assert float(fitted.k_eq_factor) == float(fitted.alpha_factor) == 1.0
    assert report.fit == ("E",) and float(report.fitted[0]) == pytest.approx(190e9, rel=1e-6)


@pytest.mark.parametrize(
    ("fit", "message"),
    [
        (("k_eq", "stiffness"), "'stiffness' cannot be fitted: choose from k_eq, alpha"),
        (("beta",), "'beta' cannot be fitted"),
        ((), "is empty"),
        (("alpha", "alpha"), "names a quantity twice"),
    ],
)
def test_bad_fit_names_are_refused_before_compute(synthetic, shaft, fit, message):
    with pytest.raises(ValueError, match=message):
        calibrate(synthetic, shaft, fit=fit, optimizer="not checked yet")


def test_bad_optimizer_and_curve_are_refused(synthetic, shaft):
    with pytest.raises(TypeError, match="optimizer is a str"):
        calibrate(synthetic, shaft, optimizer="adam")
    negative = dataclasses.replace(synthetic, force=-synthetic.force)
    with pytest.raises(ValueError, match=r"curve point 1: force = .* must be > 0"):
        calibrate(negative, shaft)


def test_headers_comments_and_extra_columns_are_accepted(tmp_path):
    path = tmp_path / "curve.csv"
    path.write_text(
        "# from a bench test\n\nstep, Displacement (m), Force (N)\n"
        "1, 0.0, 0.0\n2, 0.001, 1000.0\n# a comment inside\n3, 0.002, 2100.5\n"
    )
    curve = read_curve(path)
    np.testing.assert_array_equal(curve.displacement, [0.0, 0.001, 0.002])
    np.testing.assert_array_equal(curve.force, [0.0, 1000.0, 2100.5])


GOOD = ["0.0,0.0", "0.001,1000.0", "0.002,2100.0", "0.003,3300.0"]


def _with(line, text, header="displacement_m,force_N"):
    rows = list(GOOD)
    rows[line - 2] = text  # line 1 is the header
    return "\n".join([header, *rows]) + "\n"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (_with(2, "0.0,0.0", header="x,y"), "line 1: the header .* has no displacement column"),
        (_with(2, "0.0,0.0", header="displacement_mm,force_N"), "line 1: .* no displacement"),
        (_with(2, "0.0,0.0", header="displacement_m,stress"), "line 1: .* no force column"),
        (_with(3, "0.001,abc"), "line 3: force = 'abc' is not a number"),
        (_with(4, "two,2100.0"), "line 4: displacement = 'two' is not a number"),
        (_with(4, "0.002,nan"), "line 4: force = 'nan' is not allowed: must be finite"),
        (_with(3, "NaN,1000.0"), "line 3: displacement = 'NaN' is not allowed: must be finite"),
        (_with(2, "-0.001,0.0"), "line 2: displacement = -0.001 m is not allowed: must be >= 0"),
        (_with(4, "0.001,2100.0"), r"line 4: displacement = 0.001 m .* previous .* \(line 3\)"),
        (_with(5, "0.0015,3300.0"), "line 5: displacement = 0.0015 m is not allowed"),
        (_with(3, "0.001"), "line 3: 1 cell"),
        ("displacement_m,force_N\n0.0,0.0\n0.001,1000.0\n", r"2 data point\(s\) \(lines 2–3\)"),
        ("displacement_m,force_N\n", "0 data point.*line 1"),
        ("# nothing\n\n", "no header line"),
    ],
)
def test_malformed_csv_names_the_line(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=message) as info:
        read_curve(path)
    assert str(path) in str(info.value)

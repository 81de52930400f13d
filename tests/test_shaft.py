"""The beam-column and Galerkin shaft formulas against direct evaluations of their integrals."""

import jax
import numpy as np
import pytest
from scipy.integrate import quad

from rotorjax._shaft import (
    beam_column_stiffness,
    buckling_load,
    cross_section_area,
    cubic_stiffness,
    galerkin_cubic_stiffness,
    second_moment_of_area,
    sine_mode_cubic_stiffness,
)

E, r, l = 210e9, 12.2e-3, 0.4488  # Table 1's shaft
EI, EA = E * float(second_moment_of_area(r)), E * float(cross_section_area(r))
EULER = np.pi**2 * EI / l**2  # N


def beam_column_slope(s, N, P=1.0):
    """w'(s) (rad) of the pinned beam-column under a midspan load P, s from a support.

    EI w'' = −(P/2) s − N w, w(0) = 0, w'(l/2) = 0, so w = (P/2N)(sin ks/(k cos(kl/2)) − s).
    """
    k = np.sqrt(N / EI)
    return P / (2 * N) * (np.cos(k * s) / np.cos(k * l / 2) - 1)


def quad_truth(N):
    """(δ/P, ∫w'² dx/P²) by quadrature of the slope over the half span (symmetry)."""
    kw = dict(epsabs=0.0, epsrel=1e-13, limit=200)
    delta = quad(lambda s: beam_column_slope(s, N), 0.0, l / 2, **kw)[0]
    slope_sq = 2 * quad(lambda s: beam_column_slope(s, N) ** 2, 0.0, l / 2, **kw)[0]
    return delta, slope_sq


def fourier_truth(N, n_modes=200_001):
    """(δ/P, ∫w'² dx/P²) from the sine series of EI w'''' + N w'' = P δ(x − l/2): independent
    of the closed-form shape, and valid for tension (N < 0)."""
    n = np.arange(1, n_modes + 1, 2, dtype=float)
    kn = n * np.pi / l
    b = (2 / l) * np.sin(n * np.pi / 2) / (kn**2 * (EI * kn**2 - N))
    return float(np.sum(b * np.sin(n * np.pi / 2))), float(l / 2 * np.sum(kn**2 * b**2))


def membrane_alpha(delta, slope_sq):
    """α (N/m³) of U = ½ (EA/l) (½∫w'²)² with ∫w'² = (slope_sq/δ²) δr²."""
    return EA * (slope_sq / delta**2) ** 2 / (2 * l)


def test_unloaded_closed_forms():
    assert float(galerkin_cubic_stiffness(E, r, l, 0.0)) == pytest.approx(
        11.52 * EA / l**3, rel=1e-15
    )
    assert float(beam_column_stiffness(E, r, l, 0.0)) == pytest.approx(48 * EI / l**3, rel=1e-15)


@pytest.mark.parametrize("beta", [0.05, 0.5, 0.95])
def test_galerkin_cubic_stiffness_against_quadrature(beta):
    N = beta * float(buckling_load(E, r, l))
    delta, slope_sq = quad_truth(N)
    assert float(beam_column_stiffness(E, r, l, N)) == pytest.approx(1 / delta, rel=1e-10)
    alpha = float(galerkin_cubic_stiffness(E, r, l, N))
    assert alpha == pytest.approx(membrane_alpha(delta, slope_sq), rel=1e-10)


@pytest.mark.parametrize("N_over_euler", [-1.0, -0.2, 1e-9, 0.3, 0.9])
def test_beam_column_formulas_against_the_sine_series(N_over_euler):
    N = N_over_euler * EULER
    delta, slope_sq = fourier_truth(N)
    assert float(beam_column_stiffness(E, r, l, N)) == pytest.approx(1 / delta, rel=1e-10)
    alpha = float(galerkin_cubic_stiffness(E, r, l, N))
    assert alpha == pytest.approx(membrane_alpha(delta, slope_sq), rel=1e-10)


def test_sine_mode_cubic_stiffness():
    # w = δr sin(πx/l): ∫w'² = δr² π²/(2l) by quadrature, and Eq. (16) at N = 0 is 1.5 × this.
    slope_sq = quad(lambda x: (np.pi / l * np.cos(np.pi * x / l)) ** 2, 0.0, l)[0]
    alpha = float(sine_mode_cubic_stiffness(E, r, l))
    assert alpha == pytest.approx(membrane_alpha(1.0, slope_sq), rel=1e-12)
    assert float(cubic_stiffness(E, r, l, 0.0)) / alpha == pytest.approx(1.5, rel=1e-14)


def test_smooth_through_zero_load():
    # The series in N l²/(4EI) have no √N: finite derivatives at N = 0 under jit and grad.
    dalpha = jax.jit(jax.grad(lambda N: galerkin_cubic_stiffness(E, r, l, N)))(0.0)
    h = 1e-4 * EULER
    central = (galerkin_cubic_stiffness(E, r, l, h) - galerkin_cubic_stiffness(E, r, l, -h)) / (
        2 * h
    )
    # dα/dN at 0 = 11.52 EA/l³ · (2/105) · l²/(4EI), from the series' first terms.
    expected = 11.52 * EA / l**3 * (2 / 105) * l**2 / (4 * EI)
    assert float(dalpha) == pytest.approx(expected, rel=1e-12)
    assert float(central) == pytest.approx(expected, rel=1e-5)

"""The finite-element shaft against closed-form and independently computed beam solutions.

Truths used here, none of them from rotorjax:

- N = 0, small load: δ = P l³/(48 EI), exact for Hermite elements with the load at a node.
- N > 0, small load (beam-column). On 0 ≤ x ≤ l/2 with compression N = EI k², the pinned
  beam under a central load P obeys EI w'' + N w = −P x/2, so
  w = P/(2N) (sin kx/(k cos(kl/2)) − x) and δ = w(l/2) = P/(2N) (tan u/k − l/2), u = kl/2.
  With N = EI k² = 4 EI u²/l²: δ = P l³/(48 EI) · 3 (tan u − u)/u³. The factor tends to 1
  as u → 0 (3(tan u − u)/u³ = 1 + 2u²/5 + …) and to ∞ at u = π/2, N = π² EI/l² (buckling).
  The chord-wise FE is not exact here: its string stiffness N/L0 per element misses the
  Hermite shape's 6N/(5L0), an O(h²) error.
- Moderate deflection, von Kármán theory (`_von_karman`): with the ends immovable the axial
  force is uniform, T = −N + (EA/l) ½∫w'² dx (tension positive). With T = EI k² > 0 the
  half-beam solves EI w'' − T w = −P x/2: w = P/(2T) (x − sinh kx/(k cosh u)), so
  δ = P/(2T) (l/2 − tanh u/k) and ∫₀^{l/2} (w')² dx = (P/2T)² (l/2 − 2 tanh u/k +
  (l/4 + sinh 2u/(4k))/cosh² u); with T < 0 the tan/sin/cos forms. For a given δ,
  P = δ/g(T) and T solves T = −N + (EA/l) δ² h(T)/g(T)², one scalar root.
- Moderate deflection, exact kinematics (`_elastica`): the extensible elastica with the
  constitutive laws of the co-rotational FE (axial force EA ε − N, moment EI dθ/ds),
  solved as a boundary-value problem with scipy.
"""

import numpy as np
import pytest

import rotorjax as rj
from rotorjax import _fe
from rotorjax._fe import fe_force_displacement, fe_linear_stiffness

DELTA = 0.016  # m, the end of the paper's Fig. 6 range
GRID = np.linspace(0.0, DELTA, 9)  # every FE call uses 9 points: one compile per mesh
SMALL = np.linspace(0.0, 1e-7, 9)  # m: α δ²/k_eq < 1e-10 here, the response is linear
CUBIC = np.linspace(0.0, 1e-3, 9)  # m: the cubic term is 0.6% of F at 1 mm


def _section(p):
    return float(p.E * p.I), float(p.E * p.A), float(p.l), float(p.N)


def beam_column_stiffness(p):
    """P/δ (N/m) of the pinned beam-column under compression N (module docstring)."""
    EI, _, l, N = _section(p)
    if N == 0:
        return 48 * EI / l**3
    u = l / 2 * np.sqrt(N / EI)
    return 48 * EI / l**3 / (3 * (np.tan(u) - u) / u**3)


def _g_h(p, T):
    """δ/P (m/N) and ∫₀^l w'² dx / P² (m/N²) of the pinned beam under axial force T ≠ 0."""
    EI, _, l, _ = _section(p)
    a = l / 2
    k = np.sqrt(abs(T) / EI)
    u = k * a
    if T > 0:
        g = (a - np.tanh(u) / k) / (2 * T)
        half = a - 2 * np.tanh(u) / k + (a / 2 + np.sinh(2 * u) / (4 * k)) / np.cosh(u) ** 2
    else:
        g = (np.tan(u) / k - a) / (2 * -T)
        half = a - 2 * np.tan(u) / k + (a / 2 + np.sin(2 * u) / (4 * k)) / np.cos(u) ** 2
    return g, 2 * half / (2 * T) ** 2


def _von_karman(p, delta):
    """Central force P (N) and axial force T (N) at midspan deflection `delta` (m)."""
    EI, EA, l, N = _section(p)

    def mismatch(T):
        g, h = _g_h(p, T)
        return -N + EA / (2 * l) * delta**2 * h / g**2 - T

    # Bisection between near-buckling compression and a tension far above the answer.
    lo, hi = -0.999 * np.pi**2 * EI / l**2, EA * 1e-2
    assert mismatch(lo) > 0 > mismatch(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if mismatch(mid) > 0 else (lo, mid)
    T = 0.5 * (lo + hi)
    return delta / _g_h(p, T)[0], T


def _von_karman_cubic(p):
    """lim (F − kδ)/δ³ (N/m³) as δ → 0 in von Kármán theory.

    To order δ⁴ the energy is that of the linear shape (its first correction is O(δ³) and,
    the linear shape being stationary, changes the energy at O(δ⁶)). With the ends held
    the membrane energy is ½ (EA/l) ΔL², ΔL = ½∫w'² = ½ δ² h/g² at T = −N, so
    F = … + (EA/2l)(h/g²)² δ³. At N = 0 the shape is δ(3ξ − 4ξ³), h/g² = 4.8/l, 11.52 EA/l³.
    """
    _, EA, l, N = _section(p)
    if N == 0:
        return 11.52 * EA / l**3
    g, h = _g_h(p, -N)
    return EA / (2 * l) * (h / g**2) ** 2


def _cubic(delta, force, k):
    """Richardson's α0 from (F/δ − k)/δ² = α0 + α1 δ² + … at δ/2 and δ (last entries)."""
    g = (force / delta - k) / delta**2
    return (4 * g[0] - g[1]) / 3


def _elastica(p, delta):
    """Central force (N) of the extensible elastica, half span s ∈ [0, l/2] (arc length).

    States x, z (m), tangent angle θ, moment m (N·m); unknown constants H (axial pull of
    the support) and F. x' = (1+ε) cos θ, z' = (1+ε) sin θ, θ' = m/EI,
    m' = −(1+ε)(F/2 cos θ − H sin θ), EA ε − N = H cos θ + F/2 sin θ.
    x(0) = z(0) = m(0) = 0 (pin), θ(l/2) = 0 (symmetry), x(l/2) = l/2 (held), z(l/2) = δ.
    """
    from scipy.integrate import solve_bvp

    EI, EA, l, N = _section(p)
    a = l / 2

    def rhs(s, y, q):
        _, _, th, m = y
        H, F = q
        stretch = 1 + (H * np.cos(th) + F / 2 * np.sin(th) + N) / EA
        return np.vstack(
            [stretch * np.cos(th), stretch * np.sin(th), m / EI,
             -stretch * (F / 2 * np.cos(th) - H * np.sin(th))]
        )  # fmt: skip

    def bc(y0, y1, q):
        return np.array([y0[0], y0[1], y0[3], y1[2], y1[0] - a, y1[1] - delta])

    s = np.linspace(0, a, 201)
    F0 = 48 * EI / l**3 * delta  # start from the linear beam
    guess = np.vstack(
        [s, F0 / (48 * EI) * (3 * l**2 * s - 4 * s**3), F0 / (48 * EI) * (3 * l**2 - 12 * s**2),
         -F0 * s / 2]
    )  # fmt: skip
    sol = solve_bvp(rhs, bc, s, guess, p=[0.0, F0], tol=1e-10, bc_tol=1e-12, max_nodes=100_000)
    assert sol.success, sol.message
    return sol.p[1]


@pytest.fixture(scope="module")
def shafts():
    return {0.0: rj.RotorParams(), 0.5: rj.RotorParams(beta=0.5)}


@pytest.fixture(scope="module")
def curves(shafts):
    """FE midspan forces on each grid for (β, n_elements, kinematics): 4 compiles."""
    out = {}
    for beta in (0.0, 0.5):
        for n in (16, 32):
            for kin in ("corotational", "von_karman"):
                for name, grid in (("grid", GRID), ("small", SMALL), ("cubic", CUBIC)):
                    F = fe_force_displacement(shafts[beta], grid, n_elements=n, kinematics=kin)
                    out[beta, n, kin, name] = np.asarray(F)
    return out


@pytest.mark.parametrize("n", [16, 32])
@pytest.mark.parametrize("kinematics", ["corotational", "von_karman"])
def test_small_load_stiffness_is_exact_without_axial_load(curves, shafts, n, kinematics):
    EI, _, l, _ = _section(shafts[0.0])
    F = curves[0.0, n, kinematics, "small"]
    np.testing.assert_allclose(F[1:] / SMALL[1:], 48 * EI / l**3, rtol=1e-8)


def test_linear_stiffness_helper(curves, shafts):
    EI, _, l, _ = _section(shafts[0.0])
    # Rounding only: the Schur complement's condition grows as n⁴ (5e-12 measured at 32).
    assert float(fe_linear_stiffness(shafts[0.0])) == pytest.approx(48 * EI / l**3, rel=1e-10)
    small = curves[0.5, 32, "corotational", "small"]
    np.testing.assert_allclose(small[1:] / SMALL[1:], fe_linear_stiffness(shafts[0.5]), rtol=1e-8)


def test_beam_column_formula_limits(shafts):
    EI, _, l, _ = _section(shafts[0.0])
    # Small u: 3 (tan u − u)/u³ = 1 + 2u²/5 + 17u⁴/105 + O(u⁶).
    light = shafts[0.0].replace(beta=1e-4)
    u2 = l**2 / 4 * float(light.N) / EI
    series = 1 + 2 * u2 / 5 + 17 * u2**2 / 105
    assert beam_column_stiffness(light) == pytest.approx(48 * EI / l**3 / series, rel=1e-10)
    # The stiffness vanishes at N = π² EI/l² (the paper's P0 = 9.870 EI/l² rounds π²).
    near = rj.RotorParams.from_axial_load(0.999999 * np.pi**2 * EI / l**2)
    assert beam_column_stiffness(near) / (48 * EI / l**3) < 1e-5


@pytest.mark.parametrize("kinematics", ["corotational", "von_karman"])
def test_small_load_stiffness_tends_to_beam_column(curves, shafts, kinematics):
    truth = beam_column_stiffness(shafts[0.5])
    e16, e32 = (curves[0.5, n, kinematics, "small"][-1] / SMALL[-1] / truth - 1 for n in (16, 32))
    assert e16 / e32 == pytest.approx(4.0, rel=0.05)  # O(h²): measured 3.99
    assert 0 < e32 < 1e-3  # too stiff: the chords' string term N/L0 is too weak


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_von_karman_fe_converges_to_the_semi_analytic_solution(curves, shafts, beta):
    # Same theory on both sides, so only the mesh separates them: O(h²), about 1e-3 at 32.
    truth, T = _von_karman(shafts[beta], DELTA)
    assert T > 0  # at 16 mm stretching has overcome the compressive prestress
    e16, e32 = (curves[beta, n, "von_karman", "grid"][-1] / truth - 1 for n in (16, 32))
    assert e16 / e32 == pytest.approx(4.0, rel=0.05)
    assert abs(e32) < 1.5e-3


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_corotational_fe_converges_to_the_elastica(curves, shafts, beta):
    truth = _elastica(shafts[beta], DELTA)
    e16, e32 = (curves[beta, n, "corotational", "grid"][-1] / truth - 1 for n in (16, 32))
    assert e16 / e32 == pytest.approx(4.0, rel=0.05)
    assert abs(e32) < 1.5e-3


def _fe_cubic(curves, beta, n, kinematics):
    k = curves[beta, n, kinematics, "small"][-1] / SMALL[-1]
    return _cubic(CUBIC[[4, 8]], curves[beta, n, kinematics, "cubic"][[4, 8]], k)


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_small_deflection_cubic_coefficient_of_von_karman_fe(curves, shafts, beta):
    # Perturbation theory of the same model: only the mesh separates them, O(h²).
    truth = _von_karman_cubic(shafts[beta])
    e16, e32 = (_fe_cubic(curves, beta, n, "von_karman") / truth - 1 for n in (16, 32))
    assert e16 / e32 == pytest.approx(4.0, rel=0.05)  # measured 3.98
    assert abs(e32) < 2e-3


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_small_deflection_cubic_coefficient_of_corotational_fe(curves, shafts, beta):
    """Against the elastica's, by the same Richardson step on the same three deflections.

    Exact kinematics lower α0 by a term of relative order (r/l)² that von Kármán theory
    drops (−5.7 (r/l)² = −0.42% at β = 0, −4.7 (r/l)² at β = 0.5, where the prestress
    acting on the exact chord length stiffens a little; it quarters when r is halved), so
    the elastica, not `_von_karman_cubic`, is the truth for the co-rotational mesh.
    """
    p = shafts[beta]
    k = _elastica(p, 1e-6) / 1e-6
    truth = _cubic(CUBIC[[4, 8]], np.array([_elastica(p, d) for d in CUBIC[[4, 8]]]), k)
    slender = float(p.r / p.l) ** 2
    assert -10 * slender < truth / _von_karman_cubic(p) - 1 < -2 * slender
    e16, e32 = (_fe_cubic(curves, beta, n, "corotational") / truth - 1 for n in (16, 32))
    assert e16 / e32 == pytest.approx(4.0, rel=0.05)
    assert abs(e32) < 2e-3


@pytest.mark.parametrize("beta", [0.0, 0.5])
def test_corotational_fe_agrees_with_the_semi_analytic_solution(curves, shafts, beta):
    """The paper's range, δ = 0.016 m, against the tanh form of von Kármán theory.

    The FE is exact in the rotations, the analytic solution drops terms of relative order
    w'² ≈ (2δ/l)² ≈ 5e-3 (the chord is √(1+w'²), not 1 + w'²/2, and the supports take the
    force along the tangent, not along x) and the axial strain ε = T/EA ≈ 3e-3. Expected
    |difference| ≈ 0.5%, plus 0.1% mesh error at n = 32: so it must be within 1%.
    """
    truth, _ = _von_karman(shafts[beta], DELTA)
    assert curves[beta, 32, "corotational", "grid"][-1] == pytest.approx(truth, rel=1e-2)


def test_force_rises_from_zero_and_does_not_depend_on_the_path(curves, shafts):
    F = curves[0.5, 32, "corotational", "grid"]
    assert F[0] == 0 and np.all(np.diff(F) > 0)
    # One jump from the straight shaft to 16 mm, then the same point re-solved.
    jump = np.asarray(fe_force_displacement(shafts[0.5], np.full(9, DELTA)))
    np.testing.assert_allclose(jump, F[-1], rtol=1e-10)


def test_no_recompile_when_values_change(shafts):
    fe_force_displacement(shafts[0.5], GRID)
    size = _fe._curve_jit._cached._cache_size()
    fe_force_displacement(shafts[0.5].replace(E=200e9, l=0.5, r=0.012, beta=0.3), GRID * 0.5)
    assert _fe._curve_jit._cached._cache_size() == size


@pytest.mark.parametrize(
    ("displacement", "kwargs", "message"),
    [
        (GRID, dict(n_elements=15), "n_elements = 15 .* even integer"),
        (GRID, dict(n_elements=0), "n_elements = 0"),
        (GRID, dict(kinematics="linear"), "kinematics = 'linear'"),
        (GRID[::-1], {}, r"displacement\[1\] = 0.014 m .* >= the previous 0.016 m"),
        (-GRID, {}, "must be >= 0 m"),
        (np.array([0.0, np.nan]), {}, "must be finite"),
        (np.zeros((2, 2)), {}, r"shape \(2, 2\)"),
    ],
)
def test_bad_input_is_refused_before_compute(shafts, displacement, kwargs, message):
    with pytest.raises(ValueError, match=message):
        fe_force_displacement(shafts[0.0], displacement, **kwargs)

"""The friction laws: `friction="paper"` (Eq. 24) and `friction="slip"` (SPEC §5).

Truths: the paper's law itself where the spin dominates, the sign of the slip speed of a
prescribed whirl, the power of friction against the moving surface, finite differences.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rotorjax as rj
from rotorjax import equations as eq
from rotorjax._vector_field import Coefficients

OMEGA = 300.0  # rad/s: R1 ω = 90 m/s
CONTACTS = {"smooth": rj.SmoothContact(), "exact": rj.ExactContact()}


def coefficients(friction, **fields):
    return Coefficients.from_params(rj.RotorParams(friction=friction, **fields))


def whirl_state(radius, angle, whirl_rate, radial_rate=0.0):
    """The disc at `radius` (m) and `angle` from the casing (at rest at 0), moving at
    `whirl_rate` (rad/s) around it and `radial_rate` (m/s) outwards."""
    n = np.array([np.cos(angle), np.sin(angle)])
    t = np.array([-n[1], n[0]])
    position = radius * n
    velocity = radius * whirl_rate * t + radial_rate * n
    return jnp.array([*position, 0.0, 0.0, *velocity, 0.0, 0.0])


def tangential_force(y, coeffs, contact, omega=OMEGA):
    """F·t (N) on the disc: its component along the counter-clockwise tangent."""
    _, f_z, f_y = eq.rub_forces(y, coeffs, contact, omega)
    dz, dy = y[0] - y[2], y[1] - y[3]
    delta = jnp.hypot(dz, dy)
    return (-f_z * dy + f_y * dz) / delta


def test_rub_forces_needs_omega_for_slip():
    y = whirl_state(2.6e-3, 0.3, 0.0)
    with pytest.raises(ValueError, match="omega"):
        eq.rub_forces(y, coefficients("slip"), rj.SmoothContact())


@settings(max_examples=100, deadline=None)
@given(
    radius=st.floats(2.5e-3 + 1e-7, 2.5e-3 + 1e-3),
    angle=st.floats(0.0, 2 * np.pi),
    whirl=st.floats(-2000.0, 2000.0),
    radial=st.floats(-1.0, 1.0),
)
def test_slip_agrees_with_paper_when_the_spin_dominates(radius, angle, whirl, radial):
    # |whirl velocity| ≤ 3.5 m/s against R1 ω = 90 m/s: sgn(v_s) = 1 up to (w/v_s)²/2.
    y = whirl_state(radius, angle, whirl, radial)
    paper, slip = coefficients("paper"), coefficients("slip")
    v_s = float(eq.slip_speed(y[0], y[1], y[4], y[5], 0.3, OMEGA))
    bound = 0.5 * (0.01 / v_s) ** 2
    for contact in CONTACTS.values():
        normal, *f_paper = eq.rub_forces(y, paper, contact, OMEGA)
        _, *f_slip = eq.rub_forces(y, slip, contact, OMEGA)
        scale = 0.1 * float(normal) * bound + 1e-300
        np.testing.assert_allclose(f_slip, f_paper, rtol=0, atol=4 * scale)


@pytest.mark.parametrize("contact", list(CONTACTS))
def test_friction_reverses_on_a_backward_whirl_faster_than_the_spin(contact):
    radius = 2.6e-3
    law = CONTACTS[contact]
    paper, slip = coefficients("paper"), coefficients("slip")
    normal = float(eq.rub_forces(whirl_state(radius, 0.4, 0.0), paper, law, OMEGA)[0])
    critical = 0.3 * OMEGA / radius  # R1 ω / A
    for factor, reversed_ in ((0.5, False), (2.0, True)):
        y = whirl_state(radius, 0.4, -factor * critical)
        assert float(tangential_force(y, paper, law)) == pytest.approx(-0.1 * normal)
        expected = 0.1 * normal if reversed_ else -0.1 * normal
        assert float(tangential_force(y, slip, law)) == pytest.approx(expected, rel=1e-6)


def test_slip_speed_of_a_prescribed_whirl():
    # v_s = R1 ω + A Ω for a whirl of radius A at rate Ω about a resting casing.
    y = whirl_state(2.7e-3, 1.1, -5e4, radial_rate=0.3)
    v_s = eq.slip_speed(y[0] - y[2], y[1] - y[3], y[4] - y[6], y[5] - y[7], 0.3, OMEGA)
    assert float(v_s) == pytest.approx(0.3 * OMEGA + 2.7e-3 * -5e4, rel=1e-12)


def test_slip_sign_regularisations():
    width = 0.01
    v = jnp.array([-1.0, -0.02, -0.005, 0.0, 0.005, 0.02, 1.0])
    np.testing.assert_allclose(eq.slip_sign(v, width), v / np.sqrt(v**2 + width**2))
    np.testing.assert_array_equal(
        eq.slip_sign(v, width, smooth=False), [-1.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.0]
    )


def _closed_orbit(n=2001):
    """A closed relative orbit whose whirl rate swings through ±2 R1 ω / A, so that the slip
    reverses twice a period; its radius breathes so the normal force varies."""
    period = 2 * np.pi / 40.0
    t = np.linspace(0.0, period, n)
    radius = 2.6e-3 + 5e-5 * np.sin(2 * np.pi * t / period)
    radial_rate = 5e-5 * 2 * np.pi / period * np.cos(2 * np.pi * t / period)
    swing = 2 * 0.3 * OMEGA / 2.6e-3
    whirl_rate = -swing * np.cos(2 * np.pi * t / period)
    angle = np.concatenate(
        [[0.0], np.cumsum(0.5 * (whirl_rate[1:] + whirl_rate[:-1]) * np.diff(t))]
    )
    states = jnp.stack([whirl_state(a, b, c, d) for a, b, c, d in
                        zip(radius, angle, whirl_rate, radial_rate, strict=True)])  # fmt: skip
    return t, states


@pytest.mark.parametrize("contact", list(CONTACTS))
def test_slip_friction_only_dissipates_over_a_closed_orbit(contact):
    t, states = _closed_orbit()
    law = CONTACTS[contact]

    def power(coeffs):
        # Friction's power against the moving surface: (F·t) v_s, v_s t the slip velocity.
        f_t = jax.vmap(lambda y: tangential_force(y, coeffs, law))(states)
        v_s = jax.vmap(lambda y: eq.slip_speed(y[0], y[1], y[4], y[5], 0.3, OMEGA))(states)
        return np.asarray(f_t * v_s)

    slip = power(coefficients("slip"))
    assert np.all(slip <= 0.0)
    assert np.trapezoid(slip, t) < 0.0
    # The paper's law pushes the surface where the slip has reversed: the test can fail.
    assert np.max(power(coefficients("paper"))) > 0.0


@pytest.mark.parametrize(("contact", "slip_in_widths"), [("smooth", 3.0), ("exact", 0.5)])
def test_slip_force_gradients_match_finite_differences(contact, slip_in_widths):
    # Away from the exact law's kinks at |v_s| = w, where the sign's slope still matters:
    # v_s = 3 w on the smooth law, inside the rolling band (v_s = w/2) on the exact one.
    width, radius = 0.01, 2.6e-3
    whirl = (slip_in_widths * width - 0.3 * OMEGA) / radius
    y0 = whirl_state(radius, 0.7, whirl, radial_rate=0.02)
    law = CONTACTS[contact]
    base = coefficients("slip")

    def force(x):
        coeffs = base.__class__(**{**vars(base), "mu": x[8], "slip_width": x[9]})
        return jnp.stack(eq.rub_forces(x[:8], coeffs, law, OMEGA)[1:])

    x0 = jnp.concatenate([y0, jnp.array([0.1, width])])
    jacobian = jax.jacfwd(force)(x0)
    # Central differences with steps suited to each input: positions (m), velocities
    # (m/s), μ and w.
    steps = np.array([1e-9] * 4 + [1e-6] * 4 + [1e-7, 1e-8])
    for i, step in enumerate(steps):
        e = jnp.zeros(10).at[i].set(step)
        fd = (force(x0 + e) - force(x0 - e)) / (2 * step)
        scale = float(jnp.max(jnp.abs(jacobian[:, i])))
        np.testing.assert_allclose(jacobian[:, i], fd, rtol=1e-5, atol=1e-6 * scale)
    assert float(jnp.max(jnp.abs(jacobian[:, 4:8]))) > 1.0  # the slip's slope is in it


def test_an_unknown_friction_law_is_a_clear_error():
    with pytest.raises(ValueError, match=r"RotorParams.friction = 'viscous' .* 'paper' or 'slip'"):
        rj.RotorParams(friction="viscous")


@pytest.mark.parametrize("bad", [-0.01, 0.0])
def test_a_non_positive_slip_width_is_a_clear_error(bad):
    with pytest.raises(ValueError, match=r"RotorParams.slip_width = .* must be > 0 m/s"):
        rj.RotorParams(slip_width=bad)


# --- the event path: slip reversals located like contact changes ------------------------

#: A small rub radius (a seal-like rub: R1 = 10 mm) makes the backward whirl roll, its
#: slip swinging through the band |v_s| < w several times a revolution.
SMALL_DISC = dict(R1=0.01, R2=0.0125, friction="slip")
ROLL_OMEGA = 300.0


@pytest.fixture(scope="module")
def rolling_start():
    params = rj.RotorParams(**SMALL_DISC)
    y0 = np.zeros(8)
    y0[0] = 20e-3
    sol = rj.simulate(params, ROLL_OMEGA, y0=y0, n_transient=600, n_record=1, steps_per_rev=256)
    return params, np.asarray(sol.y_final)


def _band_crossings(params, ys):
    y = np.asarray(ys)
    v_s = eq.slip_speed(y[:, 0] - y[:, 2], y[:, 1] - y[:, 3], y[:, 4] - y[:, 6],
                        y[:, 5] - y[:, 7], float(params.R1), ROLL_OMEGA)  # fmt: skip
    outside = np.abs(np.asarray(v_s)) >= float(params.slip_width)
    return int(np.count_nonzero(outside[1:] != outside[:-1]))


def test_event_path_restarts_once_per_slip_band_edge(rolling_start):
    params, y0 = rolling_start
    n_record, samples = 4, 4
    events = rj.simulate(params, ROLL_OMEGA, y0=y0, n_transient=0, n_record=n_record,
                         samples_per_rev=samples, contact="exact", adaptive=True)  # fmt: skip
    dense = rj.simulate(params, ROLL_OMEGA, y0=y0, n_transient=0, n_record=n_record,
                        samples_per_rev=4096, steps_per_rev=4096, contact="exact",
                        adaptive=False)  # fmt: skip
    assert int(events.status) == 0 and int(events.n_contact_changes) == 0  # full annular
    edges = _band_crossings(params, np.concatenate([y0[None], np.asarray(dense.ys)]))
    assert edges > 4  # the slip enters and leaves the rolling band
    assert int(events.n_solves) == 1 + edges  # one start, one restart per edge


def test_event_path_agrees_with_fine_located_steps(rolling_start):
    # The located fixed steps do not locate the band edges: they converge to the event
    # path as the step shrinks, at about 2nd order through the kinks (positions, m).
    params, y0 = rolling_start
    kw = dict(y0=y0, n_transient=0, n_record=4, samples_per_rev=4, contact="exact")
    events = rj.simulate(params, ROLL_OMEGA, adaptive=True, **kw)
    gaps = []
    for steps in (1024, 4096):
        located = rj.simulate(params, ROLL_OMEGA, adaptive=False, steps_per_rev=steps, **kw)
        gaps.append(float(np.max(np.abs(located.poincare - events.poincare)[:, :4])))
    assert gaps[1] < 1e-8
    assert gaps[0] / gaps[1] > 8  # at least 1.5th order over two halvings of the step

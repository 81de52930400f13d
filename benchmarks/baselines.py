"""Baselines a user would otherwise write: a numba-compiled serial RK4 loop and SciPy's
solve_ivp, both of Eq. (26) with the exact four-stage contact law (closed-form δ_h)."""

import math

import numpy as np


def model_constants(params):
    """The constants of Eq. (26) as a float64 vector, from a `rotorjax.RotorParams`."""
    p1, p2 = params.stage_thresholds
    from rotorjax import equations as eq

    return np.array(
        [
            params.m1, params.m2, params.e, params.c_eq, params.k_eq, params.alpha,
            params.k_s, params.c_s, params.k_h, params.k_c, params.mu, params.delta0,
            p1, p2, eq.low_rub_coefficient(params.chi), eq.rub_coefficient(params.chi),
        ],
        dtype=np.float64,
    )  # fmt: skip


def _normal_force(p, k_h, k_c, p1, p2, c_low, c_mid):
    if p < 0.0:
        return 0.0
    if p < p1:
        return c_low * k_h * p**1.5
    if p < p2:
        return c_mid * k_c * p
    # Eq. (22)-(23), Cardano's closed form.
    root = math.sqrt(p * (27 * p * k_h**2 - 4 * k_c**2))
    f = (k_c * (27 * p * k_h**2 - 2 * k_c**2 + 3 * math.sqrt(3.0) * root * k_h)) ** (1 / 3)
    s = 4 ** (1 / 3) * f / (6 * k_h) + k_c**2 * 4 ** (2 / 3) / (6 * k_h * f) - k_c / (3 * k_h)
    return k_c * k_h * s / (k_c + k_h * s) * p


def _field(t, y, c, omega, out):
    m1, m2, e, c_eq, k_eq, alpha, k_s, c_s = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    k_h, k_c, mu, delta0, p1, p2, c_low, c_mid = (
        c[8],
        c[9],
        c[10],
        c[11],
        c[12],
        c[13],
        c[14],
        c[15],
    )
    z1, y1, z2, y2, vz1, vy1, vz2, vy2 = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7]
    dz, dy = z1 - z2, y1 - y2
    delta = math.sqrt(dz * dz + dy * dy)
    fz = fy = 0.0
    if delta > delta0:
        fn = _normal_force(delta - delta0, k_h, k_c, p1, p2, c_low, c_mid)
        ft = mu * fn
        fz = (ft * dy - fn * dz) / delta
        fy = -(fn * dy + ft * dz) / delta
    unbalance = m1 * e * omega * omega
    shaft = k_eq + alpha * (z1 * z1 + y1 * y1)
    out[0], out[1], out[2], out[3] = vz1, vy1, vz2, vy2
    out[4] = (unbalance * math.cos(omega * t) - c_eq * vz1 - shaft * z1 + fz) / m1
    out[5] = (unbalance * math.sin(omega * t) - c_eq * vy1 - shaft * y1 + fy) / m1
    out[6] = (-c_s * vz2 - k_s * z2 - fz) / m2
    out[7] = (-c_s * vy2 - k_s * y2 - fy) / m2


def _run(omegas, c, n_transient, n_record, steps_per_rev):
    """Serial RK4: every speed from rest, stroboscopic states of the recorded window."""
    out = np.empty((omegas.size, n_record, 8))
    k1, k2, k3, k4, tmp = np.empty(8), np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    for i in range(omegas.size):
        omega = omegas[i]
        dt = 2 * math.pi / omega / steps_per_rev
        y = np.zeros(8)
        for rev in range(n_transient + n_record):
            if rev >= n_transient:
                out[i, rev - n_transient] = y
            for j in range(steps_per_rev):
                t = (rev * steps_per_rev + j) * dt
                _field(t, y, c, omega, k1)
                for q in range(8):
                    tmp[q] = y[q] + dt / 2 * k1[q]
                _field(t + dt / 2, tmp, c, omega, k2)
                for q in range(8):
                    tmp[q] = y[q] + dt / 2 * k2[q]
                _field(t + dt / 2, tmp, c, omega, k3)
                for q in range(8):
                    tmp[q] = y[q] + dt * k3[q]
                _field(t + dt, tmp, c, omega, k4)
                for q in range(8):
                    y[q] += dt / 6 * (k1[q] + 2 * k2[q] + 2 * k3[q] + k4[q])
    return out


def numba_rk4():
    """The numba-compiled serial RK4 baseline: (omegas, constants, n_transient, n_record,
    steps_per_rev) → stroboscopic states (n_omega, n_record, 8)."""
    import numba

    normal = numba.njit(cache=False, fastmath=False)(_normal_force)
    globals_ = {"_normal_force": normal, "math": math, "np": np}
    field = numba.njit(_rebind(_field, globals_))
    globals_["_field"] = field
    return numba.njit(_rebind(_run, globals_))


def _rebind(fn, globals_):
    import types

    return types.FunctionType(fn.__code__, {**fn.__globals__, **globals_}, fn.__name__)


def solve_ivp_run(omegas, c, n_transient, n_record, rtol=1e-8, atol=1e-12):
    """SciPy solve_ivp (RK45) per speed, from rest; stroboscopic states of the window."""
    from scipy.integrate import solve_ivp

    out = np.empty((len(omegas), n_record, 8))
    buf = np.empty(8)

    def rhs(t, y, omega):
        _field(t, y, c, omega, buf)
        return buf.copy()

    for i, omega in enumerate(omegas):
        period = 2 * np.pi / omega
        t_eval = (n_transient + np.arange(n_record)) * period
        sol = solve_ivp(
            rhs, (0.0, t_eval[-1]), np.zeros(8), method="RK45", t_eval=t_eval,
            rtol=rtol, atol=atol, args=(omega,),
        )  # fmt: skip
        out[i] = sol.y.T
    return out

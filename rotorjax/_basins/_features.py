"""One trajectory reduced to a few features on the device, and the names engineers use.

`trajectory_features` runs inside the batched solve (traceable, no host transfer of the
samples); `is_settled` and `attractor_name` are pure NumPy/Python rules applied afterwards.
"""

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._classify import CHAOTIC, QUASI_PERIODIC, RUB_FORMS
from .._solution import Solution

WHIRLS = ("backward", "forward")
"""Whirl directions, indexed by the `whirl` codes: the sign of the dominant full-spectrum peak."""
BACKWARD, FORWARD = 0, 1
_NO_RUB, _PARTIAL, _FULL = (RUB_FORMS.index(f) for f in RUB_FORMS)


def dominant_whirl_ratio(
    z: Float[Array, " n"], y: Float[Array, " n"], samples_per_rev: int
) -> Float[Array, ""]:
    """The frequency of the largest full-spectrum peak of z + i y, in multiples of ω.

    **Arguments:**

    - `z`, `y`: displacements (m) sampled `samples_per_rev` times per revolution over a
      whole number of revolutions, shape (n,) each.
    - `samples_per_rev`: samples per revolution T = 2π/ω.

    **Returns:** the frequency (positive: forward whirl, negative: backward), a scalar. The
    convention of `rotorjax.full_spectrum` (mean removed, periodic Hann window), computed
    with `jnp.fft` (traceable); the peak is refined between bins by a parabola through the
    log amplitudes of the peak bin and its two neighbours (exact for a whole number of
    periods; for a pure tone at most about 0.02 of a bin, 1/n_rev, otherwise).
    """
    signal = z + 1j * y
    signal = signal - jnp.mean(signal)
    n = signal.shape[-1]
    window = 0.5 - 0.5 * jnp.cos(2 * jnp.pi * jnp.arange(n) / n)  # periodic Hann
    log_amp = jnp.log(jnp.abs(jnp.fft.fft(signal * window)) + 1e-300)
    k = jnp.argmax(log_amp)
    left, peak, right = log_amp[(k - 1) % n], log_amp[k], log_amp[(k + 1) % n]
    curvature = left - 2 * peak + right
    safe = jnp.where(curvature < 0, curvature, 1.0)
    shift = jnp.where(curvature < 0, 0.5 * (left - right) / safe, 0.0)
    signed_bin = jnp.where(k >= (n + 1) // 2, k - n, k)  # the ordering of numpy.fft.fftfreq
    return (signed_bin + jnp.clip(shift, -0.5, 0.5)) * samples_per_rev / n


def trajectory_features(
    sol: Solution, delta0: ArrayLike, samples_per_rev: int
) -> dict[str, Float[Array, "..."]]:
    """The features of one recorded window, and of its first and second halves.

    **Arguments:**

    - `sol`: an unbatched `Solution` (inside `vmap`), n_record >= 2 revolutions recorded.
    - `delta0`: the clearance δ0 (m).
    - `samples_per_rev`: samples per recorded revolution.

    **Returns:** a dict of scalars: `whirl_frequency_ratio` (the disc's dominant whirl
    frequency, multiples of ω, `dominant_whirl_ratio` of z1 + i y1), `mean_radius` (the mean
    of √(z1² + y1²), m), and for each half h in ("first", "second") of ⌊n_record/2⌋
    revolutions (the first and the last): `ratio_h`, `radius_h` and `contact_h` (the share of
    its samples with p > 0).
    """
    ys = sol.ys
    n_half = (ys.shape[0] // samples_per_rev // 2) * samples_per_rev

    def reduce(part):
        z, y = part[:, 0], part[:, 1]
        p = jnp.hypot(z - part[:, 2], y - part[:, 3]) - delta0
        return (
            dominant_whirl_ratio(z, y, samples_per_rev),
            jnp.mean(jnp.hypot(z, y)),
            jnp.mean(p > 0),
        )

    ratio, radius, _ = reduce(ys)
    ratio_1, radius_1, contact_1 = reduce(ys[:n_half])
    ratio_2, radius_2, contact_2 = reduce(ys[-n_half:])
    return dict(
        whirl_frequency_ratio=ratio, mean_radius=radius,
        ratio_first=ratio_1, radius_first=radius_1, contact_first=contact_1,
        ratio_second=ratio_2, radius_second=radius_2, contact_second=contact_2,
    )  # fmt: skip


_HALF_KEYS = tuple(f"{q}_{h}" for h in ("first", "second") for q in ("ratio", "radius", "contact"))


def _sampled_rub_form(contact_share):
    share = np.asarray(contact_share)
    return np.where(share <= 0, _NO_RUB, np.where(share >= 1, _FULL, _PARTIAL))


def is_settled(
    period: ArrayLike,
    features: dict[str, ArrayLike],
    *,
    frequency_atol: float,
    radius_rtol: float,
) -> Bool[np.ndarray, "*batch"]:
    """Whether each window has settled on its attractor.

    **Arguments:**

    - `period`: the stroboscopic period found in the window (`stroboscopic_period`; 0: none).
    - `features`: the halves' features of `trajectory_features` (batched or not).
    - `frequency_atol`: the largest whirl frequency change (multiples of ω), >= 0.
    - `radius_rtol`: the largest relative mean-radius change, >= 0.

    **Returns:** a boolean NumPy array. The rule: settled if a period was found
    (period > 0), or if the first and second halves of the window agree: the same whirl
    direction, the same rub form from their samples (none, some or all in contact),
    |Δ whirl frequency ratio| <= `frequency_atol` and |Δ mean radius| <= `radius_rtol` ×
    the larger radius. Non-finite features never settle.
    """
    f = {k: np.asarray(features[k], dtype=float) for k in _HALF_KEYS}
    finite = np.all([np.isfinite(v) for v in f.values()], axis=0)
    with np.errstate(invalid="ignore"):  # NaN features of failed solves: never settled
        return finite & ((np.asarray(period) > 0) | _halves_agree(f, frequency_atol, radius_rtol))


def _halves_agree(f, frequency_atol, radius_rtol):
    same_whirl = (f["ratio_first"] >= 0) == (f["ratio_second"] >= 0)
    same_rub = _sampled_rub_form(f["contact_first"]) == _sampled_rub_form(f["contact_second"])
    close_freq = np.abs(f["ratio_first"] - f["ratio_second"]) <= frequency_atol
    larger = np.maximum(np.abs(f["radius_first"]), np.abs(f["radius_second"]))
    close_radius = np.abs(f["radius_first"] - f["radius_second"]) <= radius_rtol * larger
    return same_whirl & same_rub & close_freq & close_radius


def attractor_name(
    motion: int,
    period: int,
    rub_form: int,
    whirl: int,
    whirl_frequency_ratio: float,
    *,
    frequency_atol: float = 0.02,
    slip_ratio: float = float("nan"),
    rolling_atol: float = 0.1,
) -> str:
    """The name a rotor engineer gives an attractor with these features; rules in order:

    1. `"no_rub"`: no contact in the window (`rub_form` is no rub).
    2. `"synchronous_partial_rub"` / `"synchronous_full_annular_rub"`: synchronous, i.e.
       period-1 with |whirl frequency ratio − 1| <= `frequency_atol`, by the rub form.
    3. `"dry_whirl"` / `"dry_whip"`: backward whirl, full annular rub, not synchronous
       (||ratio| − 1| > `frequency_atol`): a dry *whirl* when the disc rolls on the casing,
       |mean slip ratio v_s/(R1 ω)| <= `rolling_atol` (the whirl frequency is then about
       −(R1/δ) ω), else a dry *whip*, sliding, its frequency set by the coupled system.
       Under `friction="paper"` the friction ignores the slip, so rolling is a coincidence
       of the kinematics; under `"slip"` it is where the friction holds the motion.
    4. `"period_n"` (e.g. `"period_2"`): any other period-n motion (n >= 1).
    5. `"quasi_periodic"`, `"chaotic"`: by the motion code (`rotorjax.MOTIONS`); `"aperiodic"`
       when no motion type is known (the Lyapunov exponent was not computed).

    **Arguments:**

    - `motion`: code into `rotorjax.MOTIONS` (−1: unknown).
    - `period`: the period n (revolutions; 0: none).
    - `rub_form`: code into `rotorjax.RUB_FORMS`.
    - `whirl`: code into `WHIRLS` (0 backward, 1 forward).
    - `whirl_frequency_ratio`: the dominant whirl frequency (multiples of ω, signed).
    - `frequency_atol`: what counts as ≈ 1 (multiples of ω), >= 0.
    - `slip_ratio`: the mean of v_s/(R1 ω) over the attractor (`rotorjax.equations.
      slip_speed`; NaN: unknown, never rolling); `rolling_atol`: what counts as rolling.
    """
    if rub_form == _NO_RUB:
        return "no_rub"
    synchronous = period == 1 and abs(whirl_frequency_ratio - 1) <= frequency_atol
    if synchronous:
        return "synchronous_full_annular_rub" if rub_form == _FULL else "synchronous_partial_rub"
    near_unit = abs(abs(whirl_frequency_ratio) - 1) <= frequency_atol
    if whirl == BACKWARD and rub_form == _FULL and not near_unit:
        return "dry_whirl" if abs(slip_ratio) <= rolling_atol else "dry_whip"
    if period >= 1:
        return f"period_{int(period)}"
    if motion == QUASI_PERIODIC:
        return "quasi_periodic"
    if motion == CHAOTIC:
        return "chaotic"
    return "aperiodic"

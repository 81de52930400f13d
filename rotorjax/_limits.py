"""The validity envelope: the limits beyond which the model's answers are not trusted.

Every result carries a `violations` mask per point: bit i set when limit `LIMIT_NAMES[i]`
was passed (`LIMIT_BITS`), 0 inside every limit. The mask is computed here, on the host
with NumPy, after the solve: the limits never enter a compiled program, so that a new
limit never recompiles. Nothing is clipped: the numbers are kept and flagged. A NaN input
(a failed point, which has its own `status`) flags nothing.
"""

from collections.abc import Mapping

import equinox as eqx
import numpy as np
from jaxtyping import ArrayLike

from ._shaft import BUCKLING_COEFFICIENT

LIMIT_NAMES = ("shaft_deflection", "shaft_stress", "penetration", "contact_fraction")
"""The limits a result can pass, in the order of the bits of a `violations` mask."""
LIMIT_BITS = {name: 1 << i for i, name in enumerate(LIMIT_NAMES)}
"""The bit of each limit in a `violations` mask: 1, 2, 4, 8."""
UNCHECKED = -1
"""The `violations` mask of a result computed under a JAX transformation (traced), where the
host check cannot run: neither valid nor flagged (`Solution.check_limits` checks it)."""

_UNITS = {"max_deflection": "m", "yield_strength": "Pa", "max_penetration": "m"}


def _host_number(value):
    """A 0-d float64 NumPy array where `value` is a real number, else `value` unchanged
    (so that `Limits.__check_init__` refuses it by name)."""
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return value


def _limit(default):
    return eqx.field(converter=_host_number, default=default)


class Limits(eqx.Module):
    """Where the model stops being trusted; results past a limit are kept and flagged.

    **Fields** (each a number > 0, held as a 0-d NumPy array: a traced, never a static,
    leaf, so that new limits reuse every compiled program):

    - `max_deflection`: the disc (shaft mid-span) deflection √(z1² + y1²) up to which
      Eq. (18) is trusted (m). Default 16 mm, the range of the paper's check against ANSYS
      (Fig. 6). rotorjax's own FE shaft finds Eq. (18) within the paper's 7.07% only up to
      3 mm (β = 0.5) and 4 mm (β = 0) (REPRODUCTION.md row 16): set 3e-3 for that reading.
    - `yield_strength`: the shaft's yield strength (Pa), against its largest fibre stress
      `shaft_stress` at the largest deflection. Default 750 MPa: the minimum yield
      strength of 42CrMo4 quenched and tempered for diameters 16–40 mm (EN 10083-3), a
      common high-strength shaft steel; an aero-engine shaft is at least that strong. With
      it the stress limit is passed from a deflection of 5.4 mm at β = 0 and 5.0 mm at
      β = 0.5: the rubs near the clearance are inside, the 30 mm dry whip is not. An
      ordinary shaft steel is weaker: C45 quenched and tempered (430 MPa, EN 10083-2)
      passes it from 3.2 mm at β = 0 and 2.0 mm at β = 0.5, below δ0 = 2.5 mm (the axial
      load alone is 191 MPa there), so that every rub at β = 0.5 would be flagged.
    - `max_penetration`: the largest credible penetration p = δ − δ0 of the casing (m).
      Eq. (20)'s high-rub stage is linear in p without end; default 1 mm (40% of the
      clearance δ0), a judgement, not a measured value.

    A contact fraction outside [0, 1] is always flagged (it has no setting): beyond
    rounding that is a bug, and rotorjax computes it so that rounding cannot leave [0, 1].

    Change them with `params.replace(limits=rotorjax.Limits(yield_strength=430e6))`.
    """

    max_deflection: np.ndarray = _limit(16e-3)
    yield_strength: np.ndarray = _limit(750e6)
    max_penetration: np.ndarray = _limit(1e-3)

    def __check_init__(self):
        for name, unit in _UNITS.items():
            value = getattr(self, name)
            ok = isinstance(value, np.ndarray) and value.ndim == 0 and np.isfinite(value)
            if not (ok and value > 0):
                shown = value.item() if isinstance(value, np.ndarray) and value.ndim == 0 else value
                raise ValueError(
                    f"Limits.{name} = {shown!r} is not allowed: must be a finite number > 0 {unit}"
                )


def _shaft_fields(params, at: Mapping[str, ArrayLike] | None):
    """(E, r, l, β) of `params` as NumPy arrays, with those in `at` (swept values) instead."""
    at = dict(at or {})
    return tuple(np.asarray(at.get(name, getattr(params, name)), dtype=float)
                 for name in ("E", "r", "l", "beta"))  # fmt: skip


def shaft_stress(
    deflection: ArrayLike, params, *, at: Mapping[str, ArrayLike] | None = None
) -> np.ndarray:
    """The shaft's largest fibre stress (Pa) at mid-span deflection `deflection` (m), by the
    one-mode closed form of Eq. (16)–(18) (host NumPy).

    The shaft is pinned at both ends, held axially, under the compressive load N = β P0
    (P0 of Eq. 27), and bent in its first mode w(x) = u sin(πx/l). Its stretch gives the
    uniform membrane stress σ_m = E π² u²/(4 l²) − N/A, its curvature the bending stress
    σ_b = E r π² u/l² at the outer fibre at mid-span; the largest fibre stress is
    |σ_m| + σ_b (the compressed side where σ_m < 0). Per 1 mm for Table 1's shaft:
    σ_b = 125.5 MPa, E π²/(4 l²) = 2.57 MPa/mm², N/A = 382.9 β MPa.

    Against rotorjax's FE shaft (REPRODUCTION.md row 16): at u = 16 mm σ_m is 659 MPa at
    β = 0 and 467 MPa at β = 0.5, 6% and 9% above the FE's axial stress (616–621 and
    430–435 MPa, the "430–620 MPa" of that row). The FE's bending stress under a mid-span
    point load is higher than the sine's: 12/π² = 1.22× at small deflection, 1.5× at
    16 mm. So this is the model's own estimate, not a conservative one.

    **Arguments:**

    - `deflection`: u (m), any shape (NaN gives NaN).
    - `params`: the model (`RotorParams`): its E, r, l and β.
    - `at`: values of swept fields (`"E"`, `"r"`, `"l"`, `"beta"`; others are ignored),
      broadcast against `deflection`.

    **Returns:** σ (Pa), `deflection`'s shape broadcast with the fields'.
    """
    E, r, l, beta = _shaft_fields(params, at)
    u = np.asarray(deflection, dtype=float)
    scale = np.pi**2 * E / (4 * l**2)  # Pa per m²
    membrane = scale * u**2 - beta * BUCKLING_COEFFICIENT * E * r**2 / (4 * l**2)  # N/A = βP0/A
    bending = E * r * np.pi**2 * u / l**2
    return np.abs(membrane) + bending


def violations(
    max_deflection: ArrayLike,
    max_penetration: ArrayLike,
    contact_fraction: ArrayLike,
    params,
    *,
    at: Mapping[str, ArrayLike] | None = None,
) -> np.ndarray:
    """The `violations` mask of each point (host NumPy, after the solve).

    **Arguments:**

    - `max_deflection`: the largest disc deflection √(z1² + y1²) (m).
    - `max_penetration`: the largest penetration p (m).
    - `contact_fraction`: the share of the window in contact.
    - `params`: the model (`RotorParams`), with its `limits`.
    - `at`: values of swept fields, as for `shaft_stress`.

    All broadcast against each other. A NaN flags nothing; nothing is clipped.

    **Returns:** int64 masks: bit `LIMIT_BITS[name]` set where that limit was passed (the
    deflection, the stress or the penetration above its limit; the fraction outside
    [0, 1]); 0 inside every limit.
    """
    limits = params.limits
    d = np.asarray(max_deflection, dtype=float)
    p = np.asarray(max_penetration, dtype=float)
    f = np.asarray(contact_fraction, dtype=float)
    passed = (
        d > limits.max_deflection,
        shaft_stress(d, params, at=at) > limits.yield_strength,
        p > limits.max_penetration,
        (f < 0) | (f > 1),
    )
    shape = np.broadcast_shapes(*(x.shape for x in passed))
    mask = np.zeros(shape, dtype=np.int64)
    for name, flag in zip(LIMIT_NAMES, passed, strict=True):
        mask |= np.where(flag, LIMIT_BITS[name], 0)
    return mask


def violation_names(mask: ArrayLike) -> list[str]:
    """The names of the limits set in one mask (`LIMIT_NAMES` order; [] when valid).

    **Arguments:**

    - `mask`: one integer mask (a scalar, or any array of one element).

    An `UNCHECKED` (negative) mask is refused: it was never checked.
    """
    value = int(np.asarray(mask).reshape(()))
    if value < 0:
        raise ValueError(
            f"mask = {value} was never checked (computed under a JAX transformation): "
            "call Solution.check_limits(params) on the concrete result"
        )
    return [name for name in LIMIT_NAMES if value & LIMIT_BITS[name]]


def is_valid(mask: ArrayLike) -> np.ndarray:
    """Whether each mask is inside every limit (0); an `UNCHECKED` mask is not."""
    return np.asarray(mask) == 0


def violation_counts(mask: ArrayLike) -> dict[str, int]:
    """How many of the masks (any shape) set each limit, for the limits set at all."""
    mask = np.asarray(mask)
    mask = mask[mask >= 0]
    counts = {name: int(np.count_nonzero(mask & bit)) for name, bit in LIMIT_BITS.items()}
    return {name: n for name, n in counts.items() if n}


def mask_attrs() -> dict:
    """The xarray attributes of a `violations` variable (CF flag conventions)."""
    return {
        "flag_masks": [LIMIT_BITS[name] for name in LIMIT_NAMES],
        "flag_meanings": " ".join(LIMIT_NAMES),
        "long_name": "validity limits passed (bit i: LIMIT_NAMES[i]; 0: valid)",
    }


def valid_attrs() -> dict:
    """The xarray attributes of a `valid` variable."""
    return {"long_name": "inside every validity limit (violations == 0)"}


def flag_variables(dims, mask) -> dict:
    """`violations` and `valid` as xarray (dims, values, attrs) tuples of `mask`."""
    mask = np.asarray(mask, dtype=np.int64)
    return {
        "violations": (dims, mask, mask_attrs()),
        "valid": (dims, is_valid(mask), valid_attrs()),
    }


def limit_attrs(params) -> dict:
    """The limits of `params` as netCDF-safe dataset attributes (`limit_<field>`)."""
    return {f"limit_{name}": float(getattr(params.limits, name)) for name in _UNITS}


def flag_summary(mask: ArrayLike) -> dict:
    """`{"valid": bool, "violations": [names]}` of the masks (any shape) together: valid
    when every one is 0; the limits that any passed, in `LIMIT_NAMES` order (the command
    line's JSON)."""
    mask = np.asarray(mask, dtype=np.int64)
    union = int(np.bitwise_or.reduce(mask[mask >= 0], axis=None)) if mask.size else 0
    return {"valid": bool(np.all(mask == 0)), "violations": violation_names(union)}

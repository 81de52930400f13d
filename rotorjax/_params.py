"""Physical parameters of the rotor-casing system (the paper's Table 1) as a pytree."""

import dataclasses
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import _contact, _shaft
from ._arrays import as_float
from ._limits import Limits

KhConvention = Literal["internal", "external", "given"]
FrictionLaw = Literal["paper", "slip"]
FRICTION_LAWS = ("paper", "slip")
"""The friction laws of `RotorParams.friction`."""


def _param(default):
    return eqx.field(converter=as_float, default=default)


class RotorParams(eqx.Module):
    """The rotor-casing system's physical parameters, SI units, Table 1 as defaults.

    Every numeric field is a JAX array leaf (a scalar, or shape *batch), so `jax.vmap` and
    `jax.grad` reach it. The axial load is `beta` = N/P0; use
    `RotorParams.from_axial_load(N)` to give N in newtons.

    **Fields:**

    - `m1`, `m2`: disc and casing mass (kg).
    - `e`: disc eccentricity (m).
    - `R1`, `R2`: disc and casing radius (m); R2 − R1 must be δ0 within 1%.
    - `l`, `r`: shaft length and radius (m).
    - `E`: shaft elastic modulus (Pa).
    - `c_eq`: equivalent shaft damping (N·s/m).
    - `k_c`: casing structural stiffness (N/m).
    - `k_s`, `c_s`: casing support stiffness (N/m) and damping (N·s/m).
    - `E1`, `E2`: disc and casing coating moduli (Pa).
    - `nu1`, `nu2`: their Poisson ratios.
    - `delta0`: initial clearance δ0 (m).
    - `mu`: Coulomb friction coefficient μ.
    - `beta`: axial load ratio β = N/P0, in [0, 1).
    - `chi`: χ of Eq. (20), in (0, 4).
    - `k_h_given`: k_h (N/m^1.5) when `k_h_convention="given"`.
    - `k_eq_factor`, `alpha_factor`: multipliers (default 1) on Eq. (16)'s k_eq and α;
      what `rotorjax.calibrate` fits to a force–displacement curve.
    - `slip_width`: the slip speed (m/s) over which `friction="slip"` regularises the sign
      of the slip, sgn(v) ≈ v/√(v² + w²) (default 0.01 m/s).
    - `friction` (static): `"paper"` (default; Eq. 24, F_T = μ F_N against the spin, whatever
      the whirl does) or `"slip"` (Coulomb friction against the slip speed at the contact
      point, v_s = R1 ω + the tangential relative velocity of disc and casing; SPEC §5).
    - `limits`: the validity envelope (`rotorjax.Limits`), where results are flagged.
    - `k_h_convention` (static): the Hertz stiffness k_h of the coated contact (SPEC §2.1):
      `"internal"` (default; disc inside the concave casing, R* = R1 R2/(R2 − R1)),
      `"external"` (R* = R1 R2/(R1 + R2)) or `"given"` (`k_h_given`).
    """

    m1: Float[Array, "*batch"] = _param(58.3613)  # disc mass, kg
    m2: Float[Array, "*batch"] = _param(11.6723)  # casing mass, kg
    e: Float[Array, "*batch"] = _param(2.2e-3)  # disc eccentricity, m
    R1: Float[Array, "*batch"] = _param(0.3)  # disc radius, m
    R2: Float[Array, "*batch"] = _param(0.3025)  # casing radius, m
    l: Float[Array, "*batch"] = _param(0.4488)  # shaft length, m
    r: Float[Array, "*batch"] = _param(12.2e-3)  # shaft radius, m
    E: Float[Array, "*batch"] = _param(210e9)  # shaft elastic modulus, Pa
    c_eq: Float[Array, "*batch"] = _param(261.8)  # equivalent shaft damping, N·s/m
    k_c: Float[Array, "*batch"] = _param(3e6)  # casing structural stiffness, N/m
    k_s: Float[Array, "*batch"] = _param(20e6)  # casing support stiffness, N/m
    c_s: Float[Array, "*batch"] = _param(2100.0)  # casing support damping, N·s/m
    E1: Float[Array, "*batch"] = _param(210e9)  # disc coating modulus, Pa
    E2: Float[Array, "*batch"] = _param(210e9)  # casing coating modulus, Pa
    nu1: Float[Array, "*batch"] = _param(0.3)  # disc coating Poisson ratio
    nu2: Float[Array, "*batch"] = _param(0.3)  # casing coating Poisson ratio
    delta0: Float[Array, "*batch"] = _param(2.5e-3)  # initial clearance, m
    mu: Float[Array, "*batch"] = _param(0.1)  # Coulomb friction coefficient
    beta: Float[Array, "*batch"] = _param(0.0)  # axial load ratio N/P0
    chi: Float[Array, "*batch"] = _param(_contact.CHI)  # χ of Eq. (20)
    k_h_given: Float[Array, "*batch"] = _param(np.nan)  # k_h when k_h_convention="given"
    k_eq_factor: Float[Array, "*batch"] = _param(1.0)  # calibration multiplier on Eq. (16) k_eq
    alpha_factor: Float[Array, "*batch"] = _param(1.0)  # calibration multiplier on Eq. (16) α
    slip_width: Float[Array, "*batch"] = _param(0.01)  # slip-sign regularisation, m/s
    k_h_convention: KhConvention = eqx.field(static=True, default="internal")
    friction: FrictionLaw = eqx.field(static=True, default="paper")
    limits: Limits = eqx.field(default_factory=Limits)

    def __check_init__(self):
        _validate(self)

    # --- derived quantities, all computed here -------------------------------------------

    @property
    def I(self) -> Float[Array, "*batch"]:
        """Second moment of area of the shaft (m⁴)."""
        return _shaft.second_moment_of_area(self.r)

    @property
    def A(self) -> Float[Array, "*batch"]:
        """Cross-section area of the shaft (m²)."""
        return _shaft.cross_section_area(self.r)

    @property
    def P0(self) -> Float[Array, "*batch"]:
        """Buckling load (N), Eq. (27)."""
        return _shaft.buckling_load(self.E, self.r, self.l)

    @property
    def N(self) -> Float[Array, "*batch"]:
        """Compressive axial load N = β P0 (N)."""
        return self.beta * self.P0

    @property
    def k_eq(self) -> Float[Array, "*batch"]:
        """Equivalent linear shaft stiffness (N/m): Eq. (16) times `k_eq_factor`."""
        return self.k_eq_factor * _shaft.linear_stiffness(self.E, self.r, self.l, self.N)

    @property
    def alpha(self) -> Float[Array, "*batch"]:
        """Equivalent cubic shaft stiffness (N/m³): Eq. (16) times `alpha_factor`."""
        return self.alpha_factor * _shaft.cubic_stiffness(self.E, self.r, self.l, self.N)

    @property
    def R_star(self) -> Float[Array, "*batch"]:
        """Effective contact radius (m) of the chosen k_h convention."""
        if self.k_h_convention == "external":
            return self.R1 * self.R2 / (self.R1 + self.R2)
        return self.R1 * self.R2 / (self.R2 - self.R1)

    @property
    def k_h(self) -> Float[Array, "*batch"]:
        """Hertz stiffness of the coated contact (N/m^1.5), SPEC §2.1."""
        if self.k_h_convention == "given":
            return self.k_h_given
        return _contact.hertz_stiffness(self.E1, self.E2, self.nu1, self.nu2, self.R_star)

    @property
    def stage_thresholds(self) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
        """(p1, p2) (m), the low-rub/rub and rub/high-rub penetrations of Eq. (20)."""
        return _contact.stage_thresholds(self.k_h, self.k_c, self.chi)

    @property
    def natural_frequency(self) -> Float[Array, "*batch"]:
        """√(k_eq/m1) (rad/s), the disc's linear natural frequency on the shaft."""
        return jnp.sqrt(self.k_eq / self.m1)

    # --- constructors and updates -------------------------------------------------------

    @classmethod
    def from_axial_load(cls, N: ArrayLike, **fields) -> "RotorParams":
        """Build with the axial load given as N (N) instead of β."""
        if "beta" in fields:
            raise ValueError("give the axial load as N or as beta, not both")
        base = cls(**fields)
        return dataclasses.replace(base, beta=as_float(N) / base.P0)

    def replace(self, **changes) -> "RotorParams":
        """A copy with `changes` applied and validated (when the values are concrete)."""
        return dataclasses.replace(self, **changes)


def with_coating_modulus(params: RotorParams, E_coating: ArrayLike) -> RotorParams:
    """Set both coating moduli E1 = E2 = `E_coating` (Pa); traceable, for vmap and grad.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `E_coating`: the modulus (Pa), a scalar or shape *batch.

    **Returns:** a new `RotorParams` (not validated).
    """
    value = as_float(E_coating)
    return eqx.tree_at(lambda p: (p.E1, p.E2), params, (value, value))


def with_field(params: RotorParams, name: str, value: ArrayLike) -> RotorParams:
    """Set field `name` (or `"E_coating"` for E1 = E2) to `value`; traceable.

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `name`: a numeric field of `RotorParams`, or `"E_coating"`.
    - `value`: the new value, in the field's units, a scalar or shape *batch.

    **Returns:** a new `RotorParams` (not validated; `RotorParams.replace` validates).
    """
    if name == "E_coating":
        return with_coating_modulus(params, value)
    if name not in NUMERIC_FIELDS:
        raise ValueError(
            f"unknown parameter {name!r}: must be 'E_coating' or one of {', '.join(NUMERIC_FIELDS)}"
        )
    return eqx.tree_at(lambda p: getattr(p, name), params, as_float(value))


NUMERIC_FIELDS = tuple(
    f.name
    for f in dataclasses.fields(RotorParams)
    if not f.metadata.get("static", False) and f.name != "limits"
)

# --- validation --------------------------------------------------------------------------

_UNITS = {
    "m1": "kg", "m2": "kg", "e": "m", "R1": "m", "R2": "m", "l": "m", "r": "m", "E": "Pa",
    "c_eq": "N·s/m", "k_c": "N/m", "k_s": "N/m", "c_s": "N·s/m", "E1": "Pa", "E2": "Pa",
    "delta0": "m", "k_h_given": "N/m^1.5", "slip_width": "m/s",
}  # fmt: skip
_POSITIVE = (
    "m1",
    "m2",
    "R1",
    "R2",
    "l",
    "r",
    "E",
    "c_eq",
    "k_c",
    "k_s",
    "c_s",
    "E1",
    "E2",
    "delta0",
    "k_eq_factor",
    "alpha_factor",
    "slip_width",
)


def _concrete(x):
    """The value as a NumPy array, or None while it is being traced."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def _fail(name, value, allowed):
    value = np.asarray(value)
    shown = value.item() if value.ndim == 0 else value.tolist()
    unit = f" {_UNITS[name]}" if name in _UNITS else ""
    raise ValueError(f"RotorParams.{name} = {shown!r} is not allowed: must be {allowed}{unit}")


def _check(params, name, ok, allowed):
    value = _concrete(getattr(params, name))
    if value is None:
        return None
    bad = ~ok(value)
    if np.any(bad):
        _fail(name, value[bad] if value.ndim else value, allowed)
    return value


def _validate(params: RotorParams) -> None:
    for name in _POSITIVE:
        _check(params, name, lambda v: v > 0, "> 0")
    _check(params, "e", lambda v: v >= 0, ">= 0")
    _check(params, "mu", lambda v: v >= 0, ">= 0")
    _check(params, "beta", lambda v: (v >= 0) & (v < 1), "in [0, 1) (beta >= 1 buckles the shaft)")
    _check(params, "nu1", lambda v: (v > -1) & (v < 0.5), "in (-1, 0.5)")
    _check(params, "nu2", lambda v: (v > -1) & (v < 0.5), "in (-1, 0.5)")
    _check(params, "chi", lambda v: (v > 0) & (v < 4), "in (0, 4)")
    if params.k_h_convention not in ("internal", "external", "given"):
        raise ValueError(
            f"RotorParams.k_h_convention = {params.k_h_convention!r} is not allowed: "
            "must be 'internal', 'external' or 'given'"
        )
    if params.friction not in FRICTION_LAWS:
        raise ValueError(
            f"RotorParams.friction = {params.friction!r} is not allowed: must be 'paper' or 'slip'"
        )
    if not isinstance(params.limits, Limits):
        raise ValueError(
            f"RotorParams.limits = {params.limits!r} is not allowed: must be a rotorjax.Limits"
        )
    if params.k_h_convention == "given":
        _check(params, "k_h_given", lambda v: v > 0, "> 0 when k_h_convention='given'")
    R1, R2, delta0 = (_concrete(getattr(params, n)) for n in ("R1", "R2", "delta0"))
    if R1 is None or R2 is None or delta0 is None:
        return
    R1, R2, delta0 = np.broadcast_arrays(R1, R2, delta0)
    if np.any(R2 <= R1):
        _fail("R2", R2[R2 <= R1], f"> R1 = {R1[R2 <= R1].tolist()}")
    mismatch = np.abs((R2 - R1) - delta0) > 0.01 * delta0
    if np.any(mismatch):
        _fail(
            "delta0",
            delta0[mismatch],
            f"within 1% of R2 - R1 = {(R2 - R1)[mismatch].tolist()}",
        )

"""The four-stage coated contact law (Eq. 20–25), exact and smoothed.

Penetration is p = δ − δ0 (m). The stages are no rub (p < 0), low rub (0 ≤ p < p1), rub
(p1 ≤ p < p2) and high rub (p ≥ p2). In the high-rub stage the coating (Hertz, k_h δ_h^{3/2})
and the casing (linear, k_c δ_c) act as springs in series with δ_h + δ_c = p.
"""

import abc
import functools
from typing import Literal

import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._arrays import as_float
from ._coating_share import _cubic_root_high, coating_share_closed_form

CHI = 0.01
"""χ, the "minor penetration" fraction of Eq. (20)."""


def hertz_stiffness(
    E1: ArrayLike, E2: ArrayLike, nu1: ArrayLike, nu2: ArrayLike, R_star: ArrayLike
) -> Float[Array, "..."]:
    """k_h = (4/3) E* √R* (N/m^1.5), with 1/E* = (1−ν1²)/E1 + (1−ν2²)/E2 (SPEC §2.1).

    **Arguments:**

    - `E1`, `E2`: the disc and casing coating moduli (Pa).
    - `nu1`, `nu2`: their Poisson ratios.
    - `R_star`: the effective contact radius R* (m).

    All broadcast against each other.
    """
    E_star = 1.0 / ((1 - nu1**2) / E1 + (1 - nu2**2) / E2)
    return 4.0 / 3.0 * E_star * jnp.sqrt(R_star)


def low_rub_coefficient(chi: ArrayLike = CHI) -> Float[Array, ""]:
    """C_low of Eq. (20): 2√27/√χ − (54/χ) ln(√27+√χ) + (54/χ) ln √27.

    **Arguments:**

    - `chi`: χ, the minor-penetration fraction (default 0.01, giving 0.987352).
    """
    chi = jnp.asarray(chi)
    s27 = jnp.sqrt(27.0)
    return 2 * s27 / jnp.sqrt(chi) - 54 / chi * (jnp.log(s27 + jnp.sqrt(chi)) - jnp.log(s27))


def rub_coefficient(chi: ArrayLike = CHI) -> Float[Array, ""]:
    """C_mid of Eq. (20): 2(4^{3/2} − χ^{3/2}) / (3√27(4−χ) + 2(4^{3/2} − χ^{3/2})).

    **Arguments:**

    - `chi`: χ, the minor-penetration fraction (default 0.01, giving 0.204589).
    """
    chi = jnp.asarray(chi)
    num = 2 * (4**1.5 - chi**1.5)
    return num / (3 * jnp.sqrt(27.0) * (4 - chi) + num)


def stage_thresholds(
    k_h: ArrayLike, k_c: ArrayLike, chi: ArrayLike = CHI
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """(p1, p2) (m): p1 = χ k_c²/(27 k_h²), p2 = (2/√27 + 1)·4 k_c²/(27 k_h²), Eq. (20).

    **Arguments:**

    - `k_h`: the coating's Hertz stiffness (N/m^1.5).
    - `k_c`: the casing's structural stiffness (N/m).
    - `chi`: χ, the minor-penetration fraction.
    """
    scale = jnp.asarray(k_c) ** 2 / (27 * jnp.asarray(k_h) ** 2)
    return chi * scale, (2 / jnp.sqrt(27.0) + 1) * 4 * scale


CoatingShareMethod = Literal["robust", "closed_form"]


class ContactLaw(eqx.Module):
    """F_N(p) of Eq. (20), exact (`epsilon=None`) or smoothed, with every constant of the
    law derived once (`AbstractContact.law`), so that hot loops evaluate only p-dependent
    work. Call it on a penetration p (m) to get F_N (N)."""

    k_h: Array
    k_c: Array
    p1: Array
    p2: Array
    low_coefficient: Array  # C_low k_h
    mid_coefficient: Array  # C_mid k_c
    ratio: Array  # k_h / k_c
    # Smoothing widths (m) at p = 0, p1 and p2, the reciprocals of the inner two, and the
    # stage forces low(p1), mid(p2) that the telescoping sum subtracts; None when exact.
    widths: tuple[Array, Array, Array] | None
    inverse_widths: tuple[Array, Array] | None
    stage_offsets: tuple[Array, Array] | None
    share: CoatingShareMethod = eqx.field(static=True, default="robust")

    @classmethod
    def build(cls, k_h, k_c, chi=CHI, epsilon=None, share="robust") -> "ContactLaw":
        """The law for coating and casing stiffnesses k_h (N/m^1.5), k_c (N/m), χ, and
        smoothing width `epsilon` (m; None: exact)."""
        k_h, k_c, chi = jnp.asarray(k_h), jnp.asarray(k_c), jnp.asarray(chi)
        p1, p2 = stage_thresholds(k_h, k_c, chi)
        law = cls(
            k_h=k_h, k_c=k_c, p1=p1, p2=p2, low_coefficient=low_rub_coefficient(chi) * k_h,
            mid_coefficient=rub_coefficient(chi) * k_c, ratio=k_h / k_c, widths=None,
            inverse_widths=None, stage_offsets=None, share=share,
        )  # fmt: skip
        if epsilon is not None:
            # Widths at the inner boundaries never exceed half a stage, so that the stages
            # cannot overlap.
            epsilon = jnp.asarray(epsilon)
            eps1, eps2 = jnp.minimum(epsilon, p1 / 2), jnp.minimum(epsilon, (p2 - p1) / 2)
            law = eqx.tree_at(
                lambda c: (c.widths, c.inverse_widths, c.stage_offsets),
                law,
                ((epsilon, eps1, eps2), (1 / eps1, 1 / eps2), (law.low(p1), law.mid(p2))),
                is_leaf=lambda x: x is None,
            )
        return law

    def low(self, p):
        # p^{3/2} as p √p, with the √ kept off 0 so that the gradient at p = 0 is 0, not NaN.
        positive = p > 0
        root = jnp.sqrt(jnp.where(positive, p, 1.0))
        return jnp.where(positive, self.low_coefficient * p * root, 0.0)

    def mid(self, p):
        return self.mid_coefficient * p

    def high(self, p):
        # k_c k_h √δ_h / (k_c + k_h √δ_h) · p, with u = (k_h/k_c)√δ_h: k_c u/(1+u) p.
        # Only called for p ≥ p2, where q = (k_h/k_c)² p ≥ 0.2 > 4/27.
        ratio = self.ratio
        if self.share == "robust":
            u = _cubic_root_high(ratio * ratio * p)
        else:
            u = ratio * jnp.sqrt(coating_share_closed_form(p, self.k_h, self.k_c))
        return self.k_c * u / (1 + u) * p

    def __call__(self, penetration: ArrayLike) -> Float[Array, "..."]:
        p = jnp.asarray(penetration)
        if self.widths is None:
            return self._exact(p)
        return _smoothed_force(self, p)

    def unbranched(self, penetration: ArrayLike) -> Float[Array, "..."]:
        """`self(penetration)` to rounding (the law of every corner on every lane), without
        the branch around the corners at p1 and p2: for a force computed once after a solve
        (`max_normal_force`), where the branch saves no time and adds a dozen kernels for
        XLA to compile (BENCHMARKS.md, session 29)."""
        p = jnp.asarray(penetration)
        if self.widths is None:
            return self._exact(p)
        return _smoothed_force(self, p, branched=False)

    def _exact(self, p):
        p1, p2 = self.p1, self.p2
        # Each stage is evaluated on its own domain, so unused branches stay finite under grad.
        force = jnp.where(p < p1, self.low(jnp.clip(p, 0.0, p1)), self.mid(jnp.clip(p, p1, p2)))
        force = jnp.where(p < p2, force, self.high(jnp.maximum(p, p2)))
        return jnp.where(p < 0, 0.0, force)

    def _corners(self, rho):
        """The smoothed law's terms at ρ, the smoothed positive part of p: (low part, step at
        p1, mid part, step at p2, the high stage's argument)."""
        p1, p2 = self.p1, self.p2
        _, eps1, eps2 = self.widths
        inv_eps1, inv_eps2 = self.inverse_widths
        low_at_p1, mid_at_p2 = self.stage_offsets
        # Telescoping sum over the stages; each stage function is frozen outside its own
        # domain, so every term is a product of nonnegative nondecreasing functions of p.
        # Past a stage, its frozen value is the precomputed offset itself (not a recomputed
        # equal), so that the telescoping cancels exactly, derivatives included.
        low_part = self.low(_smooth_min(rho, p1, eps1, inv_eps1))
        low_part = jnp.where(rho - p1 >= eps1, low_at_p1, low_part)
        mid_arg = _smooth_max(_smooth_min(rho, p2, eps2, inv_eps2), p1, eps1, inv_eps1)
        mid_value = jnp.where(rho - p2 >= eps2, mid_at_p2, self.mid(mid_arg))
        return (
            low_part,
            _smooth_step((rho - p1) * inv_eps1),
            mid_value - low_at_p1,
            _smooth_step((rho - p2) * inv_eps2),
            _smooth_max(rho, p2, eps2, inv_eps2),
        )

    def _corners_where_needed(self, rho):
        """`_corners` to the bit, its rounded corners at p1 and p2 computed only when some
        lane of the batch (`eqxi.unvmap_any`) is near them. Elsewhere every term is exact: at ρ = 0
        (p ≤ −ε) both steps are 0; past the corner at p2 each stage is its frozen offset,
        both steps are 1 and the high stage's argument is ρ (`_corners`' own tests). The
        stages p1 and p2 are some 1e-15 and 1e-12 m at Table 1's values: a smooth RK4
        step's contact law takes about half the time (BENCHMARKS.md, session 22)."""
        p1, p2 = self.p1, self.p2
        _, eps1, eps2 = self.widths
        inv_eps1, inv_eps2 = self.inverse_widths
        low_at_p1, mid_at_p2 = self.stage_offsets
        beyond = ((rho - p1) * inv_eps1 >= 1) & ((rho - p2) * inv_eps2 >= 1)
        beyond = beyond & (rho - p1 >= eps1) & (rho - p2 >= eps2)
        at_rest = rho == 0

        def outside(law, rho):
            zero, one = jnp.zeros_like(rho), jnp.ones_like(rho)
            low_part = jnp.where(beyond, low_at_p1, zero)
            step = jnp.where(beyond, one, zero)
            # At rest `_corners` gives mid(p1) − low(p1) for the mid part, but its step is 0.
            mid_part = jnp.where(beyond, mid_at_p2 - low_at_p1, zero)
            return low_part, step, mid_part, step, jnp.where(beyond, rho, p2)

        near = eqxi.unvmap_any(~(beyond | at_rest))
        return jax.lax.cond(near, ContactLaw._corners, outside, self, rho)

    def _smooth_sum(self, low_part, step1, mid_part, step2, high_arg):
        _, mid_at_p2 = self.stage_offsets
        high_part = self.high(high_arg) - mid_at_p2
        return low_part + step1 * mid_part + step2 * high_part


# Eagerly, a branch is a program of its own, traced and compiled at every call (0.25 s, and
# 0.7 s for a slope): jitted, it is compiled once for its shapes. Inside a jit it is
# inlined, and the program is the same.
@functools.partial(jax.jit, static_argnames="branched")
def _smoothed_force(law, p, branched=True):
    """The smoothed law at p (`ContactLaw.__call__`; `ContactLaw.unbranched` without
    `branched`)."""
    # Smoothed positive part of p: contact begins at p = −ε and the onset is C³. This one
    # divides, so that the force is exactly 0 at p = −ε.
    rho = _smooth_max(p, 0.0, law.widths[0])
    if not branched:
        return law._smooth_sum(*law._corners(rho))
    # On CPU, where a branch is cheap, the corners at p1 and p2 only when a lane needs them.
    corners = jax.lax.platform_dependent(
        law, rho, cpu=ContactLaw._corners_where_needed, default=ContactLaw._corners
    )
    return law._smooth_sum(*corners)


def normal_force(
    penetration: ArrayLike,
    k_h: ArrayLike,
    k_c: ArrayLike,
    chi: ArrayLike = CHI,
    *,
    epsilon: ArrayLike | None = None,
    coating_share_method: CoatingShareMethod = "robust",
) -> Float[Array, "..."]:
    """Normal rub force F_N (N) at penetration p = δ − δ0 (m), Eq. (20).

    **Arguments:**

    - `penetration`: p (m), any shape.
    - `k_h`: the coating's Hertz stiffness (N/m^1.5).
    - `k_c`: the casing's structural stiffness (N/m).
    - `chi`: χ, the minor-penetration fraction.
    - `epsilon`: None for the exact piecewise law, jumps at p1 and p2 included; or a width
      (m) for the smoothed law: C², nondecreasing, zero for p ≤ −ε, and equal to the exact
      law wherever p is more than ε from every stage boundary.
    - `coating_share_method`: how the high-rub stage gets δ_h: `"robust"` (`coating_share`)
      or `"closed_form"` (Eq. 22–23).
    """
    if coating_share_method not in ("robust", "closed_form"):
        raise ValueError(
            f"coating_share_method={coating_share_method!r}: must be 'robust' or 'closed_form'"
        )
    return ContactLaw.build(k_h, k_c, chi, epsilon, coating_share_method)(penetration)


# C² smooth step S on [−1, 1] (smootherstep) and its integral R, a smooth positive part:
# R(x) = 0 for x ≤ −1, R(x) = x for x ≥ 1, R' = S ≥ 0.


def _smooth_step(x):
    t = jnp.clip((x + 1) / 2, 0.0, 1.0)
    return t**3 * (t * (6 * t - 15) + 10)


def _smooth_ramp(x):
    t = jnp.clip((x + 1) / 2, 0.0, 1.0)
    inner = 2 * t**4 * (t * (t - 3) + 2.5)
    return jnp.where(x >= 1, x, inner)


def _smooth_max(x, bound, width, inv_width=None):
    """max(x, bound) with its corner rounded over [bound − width, bound + width]."""
    z = (x - bound) / width if inv_width is None else (x - bound) * inv_width
    return jnp.where(z >= 1, x, bound + width * _smooth_ramp(z))


def _smooth_min(x, bound, width, inv_width):
    """min(x, bound) with its corner rounded over [bound − width, bound + width]."""
    z = (bound - x) * inv_width
    return jnp.where(z >= 1, x, bound - width * _smooth_ramp(z))


def friction_force(normal: ArrayLike, mu: ArrayLike) -> Float[Array, "..."]:
    """Coulomb friction F_T = μ F_N (N), Eq. (24).

    **Arguments:**

    - `normal`: F_N (N), any shape.
    - `mu`: the friction coefficient μ.
    """
    return jnp.asarray(mu) * normal


def relative_distance(dz: ArrayLike, dy: ArrayLike) -> Float[Array, "..."]:
    """δ = √(dz² + dy²) (m), with a zero (not NaN) gradient at δ = 0, Eq. (21)."""
    r2 = jnp.asarray(dz) ** 2 + jnp.asarray(dy) ** 2
    positive = r2 > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, r2, 1.0)), 0.0)


def contact_force_components(
    dz: ArrayLike, dy: ArrayLike, normal: ArrayLike, tangential: ArrayLike
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """(F_z, F_y) (N) on the disc, Eq. (25).

    **Arguments:**

    - `dz`, `dy`: z1 − z2 and y1 − y2 (m), any shape.
    - `normal`: F_N (N).
    - `tangential`: F_T (N).

    The casing receives (−F_z, −F_y). Both are zero, with finite gradients, at δ = 0.
    """
    per_delta = _per_unit_distance(dz, dy)
    return _components(dz, dy, per_delta(normal), per_delta(tangential))


def coulomb_components(
    dz: ArrayLike,
    dy: ArrayLike,
    normal_per_delta: ArrayLike,
    mu: ArrayLike,
    slip_sign: ArrayLike = 1.0,
) -> tuple[Float[Array, "..."], Float[Array, "..."]]:
    """`contact_force_components` with F_T = μ F_N sgn(v_s) (Eq. 24–25; `slip_sign` = 1 is
    the paper's law), from F_N/δ (N/m; `normal_force_per_distance`).

    Building both components from the one quotient matters for speed: XLA's CPU fusion
    re-evaluates an elementwise chain (the contact law) inside every consumer, but not past
    an expensive op like that division.
    """
    mu = jnp.asarray(mu) if isinstance(slip_sign, float) else jnp.asarray(mu) * slip_sign
    return _components(dz, dy, normal_per_delta, mu * normal_per_delta)


@jax.custom_jvp
def normal_force_per_distance(law, dz, dy, delta0):
    """(F_N, F_N/δ) (N, N/m) at the relative displacement (dz, dy) (m): the law `law` at
    p = δ − δ0, and its quotient by δ (0 at δ = 0).

    Its derivative is written out so that the tangent, like the value, ends in one
    division by δ: XLA's CPU fusion then evaluates the law's tangent chain once, not in
    every consumer (see `coulomb_components`).
    """
    # For XLA's fusion (BENCHMARKS.md): an unguarded root (the rule below is the derivative),
    # and at δ = 0 a division by inf (the guard's 0), so that no test follows into readers.
    delta = jnp.sqrt(jnp.asarray(dz) ** 2 + jnp.asarray(dy) ** 2)
    normal = law(delta - delta0)
    return normal, normal / jnp.where(delta > 0, delta, jnp.inf)


@normal_force_per_distance.defjvp
def _normal_force_per_distance_jvp(primals, tangents):
    law, dz, dy, delta0 = primals
    d_law, d_dz, d_dy, d_delta0 = tangents
    # `relative_distance` written out, so that its guard r2 > 0 serves the divisions too: a
    # second test, δ > 0, costs about 200 fused operations a tangent step (benchmarks.tangent).
    # At δ = 0 they divide by inf (the guard's 0), so that no select follows into readers.
    r2 = dz * dz + dy * dy
    positive = r2 > 0
    delta = jnp.where(positive, jnp.sqrt(jnp.where(positive, r2, 1.0)), 0.0)
    safe_delta = jnp.where(positive, delta, jnp.inf)
    d_delta = (dz * d_dz + dy * d_dy) / safe_delta
    normal, d_normal = jax.jvp(
        lambda law, p: law(p), (law, delta - delta0), (d_law, d_delta - d_delta0)
    )
    per_delta = normal / safe_delta
    # d(F/δ) = (dF − (F/δ) dδ)/δ: one division ends the tangent's chain.
    d_per_delta = (d_normal - per_delta * d_delta) / safe_delta
    return (normal, per_delta), (d_normal, d_per_delta)


def _per_unit_distance(dz, dy):
    delta = relative_distance(dz, dy)
    positive = delta > 0
    safe = jnp.where(positive, delta, 1.0)
    return lambda force: jnp.where(positive, force / safe, 0.0)


def _components(dz, dy, normal_per_delta, tangential_per_delta):
    f_z = tangential_per_delta * dy - normal_per_delta * dz
    f_y = -(normal_per_delta * dy + tangential_per_delta * dz)
    return f_z, f_y


class AbstractContact(eqx.Module):
    """A contact law F_N(p) of Eq. (20), as the vector field uses it.

    Subclasses implement `law`; `normal_force` is the same for every law.
    """

    @abc.abstractmethod
    def law(self, k_h: ArrayLike, k_c: ArrayLike, chi: ArrayLike) -> ContactLaw:
        """F_N as a function of p alone, its constants built once (outside hot loops), for
        coating and casing stiffnesses k_h (N/m^1.5), k_c (N/m) and χ."""

    def normal_force(self, penetration, k_h, k_c, chi) -> Float[Array, "..."]:
        """F_N (N) at penetration p (m)."""
        return self.law(k_h, k_c, chi)(penetration)


class ExactContact(AbstractContact):
    """The exact piecewise law of Eq. (20).

    **Fields:**

    - `coating_share_method`: how the high-rub stage gets δ_h: `"robust"` (default,
      `coating_share`) or `"closed_form"` (Eq. 22–23).
    """

    coating_share_method: CoatingShareMethod = eqx.field(static=True, default="robust")

    def law(self, k_h, k_c, chi):
        return ContactLaw.build(k_h, k_c, chi, share=self.coating_share_method)


DEFAULT_EPSILON = 1e-6
"""Default smoothing width ε (m) of `SmoothContact`."""


class SmoothContact(AbstractContact):
    """The smoothed law of Eq. (20), C² everywhere (see `rotorjax.equations.normal_force`).

    **Fields:**

    - `epsilon`: the smoothing width ε (m), > 0; default `DEFAULT_EPSILON` (1e-6).
    """

    epsilon: Float[Array, ""] = eqx.field(converter=as_float, default=DEFAULT_EPSILON)

    def __check_init__(self):
        epsilon = self.epsilon
        if not isinstance(epsilon, jax.core.Tracer) and not np.all(np.asarray(epsilon) > 0):
            raise ValueError(
                f"SmoothContact.epsilon = {self.epsilon} is not allowed: must be > 0 (m)"
            )

    def law(self, k_h, k_c, chi):
        return ContactLaw.build(k_h, k_c, chi, epsilon=self.epsilon)

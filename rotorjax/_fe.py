"""Geometrically nonlinear finite-element reference of the shaft (SPEC §3, the paper's Fig. 6).

A 2-D co-rotational Euler–Bernoulli beam, pinned at both ends and held axially, prestressed
by the compressive axial load N, with a prescribed midspan deflection δ. Each element's
chord carries the rigid rotation exactly; relative to the chord it is a linear Hermite beam.
The total potential energy is summed over elements with `jax.vmap`, its gradient is the
residual, and `optimistix.Newton` finds the equilibrium at each δ, one after another in a
`lax.scan`. The midspan force is the reaction ∂Π/∂w_mid, the load F of Eq. (18).

Prestress: the held, straight length of each element is its reference length L0 = l/n, and
the axial force is n_e = EA (L − L0)/L0 − N with L the chord length. Before bending the bar
carries the compression N (a stress-free length L0 (1 + N/EA) with stiffness EA/L0).
"""

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Float

from ._arrays import as_float
from ._params import RotorParams

Kinematics = Literal["corotational", "von_karman"]
KINEMATICS = ("corotational", "von_karman")


class ForceDisplacementCurve(eqx.Module):
    """A midspan force–displacement curve.

    **Fields:**

    - `displacement`: the midspan deflections δr (m), shape (n,).
    - `force`: the midspan forces F (N), shape (n,).

    `rotorjax.read_curve` reads one from CSV; `fe_curve` computes one with the FE model.
    """

    displacement: Float[Array, " n"]
    force: Float[Array, " n"]

    def __init__(self, displacement: Float[ArrayLike, " n"], force: Float[ArrayLike, " n"]):
        self.displacement = as_float(displacement)
        self.force = as_float(force)

    def __check_init__(self):
        d, f = self.displacement, self.force
        if d.ndim != 1 or f.shape != d.shape:
            raise ValueError(
                f"ForceDisplacementCurve: displacement has shape {d.shape} and force "
                f"{f.shape}: both must be 1-D and of the same length"
            )


def _check_inputs(displacement, n_elements, kinematics) -> None:
    if not isinstance(n_elements, int | np.integer) or n_elements < 2 or n_elements % 2:
        raise ValueError(
            f"n_elements = {n_elements!r} is not allowed: must be an even integer >= 2 "
            "(the midspan must be a node)"
        )
    if kinematics not in KINEMATICS:
        raise ValueError(
            f"kinematics = {kinematics!r} is not allowed: must be one of {', '.join(KINEMATICS)}"
        )
    if isinstance(displacement, jax.core.Tracer):
        return
    d = np.asarray(displacement, dtype=float)
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"displacement has shape {d.shape}: must be 1-D and non-empty (m)")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"displacement = {d.tolist()} is not allowed: must be finite (m)")
    if np.any(d < 0):
        raise ValueError(f"displacement = {d[d < 0].tolist()} is not allowed: must be >= 0 m")
    if np.any(np.diff(d) < 0):
        i = int(np.argmax(np.diff(d) < 0)) + 1
        raise ValueError(
            f"displacement[{i}] = {float(d[i])!r} m is not allowed: must be >= the previous "
            f"{float(d[i - 1])!r} m (the deflection is stepped up, each step seeded by the last)"
        )


class _Beam(eqx.Module):
    """The discretised shaft: section stiffnesses, lengths and the prestress, SI units."""

    EA: Float[Array, ""]  # N
    EI: Float[Array, ""]  # N·m²
    N: Float[Array, ""]  # compressive axial load, N
    l: Float[Array, ""]  # m
    n_elements: int = eqx.field(static=True)
    kinematics: str = eqx.field(static=True)

    @property
    def L0(self):
        return self.l / self.n_elements

    def element_energy(self, qi: Float[Array, "3"], qj: Float[Array, "3"]) -> Float[Array, ""]:
        """Strain energy plus prestress potential (J) of one element; q = (u, w, θ) per node."""
        L0 = self.L0
        du, dw = qj[0] - qi[0], qj[1] - qi[1]
        if self.kinematics == "corotational":
            # L − L0 without cancellation; the chord angle is exact.
            stretch = ((2 * L0 + du) * du + dw**2) / (jnp.sqrt((L0 + du) ** 2 + dw**2) + L0)
            chord = jnp.arctan2(dw, L0 + du)
        else:  # von Kármán: moderate rotations, the theory of the classic analytic solution
            stretch = du + dw**2 / (2 * L0)
            chord = dw / L0
        t1, t2 = qi[2] - chord, qj[2] - chord
        axial = 0.5 * self.EA / L0 * stretch**2 - self.N * stretch
        bending = 2 * self.EI / L0 * (t1**2 + t1 * t2 + t2**2)
        return axial + bending

    def energy(self, q: Float[Array, "nodes 3"]) -> Float[Array, ""]:
        """Total potential energy Π (J) of nodal displacements q (m, m, rad)."""
        return jnp.sum(jax.vmap(self.element_energy)(q[:-1], q[1:]))


def _dofs(n_elements: int):
    """Flat indices (node*3 + dof) of the free DOFs and of the midspan deflection."""
    mid = n_elements // 2
    fixed = [0, 1, 3 * n_elements, 3 * n_elements + 1, 3 * mid + 1]
    return np.setdiff1d(np.arange(3 * (n_elements + 1)), fixed), 3 * mid + 1


def _scales(beam: _Beam, free: np.ndarray) -> Float[Array, " n_free"]:
    """Translations are solved for in units of l, rotations in rad."""
    return jnp.where((free % 3) == 2, 1.0, beam.l)


def _diagonal(beam: _Beam, free: np.ndarray) -> Float[Array, " n_free"]:
    """Diagonal of the straight shaft's stiffness in y (N = 0, interior nodes): J."""
    L0 = beam.L0
    k = jnp.stack([2 * beam.EA / L0, 24 * beam.EI / L0**3, 8 * beam.EI / L0])
    return k[free % 3] * _scales(beam, free) ** 2


def _linear_shape(beam: _Beam, free: np.ndarray) -> Float[Array, " n_free"]:
    """y of the N = 0 beam under a central load, per unit midspan deflection (m⁻¹·m)."""
    node, dof = free // 3, free % 3
    xi = node / beam.n_elements
    side = jnp.where(xi <= 0.5, 1.0, -1.0)
    s = jnp.minimum(xi, 1 - xi)
    w = 3 * s - 4 * s**3  # δ (3ξ − 4ξ³) on the left half, mirrored
    theta = side * (3 - 12 * s**2) / beam.l
    return jnp.select([dof == 1, dof == 2], [w, theta], 0.0) / _scales(beam, free)


def _full(beam, free, mid_dof, y, delta):
    q = jnp.zeros(3 * (beam.n_elements + 1)).at[free].set(y * _scales(beam, free))
    return q.at[mid_dof].set(delta).reshape(-1, 3)


def _gradient(y, beam, free, mid_dof, delta):
    """∂Π/∂y (J): zero at equilibrium with the midspan held at δ."""
    return jax.grad(lambda y_: beam.energy(_full(beam, free, mid_dof, y_, delta)))(y)


def _residual(y, args):
    """∂Π/∂y over the straight shaft's stiffness diagonal: a displacement in units of y.

    Newton's path does not depend on this row scaling, but its tolerances do: rounding in
    ∂Π/∂y grows as n³ (the 12EI/L0³ terms), its ratio to the diagonal does not.
    """
    beam, free, mid_dof, delta, diagonal = args
    return _gradient(y, beam, free, mid_dof, delta) / diagonal


def _curve(params: RotorParams, displacement, n_elements, kinematics, rtol, atol, max_steps):
    beam = _Beam(params.E * params.A, params.E * params.I, params.N, params.l, n_elements,
                 kinematics)  # fmt: skip
    free, mid_dof = _dofs(n_elements)
    solver = optx.Newton(rtol=rtol, atol=atol)

    def force(y, delta):
        q = _full(beam, free, mid_dof, y, delta).reshape(-1)
        return jax.grad(lambda q_: beam.energy(q_.reshape(-1, 3)))(q)[mid_dof]

    zero = jnp.zeros(free.size)
    y_unit = _linear_shape(beam, free)
    diagonal = _diagonal(beam, free)
    is_axial = jnp.asarray((free % 3) == 0)

    def step(carry, delta):
        y_prev, delta_prev = carry
        # Seed: the previous shape scaled (axial displacements go as δ²), or the linear beam's.
        ratio = delta / jnp.where(delta_prev > 0, delta_prev, 1.0)
        scaled = jnp.where(is_axial, ratio**2, ratio) * y_prev
        y0 = jnp.where(delta_prev > 0, scaled, delta * y_unit)
        sol = optx.root_find(
            _residual, solver, y0, (beam, free, mid_dof, delta, diagonal), max_steps=max_steps
        )
        return (sol.value, delta), force(sol.value, delta)

    _, forces = jax.lax.scan(step, (zero, jnp.zeros(())), displacement)
    return forces


_curve_jit = eqx.filter_jit(_curve)


def fe_force_displacement(
    params: RotorParams,
    displacement: Float[ArrayLike, " n"],
    *,
    n_elements: int = 32,
    kinematics: Kinematics = "corotational",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 64,
) -> Float[Array, " n"]:
    """Midspan force F (N) of the FE shaft at each midspan deflection δr (m).

    **Arguments:**

    - `params`: the model (`RotorParams`): the shaft's E, r, l and the compressive axial
      load N = `params.N`.
    - `displacement`: the deflections δr (m), shape (n,), finite, >= 0 and non-decreasing:
      they are stepped up in a `lax.scan`, each `optimistix.Newton` solve seeded by the last.
    - `n_elements`: the mesh, even (so that the midspan is a node).
    - `kinematics`: `"corotational"` (exact in the rotations) or `"von_karman"` (the
      moderate-rotation theory of the classic semi-analytic solution, for checks).
    - `rtol`, `atol`: Newton's tolerances on the unknowns (translations in units of l,
      rotations in rad) and on the residual ∂Π/∂y divided by the straight shaft's stiffness
      diagonal (the same units).
    - `max_steps`: Newton steps per deflection; a step that does not converge raises an
      error.

    **Returns:** F (N), shape (n,): the reaction ∂Π/∂w_mid, the static force of Eq. (18).

    The shaft is pinned and held axially at both ends. One compile per mesh, kinematics,
    `max_steps` and number of points; new parameter values and tolerances reuse it.
    """
    _check_inputs(displacement, n_elements, kinematics)
    return _curve_jit(
        params,
        as_float(displacement),
        int(n_elements),
        kinematics,
        as_float(rtol),  # arrays, so that new tolerances never recompile
        as_float(atol),
        max_steps,
    )


def fe_curve(
    params: RotorParams, displacement: Float[ArrayLike, " n"], **kwargs
) -> ForceDisplacementCurve:
    """`fe_force_displacement` as a `ForceDisplacementCurve` (δr in m, F in N).

    **Arguments:**

    - `params`: the model (`RotorParams`).
    - `displacement`: the deflections δr (m), shape (n,), >= 0 and non-decreasing.
    - `**kwargs`: `fe_force_displacement`'s keyword arguments.
    """
    force = fe_force_displacement(params, displacement, **kwargs)
    return ForceDisplacementCurve(as_float(displacement), force)


@eqx.filter_jit
def _linear_stiffness(params: RotorParams, n_elements: int) -> Float[Array, ""]:
    beam = _Beam(params.E * params.A, params.E * params.I, params.N, params.l, n_elements,
                 "corotational")  # fmt: skip
    q0 = jnp.zeros(3 * (n_elements + 1))
    H = jax.hessian(lambda q: beam.energy(q.reshape(-1, 3)))(q0)
    free, mid = _dofs(n_elements)
    K_ff, K_fm = H[np.ix_(free, free)], H[free, mid]
    return H[mid, mid] - K_fm @ jnp.linalg.solve(K_ff, K_fm)


def fe_linear_stiffness(params: RotorParams, *, n_elements: int = 32) -> Float[Array, ""]:
    """Small-deflection midspan stiffness dF/dδr at δr = 0 (N/m) of the prestressed FE shaft.

    **Arguments:**

    - `params`: the model (`RotorParams`): E, r, l and the axial load N.
    - `n_elements`: the mesh, even.

    The Schur complement of the energy's Hessian at the straight state: 48EI/l³ exactly at
    N = 0; with N > 0 it tends to the beam-column value as the mesh is refined.
    """
    _check_inputs(np.zeros(1), n_elements, "corotational")
    return _linear_stiffness(params, int(n_elements))

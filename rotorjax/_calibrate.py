"""Calibration of Eq. (18) to a force–displacement curve (the paper's Fig. 6).

`read_curve` reads a measured or computed curve from CSV; `calibrate` fits chosen
quantities of Eq. (18), F = k_eq δr + α δr³, to it by least squares on the relative
residuals F_model/F_ref − 1, so that the large forces at large δr do not dominate.
"""

import csv
import math
import os
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int

from ._arrays import as_float
from ._fe import ForceDisplacementCurve
from ._params import RotorParams
from ._shaft import buckling_load, restoring_force

# --- reading a curve ---------------------------------------------------------------------

#: Accepted column names, compared in lower case with spaces, "_", "(", ")", "[", "]" removed,
#: so "displacement_m", "Displacement (m)" and "displacement" all name the displacement.
DISPLACEMENT_NAMES = ("displacement_m", "displacement", "delta_r_m", "delta_r", "deflection_m",
                      "deflection")  # fmt: skip
FORCE_NAMES = ("force_N", "force", "F_N", "F", "load_N", "load")
MIN_POINTS = 3


def _key(name: str) -> str:
    return re.sub(r"[\s_()\[\]]", "", name.strip().lower())


def _column(header, names, what, path, line):
    keys = {_key(n) for n in names}
    hits = [i for i, cell in enumerate(header) if _key(cell) in keys]
    if not hits:
        raise ValueError(
            f"{path}, line {line}: the header {header} has no {what} column: name it one of "
            f"{', '.join(names)} ({'m' if what == 'displacement' else 'N'}; other units are "
            "not accepted)"
        )
    if len(hits) > 1:
        raise ValueError(
            f"{path}, line {line}: the header {header} has {len(hits)} {what} columns "
            f"({', '.join(header[i] for i in hits)}): keep one"
        )
    return hits[0]


def read_curve(path: str | os.PathLike) -> ForceDisplacementCurve:
    """Read a force–displacement curve from a CSV file.

    **Arguments:**

    - `path`: the CSV file.

    **Returns:** a `ForceDisplacementCurve` (δr in m, F in N), shape (n,) each.

    The first line that is neither blank nor a `#` comment is the header. It must name a
    displacement column (δr in m: `displacement_m`, `displacement`, `delta_r`, `deflection`,
    case, spaces, `_` and brackets ignored, so `Displacement (m)` works too) and a force
    column (F in N: `force_N`, `force`, `F`, `load`); other columns are ignored. Each later
    line is one point: both cells numbers, finite, displacement >= 0 and increasing; at
    least 3 points. Anything else raises ValueError naming the file and the line.
    """
    path = os.fspath(path)
    displacement, force, lines = [], [], []
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.reader(f)
        header = None
        for row in reader:
            line = reader.line_num
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [cell.strip() for cell in row]
                i_d = _column(header, DISPLACEMENT_NAMES, "displacement", path, line)
                i_f = _column(header, FORCE_NAMES, "force", path, line)
                continue
            if len(row) <= max(i_d, i_f):
                raise ValueError(
                    f"{path}, line {line}: {len(row)} cell(s) {row}: the header has "
                    f"displacement in column {i_d + 1} and force in column {i_f + 1}"
                )
            values = []
            for what, i, unit in (("displacement", i_d, "m"), ("force", i_f, "N")):
                cell = row[i].strip()
                try:
                    value = float(cell)
                except ValueError:
                    raise ValueError(
                        f"{path}, line {line}: {what} = {cell!r} is not a number ({unit})"
                    ) from None
                if not math.isfinite(value):
                    raise ValueError(
                        f"{path}, line {line}: {what} = {cell!r} is not allowed: must be "
                        f"finite ({unit})"
                    )
                values.append(value)
            d, F = values
            if d < 0:
                raise ValueError(
                    f"{path}, line {line}: displacement = {d!r} m is not allowed: must be >= 0"
                )
            if displacement and d <= displacement[-1]:
                raise ValueError(
                    f"{path}, line {line}: displacement = {d!r} m is not allowed: must be "
                    f"greater than the previous point's {displacement[-1]!r} m (line {lines[-1]})"
                )
            displacement.append(d)
            force.append(F)
            lines.append(line)
    if header is None:
        raise ValueError(f"{path}: no header line (the file is empty or all comments)")
    if len(displacement) < MIN_POINTS:
        where = f"lines {lines[0]}–{lines[-1]}" if lines else f"none after the header, line {line}"
        raise ValueError(
            f"{path}: {len(displacement)} data point(s) ({where}): need at least {MIN_POINTS}"
        )
    return ForceDisplacementCurve(np.asarray(displacement), np.asarray(force))


# --- fitting -----------------------------------------------------------------------------

#: What `calibrate` can fit, and the `RotorParams` field behind each name.
FITTABLE = {"k_eq": "k_eq_factor", "alpha": "alpha_factor", "E": "E", "r": "r", "l": "l"}
_UNITS = {"k_eq": "N/m", "alpha": "N/m³", "E": "Pa", "r": "m", "l": "m"}
_GEOMETRY = ("E", "r", "l")


class CalibrationReport(eqx.Module):
    """How a calibration went. Relative errors are F_model/F_ref − 1 over the points δr > 0.

    **Fields:**

    - `fit`: the fitted quantities (`"k_eq"`, `"alpha"`, `"E"`, `"r"`, `"l"`).
    - `method`: the optimizer's class name, or `"optax (<steps> steps)"`.
    - `initial`, `fitted`: the fitted quantities before and after, in the order of `fit`,
      shape (k,), in their own units (k_eq in N/m and α in N/m³, both including their
      factors; E in Pa; r, l in m).
    - `k_eq`, `alpha`: k_eq (N/m) and α (N/m³) before and after, shape (2,).
    - `max_error_before`, `max_error_after`: the largest |relative error|.
    - `displacement_at_max_before`, `displacement_at_max_after`: where it is (m).
    - `rms_error_before`, `rms_error_after`: the root mean square relative error.
    - `iterations`: solver steps (optax: the steps run).
    - `converged`: the solver's own verdict (optax: final gradient max-norm < `gtol`).
    """

    fit: tuple[str, ...] = eqx.field(static=True)
    method: str = eqx.field(static=True)
    initial: Float[Array, " k"]
    fitted: Float[Array, " k"]
    k_eq: Float[Array, "2"]  # before, after (N/m)
    alpha: Float[Array, "2"]  # before, after (N/m³)
    max_error_before: Float[Array, ""]
    displacement_at_max_before: Float[Array, ""]
    rms_error_before: Float[Array, ""]
    max_error_after: Float[Array, ""]
    displacement_at_max_after: Float[Array, ""]
    rms_error_after: Float[Array, ""]
    iterations: Int[Array, ""]
    converged: Bool[Array, ""]

    def summary(self) -> dict:
        """The report as plain Python numbers (for JSON)."""
        out = {"fit": list(self.fit), "method": self.method}
        out["initial"] = dict(zip(self.fit, np.asarray(self.initial).tolist(), strict=True))
        out["fitted"] = dict(zip(self.fit, np.asarray(self.fitted).tolist(), strict=True))
        out["units"] = {name: _UNITS[name] for name in self.fit}
        for name in ("k_eq", "alpha"):
            before, after = np.asarray(getattr(self, name)).tolist()
            out[f"{name}_before"], out[f"{name}_after"] = before, after
        for name in ("max_error", "displacement_at_max", "rms_error"):
            for when in ("before", "after"):
                out[f"{name}_{when}"] = float(getattr(self, f"{name}_{when}"))
        out["iterations"] = int(self.iterations)
        out["converged"] = bool(self.converged)
        return out


def _values(params: RotorParams, fit) -> Float[Array, " k"]:
    """The fitted quantities' current values, in the order of `fit`."""
    named = {"k_eq": params.k_eq, "alpha": params.alpha}
    return jnp.stack([named[n] if n in named else getattr(params, n) for n in fit])


def _apply(params: RotorParams, fit, log_scale, N) -> RotorParams:
    """Multiply each fitted field by exp(log_scale); N (newtons) stays fixed."""
    fields = [FITTABLE[n] for n in fit]
    new = [getattr(params, f) * jnp.exp(s) for f, s in zip(fields, log_scale, strict=True)]
    params = eqx.tree_at(lambda p: [getattr(p, f) for f in fields], params, new)
    if any(n in _GEOMETRY for n in fit):
        beta = N / buckling_load(params.E, params.r, params.l)
        params = eqx.tree_at(lambda p: p.beta, params, beta)
    return params


def _relative_errors(params, curve, mask):
    model = restoring_force(curve.displacement, params.k_eq, params.alpha)
    ref = jnp.where(mask, curve.force, 1.0)
    return jnp.where(mask, model / ref - 1, 0.0)


def _stats(errors, curve, mask):
    size = jnp.abs(errors)
    i = jnp.argmax(size)
    rms = jnp.sqrt(jnp.sum(errors**2) / jnp.sum(mask))
    return size[i], curve.displacement[i], rms


@eqx.filter_jit
def _fit(curve, params, fit, optimizer, steps, max_steps, gtol):
    mask = curve.displacement > 0
    N = params.N
    y0 = jnp.zeros(len(fit))

    def residuals(y, _):
        return _relative_errors(_apply(params, fit, y, N), curve, mask)

    if isinstance(optimizer, optax.GradientTransformation):

        def loss(y):
            return 0.5 * jnp.sum(residuals(y, None) ** 2) / jnp.sum(mask)

        def step(carry, _):
            y, state = carry
            grad = jax.grad(loss)(y)
            updates, state = optimizer.update(grad, state, y)
            return (optax.apply_updates(y, updates), state), None

        (y, _), _ = jax.lax.scan(step, (y0, optimizer.init(y0)), None, length=steps)
        iterations = jnp.asarray(steps)
        converged = jnp.max(jnp.abs(jax.grad(loss)(y))) < gtol
    else:
        sol = optx.least_squares(residuals, optimizer, y0, max_steps=max_steps, throw=False)
        y = sol.value
        iterations = sol.stats["num_steps"]
        converged = sol.result == optx.RESULTS.successful
    fitted = _apply(params, fit, y, N)
    before = _stats(_relative_errors(params, curve, mask), curve, mask)
    after = _stats(_relative_errors(fitted, curve, mask), curve, mask)
    return fitted, dict(
        initial=_values(params, fit),
        fitted=_values(fitted, fit),
        k_eq=jnp.stack([params.k_eq, fitted.k_eq]),
        alpha=jnp.stack([params.alpha, fitted.alpha]),
        max_error_before=before[0],
        displacement_at_max_before=before[1],
        rms_error_before=before[2],
        max_error_after=after[0],
        displacement_at_max_after=after[1],
        rms_error_after=after[2],
        iterations=iterations,
        converged=converged,
    )


def _check_fit(fit) -> tuple[str, ...]:
    if isinstance(fit, str):
        fit = (fit,)
    fit = tuple(fit)
    unknown = [n for n in fit if n not in FITTABLE]
    if unknown:
        raise ValueError(
            f"fit = {fit!r}: {', '.join(map(repr, unknown))} cannot be fitted: choose from "
            f"{', '.join(FITTABLE)}"
        )
    if not fit:
        raise ValueError(f"fit = {fit!r} is empty: choose at least one of {', '.join(FITTABLE)}")
    if len(set(fit)) < len(fit):
        raise ValueError(f"fit = {fit!r} names a quantity twice")
    return fit


def _check_curve(curve: ForceDisplacementCurve, n_fit: int) -> None:
    d, F = np.asarray(curve.displacement), np.asarray(curve.force)
    if not (np.all(np.isfinite(d)) and np.all(np.isfinite(F))):
        raise ValueError("the curve has non-finite displacement or force values")
    if np.any(d < 0) or np.any(np.diff(d) <= 0):
        raise ValueError("the curve's displacement must be >= 0 and increasing (m)")
    bad = np.flatnonzero((d > 0) & (F <= 0))
    if bad.size:
        raise ValueError(
            f"curve point {bad[0]}: force = {F[bad[0]]!r} N at displacement {d[bad[0]]!r} m "
            "is not allowed: must be > 0 for a relative error"
        )
    if np.sum(d > 0) < max(n_fit, 2):
        raise ValueError(
            f"the curve has {int(np.sum(d > 0))} point(s) with displacement > 0: fitting "
            f"{n_fit} quantities needs at least {max(n_fit, 2)}"
        )


def calibrate(
    curve: ForceDisplacementCurve,
    params: RotorParams,
    fit: str | tuple[str, ...] = ("k_eq", "alpha"),
    optimizer: optx.AbstractLeastSquaresSolver
    | optx.AbstractMinimiser
    | optax.GradientTransformation
    | None = None,
    *,
    steps: int = 2000,
    max_steps: int = 256,
    gtol: float = 1e-8,
) -> tuple[RotorParams, CalibrationReport]:
    """Fit quantities of Eq. (18), F = k_eq δr + α δr³, to `curve` (δr in m, F in N).

    **Arguments:**

    - `curve`: the reference `ForceDisplacementCurve`, e.g. from `read_curve` or `fe_curve`.
    - `params`: the starting model (`RotorParams`).
    - `fit`: what may change: `"k_eq"` and `"alpha"` (through `k_eq_factor` and
      `alpha_factor`), or the shaft's `"E"`, `"r"`, `"l"` (Eq. 16 then moves both k_eq and
      α; the axial load N in newtons is held, so β follows P0).
    - `optimizer`: an optimistix least-squares solver or minimiser (default
      `optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10)`), or an optax
      `GradientTransformation` (e.g. `optax.adam(1e-2)`), run in a `lax.scan` on half
      the mean squared residual.
    - `steps`: optax steps run.
    - `max_steps`: optimistix steps at most.
    - `gtol`: an optax run counts as converged when the final gradient's max-norm (per
      unit log-scale) is below this.

    **Returns:** (the fitted `RotorParams`, a `CalibrationReport`).

    Each quantity is fitted as value0·exp(s), s starting at 0: values stay positive and
    equally scaled. The residuals are F_model/F_ref − 1 at the points with δr > 0 (a point
    at δr = 0 says nothing). Errors in `fit`, the curve or the optimizer are raised before
    any compute.
    """
    fit = _check_fit(fit)
    if not isinstance(curve, ForceDisplacementCurve):
        raise TypeError(f"curve is a {type(curve).__name__}: give a ForceDisplacementCurve")
    if optimizer is None:
        optimizer = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10)
    if not isinstance(
        optimizer,
        optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser | optax.GradientTransformation,
    ):
        raise TypeError(
            f"optimizer is a {type(optimizer).__name__}: give an optimistix least-squares "
            "solver or minimiser, or an optax GradientTransformation"
        )
    for name, value in (("steps", steps), ("max_steps", max_steps)):
        if not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name} = {value!r} is not allowed: must be an integer >= 1")
    _check_curve(curve, len(fit))
    gtol = as_float(gtol)  # an array, so that a new value never recompiles
    fitted, report = _fit(curve, params, fit, optimizer, int(steps), int(max_steps), gtol)
    method = type(optimizer).__name__
    if isinstance(optimizer, optax.GradientTransformation):
        method = f"optax ({steps} steps)"
    # Rebuilding from concrete values runs RotorParams' validation (e.g. β < 1 after E, l).
    fitted = fitted.replace()
    return fitted, CalibrationReport(fit=fit, method=method, **report)


def relative_error(params: RotorParams, curve: ForceDisplacementCurve) -> Float[Array, " n"]:
    """Eq. (18)'s F_model/F_ref − 1 at each point of `curve` (0 where δr = 0).

    **Arguments:**

    - `params`: the model (`RotorParams`), whose k_eq and α are used.
    - `curve`: the reference `ForceDisplacementCurve`, shape (n,).

    **Returns:** the relative errors, shape (n,).
    """
    return _relative_errors(params, curve, curve.displacement > 0)

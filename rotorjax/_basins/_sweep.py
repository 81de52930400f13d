"""Basins along a parameter: `basin_fractions` (attractors matched across values) and
`hysteresis` (run-up and run-down, the end state carried over)."""

import inspect
import numbers
from collections.abc import Sequence

import equinox as eqx
import jax
import numpy as np
import xarray as xr
from jaxtyping import ArrayLike, Float

from .._batching import map_in_chunks, point_function, runs_in_lockstep
from .._bifurcation import solver_attrs
from .._grid import SPECIAL_AXES, check_axes
from .._limits import limit_attrs
from .._params import NUMERIC_FIELDS, RotorParams, with_field
from .._solver import solver_config
from .._variables import AXIS_UNITS
from .._vector_field import STATE_NAMES
from ._attractors import (
    FAILED,
    UNSETTLED,
    _check_inputs,
    _check_tolerance,
    _Settings,
    basin_point_features,
    basins,
    start_violations,
)
from ._attractors import _dataset as _basins_dataset

#: The settings of `basins` and their defaults (keyword-only arguments).
_BASINS_DEFAULTS = {
    name: p.default
    for name, p in inspect.signature(basins).parameters.items()
    if p.kind is p.KEYWORD_ONLY
}
#: The discrete features that must be equal for two attractors to match.
DISCRETE = ("motion", "period", "rub_form", "whirl")
#: The continuous features of an attractor, NaN where it is absent.
CONTINUOUS = ("whirl_frequency_ratio", "mean_radius", "max_penetration", "max_deflection")
DIRECTIONS = ("up", "down")
#: The `hysteresis_labels` label of a settled state that matches no attractor.
UNMATCHED = -3


def _prepare(params, param, values, omega, settings):
    """Check everything before any compute; returns (values, the fixed omega or None, cfg,
    `_Settings`, frequency_atol, radius_rtol, chunk_size)."""
    allowed = SPECIAL_AXES + NUMERIC_FIELDS
    if param not in allowed:
        raise ValueError(f"param = {param!r} is not allowed: must be one of {', '.join(allowed)}")
    if param == "omega":
        if omega is not None:
            raise ValueError("omega is the swept parameter: give its values, not omega = ...")
        axes = {"omega": values}
    else:
        if omega is None:
            raise ValueError(f"sweeping {param!r} needs a fixed omega (rad/s): omega is required")
        axes = {"omega": [omega], param: values}
    s = {**_BASINS_DEFAULTS, **settings}
    chunk_size = s.pop("chunk_size")
    frequency_atol = _check_tolerance("frequency_atol", s.pop("frequency_atol"))
    radius_rtol = _check_tolerance("radius_rtol", s.pop("radius_rtol"))
    lyapunov, n_lyapunov = bool(s.pop("lyapunov")), s.pop("n_lyapunov")
    if isinstance(n_lyapunov, bool) or not isinstance(n_lyapunov, numbers.Integral) or (
        n_lyapunov < 1
    ):  # fmt: skip
        raise ValueError(f"n_lyapunov = {n_lyapunov!r} is not allowed: must be an integer >= 1")
    cfg = solver_config(**s).resolved()
    if cfg.n_record < 2:
        raise ValueError(f"n_record = {cfg.n_record} is not allowed: must be >= 2 (two halves)")
    checked = check_axes(params, axes, rk4_steps=cfg.rk4_steps_to_check(lyapunov))
    fixed = None if param == "omega" else float(checked["omega"][0])
    settings_ = _Settings(cfg=cfg, lyapunov=lyapunov, n_lyapunov=int(n_lyapunov))
    return checked[param], fixed, cfg, settings_, frequency_atol, radius_rtol, chunk_size


def _at(params, omega, param, value):
    """(params, omega) at `value` of `param`; traceable."""
    if param == "omega":
        return params, value
    return with_field(params, param, value), omega


def _sweep_point(shared, batched, *, param):
    """One (value, start) pair: `basins`' own per-start reduction at that value."""
    params, omega, settings = shared
    value, y0 = batched
    params, omega = _at(params, omega, param, value)
    return basin_point_features(params, omega, y0, settings)


# --- matching --------------------------------------------------------------------------------


def feature_distance(
    ratio_a: Float[ArrayLike, "*batch"],
    radius_a: Float[ArrayLike, "*batch"],
    ratio_b: Float[ArrayLike, "*batch"],
    radius_b: Float[ArrayLike, "*batch"],
) -> Float[np.ndarray, "*batch"]:
    """The distance of the matching rule between attractors a and b, from their whirl
    frequency ratios `ratio_a`, `ratio_b` (multiples of ω) and mean radii `radius_a`,
    `radius_b` (m): hypot(Δ ratio / max(1, |ratio_a|, |ratio_b|), Δ ln mean radius), two
    relative changes (NumPy, broadcast)."""
    scale = np.maximum(1.0, np.maximum(np.abs(ratio_a), np.abs(ratio_b)))
    with np.errstate(divide="ignore", invalid="ignore"):
        log_radius = np.log(np.abs(radius_a) / np.abs(radius_b))
    return np.hypot((np.asarray(ratio_a) - ratio_b) / scale, log_radius)


def match_attractors(
    per_value: Sequence[xr.Dataset], order: Sequence[int], tolerance: float
) -> list[dict[int, int]]:
    """Global ids for the attractors of each `basins` dataset in `per_value` (its
    `attractor`, `motion`, `period`, `rub_form`, `whirl`, `whirl_frequency_ratio` and
    `mean_radius` are used).

    Values are visited in `order`; every attractor (label >= 0) is matched to an attractor
    seen at an earlier visited value, compared with its features where it was last seen:
    the discrete features `DISCRETE` equal and `feature_distance` <= `tolerance`. Pairs are
    taken greedily by increasing distance, each global id at most once per value; the
    unmatched get new ids, counted from 0 in order of first appearance (then local label).

    **Returns:** a list (one per dataset) of dicts local label -> global id.
    """
    seen = []  # per global id: (discrete tuple, ratio, radius) where it was last seen
    mapping = [dict() for _ in per_value]
    for k in order:
        ds = per_value[k]
        local = [int(a) for a in ds.attractor.values if a >= 0]
        feats = {a: (tuple(int(ds[f].sel(attractor=a)) for f in DISCRETE),
                     float(ds.whirl_frequency_ratio.sel(attractor=a)),
                     float(ds.mean_radius.sel(attractor=a))) for a in local}  # fmt: skip
        pairs = []
        for a in local:
            for g, (discrete, ratio, radius) in enumerate(seen):
                if discrete == feats[a][0]:
                    d = feature_distance(feats[a][1], feats[a][2], ratio, radius)
                    if d <= tolerance:
                        pairs.append((float(d), a, g))
        for _, a, g in sorted(pairs):
            if a not in mapping[k] and g not in mapping[k].values():
                mapping[k][a] = g
        for a in local:
            if a not in mapping[k]:
                mapping[k][a] = len(seen)
                seen.append(None)
            seen[mapping[k][a]] = feats[a]
    return mapping


def basin_fractions(
    params: RotorParams,
    param: str,
    values: Float[ArrayLike, " n_values"],
    initial_states: Float[ArrayLike, "n 8"],
    *,
    omega: float | None = None,
    match_tolerance: float = 0.25,
    **basins_settings,
) -> xr.Dataset:
    """The share of each attractor of `basins` along `values` of `param`, attractors matched
    across values so that a label keeps its identity along the sweep.

    **Arguments:**

    - `params`: the model (`RotorParams`), one point.
    - `param`: `"omega"` (rad/s), `"E_coating"` (Pa, E1 = E2) or a numeric `RotorParams`
      field, in its units.
    - `values`: the values, 1-D, finite (validated as a `rotorjax.grid` axis).
    - `initial_states`: the starts, shape (n, 8) (m, m/s), the same at every value.
    - `omega`: the fixed speed (rad/s); required unless `param` is `"omega"`.
    - `match_tolerance`: the largest `feature_distance` of a match, >= 0 (0.25: about a
      25 % change of whirl frequency ratio or mean radius between compared values).
    - `**basins_settings`: the settings of `basins` (`n_transient`, `n_record`,
      `samples_per_rev`, `lyapunov`, `frequency_atol`, `radius_rtol`, `chunk_size`, solver
      settings), with its defaults.

    **Returns:** an `xarray.Dataset` with coordinates `param` (the values, in the given
    order), `attractor` (global ids 0, 1, …) with `attractor_name` (its name where it
    first appears), `start` and `state`:

    - (param, attractor): `fraction`, `fraction_stderr`, `count` (0 where absent), `name`
      ("" where absent), `motion`, `period`, `rub_form`, `whirl` (−1 where absent),
      `whirl_frequency_ratio`, `mean_radius` (m), `max_penetration` (m),
      `max_deflection` (m) (NaN where absent), `poincare` (param × attractor × revolution
      × state, NaN where absent), and the validity flags `violations` (the members' masks
      or-ed, as `basins`; 0 where absent) and `valid`;
    - (param,): `unsettled_fraction`, `failed_fraction` and their `_stderr`; with
      `fraction`, they sum to 1 at every value;
    - (param, start): `label` (the global id, −1 unsettled, −2 failed), `settled`, `status`;
    - attributes: `param`, `omega` (NaN when swept), the solver settings, `lyapunov`,
      `n_lyapunov`, the tolerances and `match_tolerance`.

    At each value the starts are grouped exactly as `basins` does. The matching rule
    (`match_attractors`): in increasing order of the values, an attractor takes the id of
    an attractor seen at an earlier value (its features where last seen) with equal motion,
    period, rub form and whirl direction and `feature_distance` <= `match_tolerance`,
    nearest first; otherwise a new id. All values × starts run as one vmapped batch
    through `basins`' chunked runner (one compiled program; new values of the same count
    never recompile).
    """
    match_tolerance = _check_tolerance("match_tolerance", match_tolerance)
    values_np, fixed, cfg, settings, fa, rr, chunk_size = _prepare(
        params, param, values, omega, basins_settings
    )
    omega_check = values_np[0] if fixed is None else fixed
    _, states = _check_inputs(omega_check, initial_states, chunk_size)
    n_values, n_starts = values_np.size, states.shape[0]
    shared = (params, None if fixed is None else jax.device_put(np.float64(fixed)), settings)
    batched = (np.repeat(values_np, n_starts), np.tile(states, (n_values, 1)))
    point = point_function(_sweep_point, param=param)
    out = map_in_chunks(
        point, shared, batched, chunk_size=chunk_size, lockstep=runs_in_lockstep(cfg)
    )
    out = {k: v.reshape(n_values, n_starts, *v.shape[1:]) for k, v in out.items()}
    out["violations"] = start_violations(out, params, at={param: values_np[:, None]})
    per_value = [
        _basins_dataset({k: v[i] for k, v in out.items()}, states,
                        float(values_np[i] if fixed is None else fixed), cfg, settings, fa, rr)
        for i in range(n_values)
    ]  # fmt: skip
    mapping = match_attractors(per_value, np.argsort(values_np, kind="stable"), match_tolerance)
    ds = _fractions_dataset(per_value, mapping, param, values_np, states)
    ds.attrs.update(
        param=param, omega=float("nan") if fixed is None else fixed, **solver_attrs(cfg),
        lyapunov=str(settings.lyapunov), n_lyapunov=settings.n_lyapunov, frequency_atol=fa,
        radius_rtol=rr, match_tolerance=match_tolerance, **limit_attrs(params),
    )  # fmt: skip
    return ds


def _fractions_dataset(per_value, mapping, param, values, states) -> xr.Dataset:
    n_values, n_starts = len(per_value), states.shape[0]
    n_global = max([max(m.values(), default=-1) for m in mapping], default=-1) + 1
    n_rev = per_value[0].sizes["revolution"]
    vg = (n_values, n_global)
    arrays = {"fraction": np.zeros(vg), "fraction_stderr": np.zeros(vg),
              "count": np.zeros(vg, dtype=int), "name": np.full(vg, "", dtype=object),
              **{f: np.full(vg, -1, dtype=int) for f in DISCRETE},
              **{f: np.full(vg, np.nan) for f in (*CONTINUOUS, "slip_ratio")},
              "violations": np.zeros(vg, dtype=np.int64), "valid": np.ones(vg, dtype=bool),
              "poincare": np.full((*vg, n_rev, len(STATE_NAMES)), np.nan)}  # fmt: skip
    labels = np.zeros((n_values, n_starts), dtype=int)
    special = {UNSETTLED: np.zeros(n_values), FAILED: np.zeros(n_values)}
    first_name = [""] * n_global
    for i in np.argsort(values, kind="stable"):
        ds = per_value[i]
        local = ds.label.values
        labels[i] = [mapping[i].get(int(a), int(a)) for a in local]
        for a in ds.attractor.values:
            row = ds.sel(attractor=a)
            if a < 0:
                special[int(a)][i] = float(row.fraction)
                continue
            g = mapping[i][int(a)]
            for key in arrays:
                arrays[key][i, g] = row[key].values
            first_name[g] = first_name[g] or str(row.name.values)
    frac_unsettled, frac_failed = special[UNSETTLED], special[FAILED]

    def stderr(f):
        return np.sqrt(f * (1 - f) / n_starts)

    pa, pg, ps = (param,), (param, "attractor"), (param, "start")
    first = per_value[0]
    data = {key: (pg + (("revolution", "state") if key == "poincare" else ()), value,
                  first[key].attrs) for key, value in arrays.items()}  # fmt: skip
    data["name"] = (pg, arrays["name"].astype(str))
    data.update(
        unsettled_fraction=(pa, frac_unsettled, {"units": "1"}),
        unsettled_fraction_stderr=(pa, stderr(frac_unsettled), {"units": "1"}),
        failed_fraction=(pa, frac_failed, {"units": "1"}),
        failed_fraction_stderr=(pa, stderr(frac_failed), {"units": "1"}),
        label=(ps, labels, {"long_name": "global attractor id (-1 unsettled, -2 failed)"}),
        settled=(ps, np.stack([d.settled.values for d in per_value])),
        status=(ps, np.stack([d.status.values for d in per_value]), first.status.attrs),
        initial_state=(("start", "state"), states, {"long_name": "state at t = 0 (m, m/s)"}),
    )
    coords = {
        param: (pa, values, {"units": AXIS_UNITS.get(param, "")}),
        "attractor": np.arange(n_global),
        "attractor_name": (("attractor",), np.array(first_name, dtype=object).astype(str)),
        "start": np.arange(n_starts),
        "state": list(STATE_NAMES),
    }
    return xr.Dataset(data, coords=coords)


# --- hysteresis ------------------------------------------------------------------------------


def _end_point(params, omega, y0, settings):
    """`basins`' reduction of one solve, with its start and end states."""
    return dict(basin_point_features(params, omega, y0, settings), y_start=y0)


@eqx.filter_jit
def _sweeps(params, param, omega, values, y0, settings):
    """Both directions (vmapped), each a scan over its values from `y0`, the end state
    carried over; `values` has shape (2, n)."""

    def sweep(ordered):
        def step(y, value):
            p, w = _at(params, omega, param, value)
            out = _end_point(p, w, y, settings)
            return out["y_final"], out

        return jax.lax.scan(step, y0, ordered)[1]

    return jax.vmap(sweep)(values)


def hysteresis(
    params: RotorParams,
    param: str,
    values: Float[ArrayLike, " n_values"],
    *,
    y0: Float[ArrayLike, "8"] | None = None,
    omega: float | None = None,
    **settings,
) -> xr.Dataset:
    """Run-up and run-down: a slow sweep of `param` each way, each value started from the
    previous value's end state, the state reached named as `basins` names it.

    **Arguments:**

    - `params`, `param`, `values`, `omega`: as for `basin_fractions`.
    - `y0`: the state at the first value of each sweep (the lowest for `"up"`, the
      highest for `"down"`), shape (8,) (m, m/s); default rest.
    - `**settings`: the settings of `basins` but `chunk_size`, with its defaults; each
      value runs `n_transient` + `n_record` revolutions.

    **Returns:** an `xarray.Dataset` with dims (direction, param), `direction` = ("up",
    "down"), `param` the values in increasing order: `name` (the `basins` name of the one
    start at that value: an attractor name, `"unsettled"` or `"failed"`), `settled`,
    `status`, the features `motion`, `period`, `rub_form`, `whirl`,
    `whirl_frequency_ratio`, `mean_radius` (m), `max_penetration` (m), `max_deflection`
    (m), the validity flags `violations` and `valid`, `poincare` (direction × param ×
    revolution × state), `y_start` and `y_final` (direction × param × state: the state at
    t = 0 and at the window's end, m, m/s). Both sweeps are one
    compiled program (a `lax.scan`, vmapped over the two directions).
    """
    if "chunk_size" in settings:
        raise ValueError("chunk_size is not a setting of hysteresis: its sweeps are sequential")
    values_np, fixed, cfg, s, fa, rr, _ = _prepare(params, param, values, omega, settings)
    y0_np = np.zeros(len(STATE_NAMES)) if y0 is None else np.asarray(y0, dtype=float)
    if y0_np.shape != (len(STATE_NAMES),):
        raise ValueError(f"y0 has shape {y0_np.shape}: must be (8,), ordered as STATE_NAMES")
    _check_inputs(values_np[0] if fixed is None else fixed, y0_np[None], None)
    ascending = np.sort(values_np)
    runs = jax.device_put(np.stack([ascending, ascending[::-1]]))
    fixed_omega = None if fixed is None else jax.device_put(np.float64(fixed))
    out = _sweeps(params, param, fixed_omega, runs, jax.device_put(y0_np), s)
    out = {k: np.asarray(v) for k, v in out.items()}
    out = {k: np.stack([v[0], v[1][::-1]]) for k, v in out.items()}  # down: ascending too
    out["violations"] = start_violations(out, params, at={param: ascending[None, :]})
    rows = [[_basins_dataset({k: v[d, i][None] for k, v in out.items()}, out["y_start"][d, i][None],
                             float(ascending[i] if fixed is None else fixed), cfg, s, fa, rr)
             for i in range(ascending.size)] for d in range(2)]  # fmt: skip
    first = rows[0][0]

    def _state_name(r):
        return str(r.name.sel(attractor=int(r.label[0])).values)

    def gather(key):
        return np.array([[r[key].values[0] for r in row] for row in rows])

    dims = ("direction", param)
    data = {
        "name": (dims, np.array([[_state_name(r) for r in row] for row in rows])),
        "settled": (dims, gather("settled")),
        "status": (dims, gather("status"), first.status.attrs),
    }
    for key in (*DISCRETE, *CONTINUOUS, "slip_ratio", "violations", "valid"):
        data[key] = (dims, gather(f"start_{key}"), first[f"start_{key}"].attrs)
    data["poincare"] = ((*dims, "revolution", "state"), out["poincare"], first.poincare.attrs)
    for key in ("y_start", "y_final"):
        data[key] = ((*dims, "state"), out[key], {"units": "m, m/s"})
    coords = {"direction": list(DIRECTIONS), "state": list(STATE_NAMES),
              param: (param, ascending, {"units": AXIS_UNITS.get(param, "")})}  # fmt: skip
    attributes = {"param": param, "omega": float("nan") if fixed is None else fixed,
                  **solver_attrs(cfg), "lyapunov": str(s.lyapunov), "n_lyapunov": s.n_lyapunov,
                  "frequency_atol": fa, "radius_rtol": rr, **limit_attrs(params)}  # fmt: skip
    return xr.Dataset(data, coords=coords, attrs=attributes)


def hysteresis_labels(fractions: xr.Dataset, hyst: xr.Dataset) -> xr.DataArray:
    """The `basin_fractions` attractor id of each state of `hysteresis`.

    **Arguments:**

    - `fractions`: a dataset of `basin_fractions`.
    - `hyst`: a dataset of `hysteresis` over the same parameter.

    Each attractor of `fractions` is compared where it is present nearest the state's
    value (its features there): equal discrete features (`DISCRETE`) and the smallest
    `feature_distance` within `fractions`' `match_tolerance` win. So a sweep that stays on
    an attractor after the starts of `basin_fractions` stop finding it keeps its id.

    **Returns:** an integer `xarray.DataArray` (direction × param): the id; `UNMATCHED`
    (−3) where no attractor matches, −1 where the state is unsettled, −2 where its solve
    failed.
    """
    param = fractions.attrs["param"]
    xs, tolerance = fractions[param].values, fractions.attrs["match_tolerance"]
    present = fractions["count"].values > 0  # (value, attractor)
    labels = np.full((hyst.sizes["direction"], hyst.sizes[param]), UNMATCHED, dtype=int)
    for d in range(labels.shape[0]):
        for j, value in enumerate(hyst[param].values):
            h = hyst.isel({"direction": d, param: j})
            name = str(h.name.values)
            if name in ("unsettled", "failed"):
                labels[d, j] = FAILED if name == "failed" else UNSETTLED
                continue
            gap = np.where(present, np.abs(xs - value)[:, None], np.inf)
            nearest = np.argmin(gap, axis=0)  # per attractor: its nearest value present
            columns = np.arange(present.shape[1])
            f = {k: fractions[k].values[nearest, columns] for k in (*DISCRETE, *CONTINUOUS[:2])}
            same = np.all([f[k] == int(h[k]) for k in DISCRETE], axis=0)
            dist = feature_distance(
                f["whirl_frequency_ratio"], f["mean_radius"],
                float(h.whirl_frequency_ratio), float(h.mean_radius),
            )  # fmt: skip
            dist = np.where(same & np.isfinite(gap[nearest, columns]), dist, np.inf)
            if dist.size and np.min(dist) <= tolerance:
                labels[d, j] = int(fractions.attractor.values[np.argmin(dist)])
    coords = {"direction": hyst.direction.values, param: hyst[param].values}
    return xr.DataArray(labels, dims=("direction", param), coords=coords)

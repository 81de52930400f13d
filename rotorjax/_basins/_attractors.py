"""`basins`: many starts at one speed, each simulated, reduced to features and grouped."""

import numbers

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jaxtyping import ArrayLike, Float

from .._batching import map_in_chunks, point_function, runs_in_lockstep
from .._bifurcation import solver_attrs
from .._classify import MOTIONS, N_LYAPUNOV, RUB_FORMS, classify
from .._friction import slip_speed
from .._limits import flag_variables, limit_attrs, violations
from .._params import RotorParams
from .._simulate import check_rk4_stability, run_simulation
from .._solution import STATUS_NAMES, SUCCESS
from .._solver import SOLVER_DEFAULTS, ContactMode, SolverConfig, solver_config
from .._vector_field import STATE_NAMES
from ._features import FORWARD, WHIRLS, attractor_name, is_settled, trajectory_features

UNSETTLED = -1
"""The attractor label of a start that has not settled by the end of its run."""
FAILED = -2
"""The attractor label of a start whose solve failed (status not success)."""

_D = SOLVER_DEFAULTS
_SLIP_RATIO = {"units": "1", "long_name": "mean slip speed over R1 omega (0: rolling)"}


class _Settings(eqx.Module):
    cfg: SolverConfig
    lyapunov: bool = eqx.field(static=True)
    n_lyapunov: int = eqx.field(static=True)


def basin_point_features(params, omega, y0, settings: _Settings) -> dict:
    """One start: solve, classify and reduce to features on the device; with the end
    state (`y_final`) for sweeps that carry it over."""
    cfg = settings.cfg
    sol = run_simulation(params, omega, y0, cfg)
    classes = classify(sol, params, cfg, lyapunov=settings.lyapunov,
                       n_lyapunov=settings.n_lyapunov)  # fmt: skip
    period = jnp.where(classes.period > 0, classes.period, classes.settling_period)
    motion = classes.motion if settings.lyapunov else jnp.where(period > 0, period - 1, -1)
    y = sol.ys
    v_s = slip_speed(y[:, 0] - y[:, 2], y[:, 1] - y[:, 3], y[:, 4] - y[:, 6], y[:, 5] - y[:, 7],
                     params.R1, omega)  # fmt: skip
    return dict(
        trajectory_features(sol, params.delta0, cfg.samples_per_rev),
        slip_ratio=jnp.mean(v_s) / (params.R1 * omega),
        poincare=sol.poincare, status=sol.status, max_penetration=sol.max_penetration,
        max_deflection=sol.max_deflection, contact_fraction=sol.contact_fraction,
        strict_period=classes.period, period=period, motion=motion, rub_form=classes.rub_form,
        y_final=sol.y_final,
    )  # fmt: skip


def _basin_point(shared, y0):
    """One start of `basins`: `shared` is (params, omega, settings)."""
    params, omega, settings = shared
    return basin_point_features(params, omega, y0, settings)


def _check_tolerance(name, value):
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not allowed: must be a number") from None
    if not (np.isfinite(number) and number >= 0):
        raise ValueError(f"{name} = {value!r} is not allowed: must be finite and >= 0")
    return number


def _check_inputs(omega, initial_states, chunk_size):
    omega_np = np.asarray(omega, dtype=float)
    if omega_np.ndim != 0 or not (np.isfinite(omega_np) and omega_np > 0):
        raise ValueError(f"omega = {omega!r} is not allowed: must be a finite scalar > 0 rad/s")
    states = np.asarray(initial_states, dtype=float)
    if states.ndim != 2 or states.shape[0] < 1 or states.shape[1] != len(STATE_NAMES):
        raise ValueError(
            f"initial_states has shape {states.shape}: must be (n, 8) with n >= 1, "
            "ordered as rotorjax.STATE_NAMES"
        )
    if not np.all(np.isfinite(states)):
        raise ValueError("initial_states is not allowed to hold inf or NaN: must be finite")
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, numbers.Integral)
        or chunk_size < 1
    ):  # fmt: skip
        raise ValueError(f"chunk_size = {chunk_size!r} is not allowed: must be None or >= 1")
    return omega_np, states


def basins(
    params: RotorParams,
    omega: float | Float[ArrayLike, ""],
    initial_states: Float[ArrayLike, "n 8"],
    *,
    n_transient: int = _D["n_transient"],
    n_record: int = _D["n_record"],
    samples_per_rev: int = _D["samples_per_rev"],
    contact: ContactMode = _D["contact"],
    lyapunov: bool = True,
    n_lyapunov: int = N_LYAPUNOV,
    frequency_atol: float = 0.02,
    radius_rtol: float = 0.05,
    chunk_size: int | None = None,
    **solver,
) -> xr.Dataset:
    """Which attractor each start reaches at speed `omega`, and the share of each.

    **Arguments:**

    - `params`: the model (`RotorParams`), one point (unbatched).
    - `omega`: rotational speed (rad/s), a scalar > 0.
    - `initial_states`: the starts, shape (n, 8), ordered as `STATE_NAMES` (m, m/s), e.g.
      `disc_displacement_grid` or `random_disturbances`.
    - `n_transient`, `n_record`, `samples_per_rev`, `contact`, `**solver`: `SolverConfig`
      settings, with its defaults; `n_record` >= 2.
    - `lyapunov`, `n_lyapunov`: the Lyapunov exponent over `n_lyapunov` revolutions tells
      quasi-periodic from chaotic (`rotorjax.classify`); without it such motion is
      `"aperiodic"`.
    - `frequency_atol`: whirl frequency ratios (multiples of ω) within this are equal, >= 0.
    - `radius_rtol`: mean radii within this relative difference are equal, >= 0.
    - `chunk_size`: the most starts per device and call (default 256, 64 for event-located
      solves), vmapped, over every device.

    **Returns:** an `xarray.Dataset`.

    - Along `start`: `label` (the `attractor` coordinate it reached), `initial_state`
      (start × state), `settled`, `status` (`STATUS_NAMES`), its features `start_motion`,
      `start_period`, `start_rub_form`, `start_whirl`, `start_whirl_frequency_ratio`,
      `start_mean_radius` (m), `start_max_penetration` (m), `start_max_deflection` (m,
      the disc's largest √(z1² + y1²)), `start_contact_fraction`, `start_slip_ratio` (the
      mean slip speed over R1 ω, `rotorjax.equations.slip_speed`: 0 when the disc rolls on
      the casing, 1 for a still casing), `start_poincare` (start ×
      revolution × state: the stroboscopic points of the recorded window), and the
      validity flags `start_violations` (an int mask, bit i: `LIMIT_NAMES[i]`, checked on
      the host against `params.limits`) and `start_valid`.
    - Along `attractor` (coordinate: the label): `name` (`attractor_name`), `count`,
      `fraction`, `fraction_stderr` = √(f(1−f)/n), the features `motion`, `period`,
      `rub_form`, `whirl`, `whirl_frequency_ratio`, `mean_radius`, `max_penetration`,
      `max_deflection` and `slip_ratio` (the members' means for the last five; the slip
      ratio tells dry whirl from dry whip), `representative` (its
      first start), `poincare` (attractor × revolution × state, that start's points),
      `violations` (every limit any member passed: the members' masks or-ed) and `valid`.
    - Attributes: `omega`, the solver settings, `lyapunov`, `n_lyapunov`, the tolerances
      and the limits (`limit_*`).

    Every start runs the same solve and `classify` (period: the stroboscopic or settling
    period; motion, rub form), then the disc's dominant whirl frequency and mean radius
    over the window are reduced on the device (`trajectory_features`); only those come
    back. A start is settled by the rule of `is_settled`; settled, successful starts with
    the same motion, period, rub form and whirl direction, whose whirl frequency ratios
    agree within `frequency_atol` and mean radii within `radius_rtol` (of the larger) with
    the group's first start, form one attractor. Attractors are labelled 0, 1, … by
    decreasing count (ties: first start first); two attractors may share a name (e.g. two
    synchronous full annular rubs of different radius). Unsettled starts form the class
    `UNSETTLED` (−1, name `"unsettled"`) and failed solves (status not success, or
    non-finite features) the class `FAILED` (−2, `"failed"`), never merged with others.
    Solver failures never raise. `omega` and the states become arrays before the jit
    boundary: new values never recompile.
    """
    omega_np, states = _check_inputs(omega, initial_states, chunk_size)
    frequency_atol = _check_tolerance("frequency_atol", frequency_atol)
    radius_rtol = _check_tolerance("radius_rtol", radius_rtol)
    if isinstance(n_lyapunov, bool) or not isinstance(n_lyapunov, numbers.Integral) or (
        n_lyapunov < 1
    ):  # fmt: skip
        raise ValueError(f"n_lyapunov = {n_lyapunov!r} is not allowed: must be an integer >= 1")
    cfg = solver_config(
        n_transient=n_transient, n_record=n_record, samples_per_rev=samples_per_rev,
        contact=contact, **solver,
    ).resolved()  # fmt: skip
    if cfg.n_record < 2:
        raise ValueError(f"n_record = {cfg.n_record} is not allowed: must be >= 2 (two halves)")
    check_rk4_stability(params, omega_np, cfg.rk4_steps_to_check(lyapunov))
    settings = _Settings(cfg=cfg, lyapunov=bool(lyapunov), n_lyapunov=int(n_lyapunov))
    shared = (params, jax.device_put(omega_np), settings)
    out = map_in_chunks(point_function(_basin_point), shared, states, chunk_size=chunk_size,
                        lockstep=runs_in_lockstep(cfg))  # fmt: skip
    out["violations"] = start_violations(out, params)
    ds = _dataset(out, states, float(omega_np), cfg, settings, frequency_atol, radius_rtol)
    ds.attrs.update(limit_attrs(params))
    return ds


def start_violations(out, params, at=None) -> np.ndarray:
    """The `violations` mask of each start (host NumPy, after the compute) from its
    `max_deflection`, `max_penetration` and `contact_fraction` in `out`, against
    `params.limits`; `at`: values of a swept field (`rotorjax._limits.violations`)."""
    return violations(out["max_deflection"], out["max_penetration"], out["contact_fraction"],
                      params, at=at)  # fmt: skip


def group_starts(
    features: dict[str, ArrayLike], *, frequency_atol: float, radius_rtol: float
) -> np.ndarray:
    """Group starts by their features into attractors (host NumPy; after the compute).

    **Arguments:**

    - `features`: plain per-start arrays: `discrete` (n, k) codes (e.g. motion, period, rub
      form, whirl), `whirl_frequency_ratio` (n,) (multiples of ω) and `mean_radius` (n,)
      (m, or any length), and optionally `grouped` (n,) bools: the starts to group (default
      all).
    - `frequency_atol`: frequencies within this of the group's first start are equal, >= 0.
    - `radius_rtol`: radii within this relative difference (of the larger) are equal, >= 0.

    **Returns:** int labels (n,): 0, 1, … by decreasing count (ties: first start first), −1
    for the starts not grouped. A group is the free starts with the same codes as the first
    free start and within both tolerances of it (greedy, in start order).
    """
    discrete = np.asarray(features["discrete"])
    ratio = np.asarray(features["whirl_frequency_ratio"])
    radius = np.asarray(features["mean_radius"])
    grouped = np.asarray(features.get("grouped", np.ones(ratio.shape[0], dtype=bool)))
    labels = np.where(grouped, -3, -1)  # −3: to group
    groups = []
    while np.any(labels == -3):
        free = labels == -3
        first = int(np.argmax(free))
        larger = np.maximum(np.abs(radius), np.abs(radius[first]))
        same = (free & np.all(discrete == discrete[first], axis=-1)
                & (np.abs(ratio - ratio[first]) <= frequency_atol)
                & (np.abs(radius - radius[first]) <= radius_rtol * larger))  # fmt: skip
        labels[same] = len(groups)
        groups.append((int(same.sum()), first))
    order = sorted(range(len(groups)), key=lambda g: (-groups[g][0], groups[g][1]))
    relabel = np.arange(-3, len(groups))
    relabel[np.asarray(order, dtype=int) + 3] = np.arange(len(groups))
    return np.where(labels >= 0, relabel[labels + 3], labels)


def attractor_shares(labels: ArrayLike) -> tuple[np.ndarray, ...]:
    """The classes present in `labels` and the share of each.

    **Returns:** (`present`: the labels >= 0 ascending, then `UNSETTLED` and `FAILED` where
    present; `count`; `fraction` = count / n; `fraction_stderr` = √(f(1−f)/n), the binomial
    standard error), NumPy arrays along the classes.
    """
    labels = np.asarray(labels)
    n = labels.shape[0]
    present = sorted(set(labels.tolist()) - {UNSETTLED, FAILED})
    present += [c for c in (UNSETTLED, FAILED) if np.any(labels == c)]
    count = np.array([np.sum(labels == c) for c in present], dtype=int)
    fraction = count / n
    return np.array(present, dtype=int), count, fraction, np.sqrt(fraction * (1 - fraction) / n)


def _labels(out, frequency_atol, radius_rtol):
    """The label of every start (host NumPy; after the compute)."""
    n = out["status"].shape[0]
    continuous = [out[k] for k in ("whirl_frequency_ratio", "mean_radius", "max_penetration")]
    failed = (out["status"] != SUCCESS) | ~np.all(np.isfinite(continuous), axis=0)
    settled = is_settled(out["strict_period"], out, frequency_atol=frequency_atol,
                         radius_rtol=radius_rtol)  # fmt: skip
    whirl = np.where(out["whirl_frequency_ratio"] >= 0, FORWARD, 1 - FORWARD)
    discrete = np.stack([out["motion"], out["period"], out["rub_form"], whirl], axis=-1)
    grouped = group_starts(
        dict(discrete=discrete, whirl_frequency_ratio=out["whirl_frequency_ratio"],
             mean_radius=out["mean_radius"], grouped=settled & ~failed),
        frequency_atol=frequency_atol, radius_rtol=radius_rtol,
    )  # fmt: skip
    labels = np.where(failed, FAILED, np.where(settled, grouped, UNSETTLED))
    return labels, settled & ~failed, whirl, n


def _dataset(out, states, omega, cfg, settings, frequency_atol, radius_rtol) -> xr.Dataset:
    labels, settled, whirl, n = _labels(out, frequency_atol, radius_rtol)
    present, count, fraction, stderr = attractor_shares(labels)
    present = present.tolist()
    members = [labels == c for c in present]
    first = np.array([int(np.argmax(m)) for m in members], dtype=int)

    def pick(values, fill):
        values = np.asarray(values)
        return np.where(np.array(present) >= 0, values[first], fill)

    def mean(values):
        return np.array([np.mean(values[m]) if c >= 0 else np.nan
                         for c, m in zip(present, members, strict=True)])  # fmt: skip

    start_mask = np.asarray(out["violations"], dtype=np.int64)
    mask = np.array([np.bitwise_or.reduce(start_mask[m]) for m in members], dtype=np.int64)
    motion, period = pick(out["motion"], -1), pick(out["period"], -1)
    rub, whirl_a, ratio = (
        pick(out["rub_form"], -1),
        pick(whirl, -1),
        mean(out["whirl_frequency_ratio"]),
    )
    special = {UNSETTLED: "unsettled", FAILED: "failed"}
    slip = mean(out["slip_ratio"])
    names = [special.get(c) or attractor_name(int(motion[i]), int(period[i]), int(rub[i]),
             int(whirl_a[i]), float(ratio[i]), frequency_atol=frequency_atol,
             slip_ratio=float(slip[i]))
             for i, c in enumerate(present)]  # fmt: skip

    def flags(table):
        return {"flag_meanings": " ".join(table)}

    s, a = ("start",), ("attractor",)
    data = {
        "label": (s, labels, {"long_name": "attractor reached (-1 unsettled, -2 failed)"}),
        "initial_state": ((*s, "state"), states, {"long_name": "state at t = 0 (m, m/s)"}),
        "settled": (s, settled, {"long_name": "the window settled (is_settled)"}),
        "status": (s, out["status"], flags(STATUS_NAMES)),
        "start_motion": (s, out["motion"], flags(MOTIONS)),
        "start_period": (s, out["period"], {"units": "revolutions"}),
        "start_rub_form": (s, out["rub_form"], flags(RUB_FORMS)),
        "start_whirl": (s, whirl, flags(WHIRLS)),
        "start_whirl_frequency_ratio": (s, out["whirl_frequency_ratio"], {"units": "omega"}),
        "start_mean_radius": (s, out["mean_radius"], {"units": "m"}),
        "start_max_penetration": (s, out["max_penetration"], {"units": "m"}),
        "start_max_deflection": (s, out["max_deflection"], {"units": "m"}),
        "start_contact_fraction": (s, out["contact_fraction"], {"units": "1"}),
        "start_slip_ratio": (s, out["slip_ratio"], _SLIP_RATIO),
        **{f"start_{k}": v for k, v in flag_variables(s, start_mask).items()},
        "start_poincare": (
            (*s, "revolution", "state"),
            out["poincare"],
            {"long_name": "state at t = kT (m, m/s)"},
        ),
        "name": (a, np.array(names, dtype=object).astype(str)),
        "count": (a, count),
        "fraction": (a, fraction, {"units": "1"}),
        "fraction_stderr": (a, stderr, {"units": "1"}),
        "motion": (a, motion, flags(MOTIONS)),
        "period": (a, period, {"units": "revolutions"}),
        "rub_form": (a, rub, flags(RUB_FORMS)),
        "whirl": (a, whirl_a, flags(WHIRLS)),
        "whirl_frequency_ratio": (a, ratio, {"units": "omega"}),
        "mean_radius": (a, mean(out["mean_radius"]), {"units": "m"}),
        "max_penetration": (a, mean(out["max_penetration"]), {"units": "m"}),
        "max_deflection": (a, mean(out["max_deflection"]), {"units": "m"}),
        "slip_ratio": (a, slip, _SLIP_RATIO),
        **flag_variables(a, mask),
        "representative": (a, first, {"long_name": "the start whose poincare is shown"}),
        "poincare": (
            (*a, "revolution", "state"),
            out["poincare"][first],
            {"long_name": "state at t = kT of the representative (m, m/s)"},
        ),
    }
    attributes = {
        "omega": omega, **solver_attrs(cfg), "lyapunov": str(settings.lyapunov),
        "n_lyapunov": settings.n_lyapunov, "frequency_atol": frequency_atol,
        "radius_rtol": radius_rtol,
    }  # fmt: skip
    coords = {"start": np.arange(n), "attractor": np.array(present, dtype=int),
              "state": list(STATE_NAMES)}  # fmt: skip
    return xr.Dataset(data, coords=coords, attrs=attributes)

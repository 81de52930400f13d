"""The subcommands that show the structure behind the brute-force diagrams: `continuation`
(branches of periodic orbits) and `basins` (which attractor each start reaches)."""

import sys
import typing

from .._limits import flag_summary
from ._options import (
    add_model_options,
    check_writable,
    emit,
    finite_or_none,
    params_from,
    real_parts,
)


def add_continuation_parser(sub, options: bool = True):
    """The `continuation` subcommand (with `options=False`, its name and help only: its
    defaults come from `continuation`, whose module imports xarray)."""
    p = sub.add_parser("continuation", help="a branch of periodic orbits, its stability and "
                       "special points")  # fmt: skip
    if not options:
        return
    add_model_options(p)
    p.add_argument("--param", default="omega",
                   help="omega, E_coating or a RotorParams field (default omega)")  # fmt: skip
    p.add_argument("--start", type=float, required=True, help="start value (param's units)")
    p.add_argument("--stop", type=float, required=True, help="stop value (param's units)")
    p.add_argument("--omega", type=float, default=None, help="speed when param is not omega")
    p.add_argument("--period", type=int, default=1, help="revolutions per period (default 1)")
    p.add_argument("--contact", choices=("smooth", "exact", "paper"), default="smooth")
    defaults = _continuation_defaults()
    for name, kind, text in (("steps_per_rev", int, "RK4 steps a revolution"),
                             ("epsilon", float, "smoothing width, m"),
                             ("ds_max", float, "largest arclength step (scaled units)"),
                             ("max_points", int, "most branch points")):  # fmt: skip
        p.add_argument("--" + name.replace("_", "-"), type=kind, default=defaults[name],
                       help=f"{text} (default: {defaults[name]})")  # fmt: skip
    p.add_argument("--out", default=None, help="write the dataset (netCDF) and the plot here")
    p.set_defaults(func=_cmd_continuation)


def _cmd_continuation(args):
    from .._continuation import continuation
    from ._writer import import_writers, writer_process

    if args.out is not None:
        check_writable(args.out)
    # The files written by a process of their own, forked before JAX starts (`_writer`).
    with writer_process(import_writers, _write_continuation, wanted=args.out is not None) as write:
        params = params_from(args)
        ds = continuation(
            params, args.param, args.start, args.stop, omega=args.omega, period=args.period,
            contact=args.contact, steps_per_rev=args.steps_per_rev, epsilon=args.epsilon,
            ds_max=args.ds_max, max_points=args.max_points,
        )  # fmt: skip
        summary = {"param": args.param, "n_points": int(ds.sizes["point"]),
                   "reached_stop": bool(ds.attrs["reached_stop"]),
                   **flag_summary(ds.violations.values), "special_points": []}  # fmt: skip
        for k in range(ds.sizes["special_point"]):
            multipliers = ds.special_multipliers.values[k]
            summary["special_points"].append({
                "type": str(ds.special_type.values[k]), "param": args.param,
                "value": float(ds.special_value.values[k]),
                "multipliers": [[float(m.real), float(m.imag)] for m in multipliers],
                "stable_before": bool(ds.stable_before.values[k]),
                "stable_after": bool(ds.stable_after.values[k]),
                "frequency_ratio": finite_or_none(ds.frequency_ratio.values[k]),
                **flag_summary(ds.special_violations.values[k]),
            })  # fmt: skip
        if args.out is not None:
            ds.attrs.update(beta=args.beta, command=" ".join(sys.argv))
            stem = f"continuation_{args.param}_beta{args.beta:g}"
            summary.update(write((ds, args.out, stem)))
    emit(summary, args.json)


def _write_continuation(job) -> dict:
    """The branch's dataset (.nc) and figure (.png), side by side where a process can be
    forked (`side_by_side`): the summary's file names."""
    from pathlib import Path

    from .._plots import plot_branch
    from ._writer import import_writers, side_by_side

    import_writers()
    ds, out, stem = job
    out = Path(out)

    def draw():
        fig, _ = plot_branch(ds)
        fig.savefig(out / f"{stem}.png", dpi=150)

    side_by_side(lambda: real_parts(ds).to_netcdf(out / f"{stem}.nc", engine="h5netcdf"), draw)
    return {"dataset": str(out / f"{stem}.nc"), "figure": str(out / f"{stem}.png")}


def _continuation_defaults():
    """`continuation`'s keyword defaults, read from its signature (one source of truth)."""
    import inspect

    from .._continuation import continuation

    return {name: p.default for name, p in inspect.signature(continuation).parameters.items()}


def add_basins_parser(sub):
    """The `basins` subcommand."""
    from .._solver import SOLVER_DEFAULTS

    p = sub.add_parser("basins", help="which attractor each start reaches at one speed, and "
                       "how often")  # fmt: skip
    p.add_argument("--omega", type=float, required=True, help="rotational speed, rad/s")
    add_model_options(p)
    p.add_argument("--grid", type=int, default=None, metavar="N",
                   help="an N x N grid of disc displacements (z1, y1)")  # fmt: skip
    p.add_argument("--radius", type=float, default=None, help="the grid's half-width, m")
    p.add_argument("--random", type=int, default=None, metavar="M",
                   help="M seeded random disc displacements within --radius")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="seed of --random (default 0)")
    for name, kind in (("n_transient", int), ("n_record", int), ("samples_per_rev", int)):
        p.add_argument("--" + name.replace("_", "-"), type=kind, default=SOLVER_DEFAULTS[name],
                       help=f"(default: {SOLVER_DEFAULTS[name]})")  # fmt: skip
    p.add_argument("--no-lyapunov", action="store_true",
                   help="no exponent: quasi-periodic and chaotic become aperiodic")  # fmt: skip
    p.add_argument("--out", default=None, help="write the dataset (netCDF) and the figures here")
    p.set_defaults(func=_cmd_basins)


def check_start_options(args):
    """Refuse `rotorjax basins` without starts, or without a positive --radius."""
    if args.grid is None and args.random is None:
        raise ValueError("give the starts: --grid N and/or --random M, with --radius R")
    if args.radius is None or not args.radius > 0:
        raise ValueError(f"--radius = {args.radius!r} is not allowed: must be > 0 m")


def basin_starts(args):
    """The starts of `rotorjax basins`: the grid, the random set, or both (grid first)."""
    import numpy as np

    from .._basins import disc_displacement_grid, random_disturbances

    check_start_options(args)
    starts = []
    if args.grid is not None:
        starts.append(np.asarray(disc_displacement_grid(args.grid, args.radius)))
    if args.random is not None:
        starts.append(np.asarray(random_disturbances(args.random, seed=args.seed,
                                                     disc_position=args.radius)))  # fmt: skip
    return np.concatenate(starts)


def _cmd_basins(args):
    from .._basins import basins
    from ._writer import import_writers, writer_process

    check_start_options(args)
    if args.out is not None:
        check_writable(args.out)
    # The files written by a process of their own, forked before JAX starts (`_writer`).
    with writer_process(import_writers, _write_basins, wanted=args.out is not None) as write:
        params = params_from(args)
        starts = basin_starts(args)
        ds = basins(params, args.omega, starts, n_transient=args.n_transient,
                    n_record=args.n_record, samples_per_rev=args.samples_per_rev,
                    lyapunov=not args.no_lyapunov)  # fmt: skip
        summary = {"omega": args.omega, "n_starts": int(ds.sizes["start"]),
                   **flag_summary(ds.start_violations.values), "attractors": []}  # fmt: skip
        for k in range(ds.sizes["attractor"]):
            row = ds.isel(attractor=k)
            summary["attractors"].append({
                "label": int(row.attractor), "name": str(row["name"].values),
                "fraction": float(row.fraction), "fraction_stderr": float(row.fraction_stderr),
                "count": int(row["count"]), "motion": _flag(ds, "motion", row.motion),
                "period": int(row.period), "rub_form": _flag(ds, "rub_form", row.rub_form),
                "whirl": _flag(ds, "whirl", row.whirl),
                "whirl_frequency_ratio": finite_or_none(float(row.whirl_frequency_ratio)),
                "mean_radius_m": finite_or_none(float(row.mean_radius)),
                "max_penetration_m": finite_or_none(float(row.max_penetration)),
                "max_deflection_m": finite_or_none(float(row.max_deflection)),
                **flag_summary(row.violations.values),
            })  # fmt: skip
        if args.out is not None:
            ds.attrs.update(beta=args.beta, command=" ".join(sys.argv))
            figures = _BasinFigures(args.omega, args.beta, args.grid)
            stem = f"basins_omega{args.omega:g}_beta{args.beta:g}"
            summary.update(write((ds, figures, args.out, stem)))
    emit(summary, args.json)


class _BasinFigures(typing.NamedTuple):
    """What the basins' figures are titled and laid out by: ω (rad/s), β, the grid's N."""

    omega: float
    beta: float
    grid: int | None


def _write_basins(job) -> dict:
    """The basins' dataset (.nc) and figures (.png), side by side where a process can be
    forked (`side_by_side`): the summary's file names."""
    from pathlib import Path

    from ._writer import import_writers, side_by_side

    import_writers()
    ds, figures, out, stem = job
    out = Path(out)
    _, files = side_by_side(lambda: ds.to_netcdf(out / f"{stem}.nc", engine="h5netcdf"),
                            lambda: _basin_figures(ds, figures, out, stem))  # fmt: skip
    return {"dataset": str(out / f"{stem}.nc"), "figures": files}


def _flag(ds, variable, code):
    """The class name of `code` in coded variable `variable` (None for −1: unknown)."""
    code = int(code)
    return ds[variable].attrs["flag_meanings"].split()[code] if code >= 0 else None


def _basin_figures(ds, figures: _BasinFigures, out, stem):
    """The fractions as bars (grey: outside the validity envelope) and, for a grid, the image
    of its starts' labels over (z1, y1): the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2), constrained_layout=True)
    labels = [f"{name} ({label})" for name, label in zip(ds.name.values, ds.attractor.values,
                                                         strict=True)]  # fmt: skip
    from .._plots import ENVELOPE_GREY, ENVELOPE_LABEL

    colours = ["C0" if ok else ENVELOPE_GREY for ok in ds.valid.values]
    ax.barh(labels, ds.fraction, xerr=ds.fraction_stderr, color=colours)
    if not ds.valid.values.all():
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=ENVELOPE_GREY, label=ENVELOPE_LABEL)], fontsize="small")
    ax.set(xlabel="fraction of starts", xlim=(0, 1),
           title=f"basins at ω = {figures.omega:g} rad/s, β = {figures.beta:g}")  # fmt: skip
    files = [out / f"{stem}_fractions.png"]
    fig.savefig(files[0], dpi=130)
    plt.close(fig)
    if figures.grid is not None:  # the grid's starts come first
        from .._plots import plot_basin_image

        fig, _ = plot_basin_image(ds.isel(start=slice(0, figures.grid**2)), figures.grid)
        files.append(out / f"{stem}_image.png")
        fig.savefig(files[-1], dpi=130)
        plt.close(fig)
    return [str(f) for f in files]

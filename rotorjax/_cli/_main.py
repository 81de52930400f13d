"""The `rotorjax` command line."""

import argparse
import atexit
import gc
import json
import logging
import os
import sys
import typing

import numpy as np

from .._limits import flag_summary, violation_counts
from ._options import (
    add_model_options,
    add_solver_options,
    check_writable,
    emit,
    params_from,
    solver_kwargs,
)
from ._structure import add_basins_parser, add_continuation_parser

if typing.TYPE_CHECKING:
    from pathlib import Path

    from .._bifurcation import BifurcationArrays
    from .._params import RotorParams
    from .._solution import Solution


def _cmd_info(args):
    params = params_from(args)
    p1, p2 = params.stage_thresholds
    info = {
        "beta": float(params.beta), "P0_N": float(params.P0), "N_N": float(params.N),
        "k_eq_N_per_m": float(params.k_eq), "alpha_N_per_m3": float(params.alpha),
        "natural_frequency_rad_per_s": float(params.natural_frequency),
        "k_h_N_per_m1.5": float(params.k_h), "p1_m": float(p1), "p2_m": float(p2),
    }  # fmt: skip
    emit(info, args.json, number_format=".6g")


def _cmd_simulate(args):
    import jax

    from .._classify import classify, lyapunov_scheme_name
    from .._simulate import check_omega, check_rk4_stability, simulate
    from .._solver import SolverConfig
    from .._variables import class_name, json_key
    from ._writer import import_plotting, writer_process

    if args.plot:
        check_writable(args.plot, "--plot")
    # The figures drawn by a process of their own, forked before JAX starts (`_writer`).
    with writer_process(import_plotting, _simulate_plots, wanted=bool(args.plot)) as draw:
        params = params_from(args)
        settings = solver_kwargs(args)
        cfg = SolverConfig(**settings).resolved()
        motion = args.n_record >= 2
        check_rk4_stability(params, check_omega(args.omega), cfg.rk4_steps_to_check(motion))
        sol = simulate(params, args.omega, **settings)
        classes = classify(sol, params, cfg, lyapunov=motion, n_lyapunov=args.n_lyapunov)
        out = {"omega": args.omega, "beta": args.beta}
        for name in ("contact_fraction", "max_penetration", "max_normal_force",
                     "max_deflection"):  # fmt: skip
            out[json_key(name)] = float(getattr(sol, name))
        out.update(flag_summary(sol.violations))
        out["n_contact_changes"] = int(sol.n_contact_changes)
        out["poincare_y1"] = np.asarray(sol.poincare)[:, 1].tolist()
        out["status"] = sol.status_name
        out["rub_form"] = class_name("rub_form", classes.rub_form)
        out["period"] = int(classes.period)
        out["motion"] = class_name("motion", classes.motion) if motion else None
        out["lyapunov"] = float(classes.lyapunov) if motion else None
        out["lyapunov_scheme"] = lyapunov_scheme_name(cfg) if motion else None
        if args.plot:
            host = lambda tree: jax.tree_util.tree_map(np.asarray, tree)  # noqa: E731
            draw(_SimulationFigures(host(sol), host(params), args.plot))
    if args.json:
        print(json.dumps(out))
        return
    for key, value in out.items():
        if key == "poincare_y1":
            value = f"{len(value)} samples, last {value[-1]:.6e} m"
        elif key == "violations":
            value = _violations_text(value)
        print(f"{key:>20s}  {value}")


def _violations_text(names):
    """The human-readable `violations`: the limits passed, or that none was."""
    if not names:
        return "none (inside the validity envelope)"
    return ", ".join(names) + " (outside the validity envelope: see rotorjax.Limits)"


class _SimulationFigures(typing.NamedTuple):
    """What `rotorjax simulate --plot` draws: the solution and parameters (NumPy leaves)
    and the folder."""

    sol: "Solution"
    params: "RotorParams"
    out_dir: str


def _simulate_plots(figures: _SimulationFigures) -> None:
    """The orbit, waveform and spectrum figures (.png), the spectrum beside the others
    where a process can be forked (`side_by_side`)."""
    from pathlib import Path

    from .._plots import plot_orbit, plot_spectrum, plot_waveform
    from ._writer import import_plotting, side_by_side

    import_plotting()
    sol, params, out = figures.sol, figures.params, Path(figures.out_dir)
    stem = f"omega{float(sol.omega):g}"

    def save(name, fig):
        fig.savefig(out / f"{stem}_{name}.png", dpi=150)

    def orbit_and_waveform():
        save("orbit", plot_orbit(sol, params)[0])
        save("waveform", plot_waveform(sol, params)[0])

    side_by_side(orbit_and_waveform, lambda: save("spectrum", plot_spectrum(sol)[0]))


def _cmd_bifurcation(args):
    from pathlib import Path

    from .._bifurcation import bifurcation_arrays
    from ._writer import import_writers, writer_process

    out = Path(args.out)
    check_writable(out)
    # Forked before the backend starts: the child imports the writers meanwhile.
    with writer_process(import_writers, _write_bifurcation) as write:
        params = params_from(args)
        omegas = np.linspace(args.omega_min, args.omega_max, args.n)
        arrays = bifurcation_arrays(
            params, omegas, ics=args.ics, continuation=args.continuation,
            lyapunov=not args.no_lyapunov, n_lyapunov=args.n_lyapunov,
            batch_size=args.batch_size, progress=not args.json, **solver_kwargs(args),
        )  # fmt: skip
        summary = write(_BifurcationFiles(arrays, out, args.beta, " ".join(sys.argv)))
    emit(summary, args.json)


class _BifurcationFiles(typing.NamedTuple):
    """What `rotorjax bifurcation` writes: its arrays, folder, β and command line."""

    arrays: "BifurcationArrays"
    out: "Path"
    beta: float
    command: str


def _write_bifurcation(files: _BifurcationFiles) -> dict:
    """Label and write a bifurcation's dataset (.nc) and figure (.png); returns the
    command's summary."""
    from .._bifurcation import class_counts
    from .._plots import plot_bifurcation
    from ._writer import import_writers, side_by_side

    import_writers()  # done by then (in the writer process, or beside XLA), or waited for
    ds = files.arrays.dataset()
    stem = f"bifurcation_beta{files.beta:g}"
    ds.attrs.update(beta=files.beta, command=files.command)

    def draw():
        fig, _ = plot_bifurcation(ds, color_by="motion" if "motion" in ds else "rub_form")
        fig.savefig(files.out / f"{stem}.png", dpi=150)

    # The figure in a process of its own where one can be forked (in the writer process):
    # the two take about 0.2 s each (BENCHMARKS.md, session 30).
    side_by_side(lambda: ds.to_netcdf(files.out / f"{stem}.nc", engine="h5netcdf"), draw)
    summary = {
        "dataset": str(files.out / f"{stem}.nc"),
        "figure": str(files.out / f"{stem}.png"),
        "n_points": int(ds.sizes["omega"] * ds.sizes["ic"]),
        "failed": int((ds.status != 0).sum()),
        **flag_summary(ds.violations.values),
        "violation_counts": violation_counts(ds.violations.values),
    }
    if "motion" in ds:
        summary["motion_counts"] = class_counts(ds, "motion")
    return summary


def _cmd_first_rub(args):
    from .._grid import first_rub_speed

    params = params_from(args)
    omegas = np.arange(args.omega_min, args.omega_max + args.step / 2, args.step)
    speed, ds = first_rub_speed(params, omegas, **solver_kwargs(args))
    out = {"beta": args.beta, "first_rub_omega": None if np.isnan(speed) else speed}
    # The flags of the first-rub point, or of every speed tried where none rubs.
    masks = ds.violations.values if np.isnan(speed) else ds.violations.sel(omega=speed).values
    out.update(flag_summary(masks))
    if args.json:
        print(json.dumps(out))
        return
    if np.isnan(speed):
        print(f"no rub between {args.omega_min} and {args.omega_max} rad/s")
    else:
        print(f"first rub at {speed:g} rad/s (beta = {args.beta:g})")
    print(f"violations: {_violations_text(out['violations'])}")


def _cmd_sensitivity(args):
    from .._sensitivity import sensitivity

    params = params_from(args)
    wrt = tuple(name.strip() for name in args.wrt.split(",") if name.strip())
    sens = sensitivity(
        params, args.omega, response=args.response, wrt=wrt, method=args.method,
        n_lyapunov=args.n_lyapunov, **solver_kwargs(args),
    )  # fmt: skip
    out = {"omega": args.omega, "beta": args.beta, **sens.as_dict()}
    emit(out, args.json)


def _cmd_calibrate(args):
    from .._calibrate import calibrate, read_curve
    from .._fe import fe_curve

    params = params_from(args)
    fit = tuple(name.strip() for name in args.fit.split(",") if name.strip())
    if args.curve is not None:
        curve, source = read_curve(args.curve), args.curve
    else:
        if not args.max_displacement > 0:
            raise ValueError(f"--max-displacement {args.max_displacement} must be > 0 m")
        displacement = np.linspace(0.0, args.max_displacement, args.n_points)
        curve = fe_curve(params, displacement, n_elements=args.n_elements)
        source = f"fe ({args.n_elements} co-rotational elements, N = {float(params.N):.6g} N)"
    fitted, report = calibrate(curve, params, fit=fit)
    out = {"curve": source, "beta": args.beta, **report.summary()}
    out["k_eq_factor"] = float(fitted.k_eq_factor)
    out["alpha_factor"] = float(fitted.alpha_factor)
    if args.json:
        print(json.dumps(out))
        return
    for key, value in out.items():
        print(f"{key:>26s}  {value}")


def _cmd_grid(args):
    import signal

    from .._runner import run_grid_study
    from .._study import load_grid_study

    study = load_grid_study(args.study)

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        summary = run_grid_study(
            study, args.store, progress=not (args.quiet or args.json),
            process_index=args.process_id, process_count=args.num_processes,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(
            "rotorjax: interrupted: finished chunks are kept; run the same command to resume",
            file=sys.stderr,
        )
        raise SystemExit(130) from None
    finally:
        signal.signal(signal.SIGTERM, previous)
    emit(summary, args.json)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The `rotorjax` argument parser. Given the `command` a call runs, the continuation
    subcommand's options are added only if that is the command, so that other calls do not
    import what they need."""
    from .._classify import N_LYAPUNOV
    from .._sensitivity import SENSITIVITY_DEFAULTS

    parser = argparse.ArgumentParser(
        prog="rotorjax", description="Rotor-casing system under axial load and radial rub.",
        epilog="Every CPU core is a JAX host device (ROTORJAX_HOST_DEVICES=off or your own "
        "XLA_FLAGS device count turn this off). Compiled programs are kept in a per-user "
        "cache (~/.cache/rotorjax/xla; ROTORJAX_CACHE_DIR moves it, =off turns it off).",
    )  # fmt: skip
    parser.add_argument(
        "--cache-dir",
        default=None,
        help="compilation cache folder (default: ~/.cache/rotorjax/xla)",
    )
    parser.add_argument("--no-cache", action="store_true", help="no compilation cache")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="derived model quantities (k_eq, alpha, k_h, stages)")
    add_model_options(p)
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("simulate", help="one trajectory and its contact diagnostics")
    p.add_argument("--omega", type=float, required=True, help="rotational speed, rad/s")
    add_model_options(p)
    add_solver_options(p)
    p.add_argument("--n-lyapunov", type=int, default=N_LYAPUNOV,
                   help="revolutions for the exponent")  # fmt: skip
    p.add_argument("--plot", metavar="DIR", default=None, help="write orbit, waveform, spectrum")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("bifurcation", help="bifurcation diagram over omega (dataset and PNG)")
    add_model_options(p)
    p.add_argument("--omega-min", type=float, default=100.0)
    p.add_argument("--omega-max", type=float, default=900.0)
    p.add_argument("--n", type=int, default=401, help="number of speeds")
    p.add_argument("--ics", type=int, default=1, help="initial states per speed (rest first)")
    p.add_argument("--continuation", choices=("up", "down"), default=None)
    add_solver_options(p)
    p.add_argument("--no-lyapunov", action="store_true", help="skip exponents and motion types")
    p.add_argument("--n-lyapunov", type=int, default=N_LYAPUNOV,
                   help="revolutions for the exponent")  # fmt: skip
    p.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="the most points per device and compiled batch (default: the library's)",
    )
    p.add_argument("--out", default="out", help="output folder (default ./out)")
    p.set_defaults(func=_cmd_bifurcation)

    add_continuation_parser(sub, options=command in (None, "continuation"))
    add_basins_parser(sub)

    p = sub.add_parser("first-rub", help="lowest speed with contact, each speed from rest")
    add_model_options(p)
    add_solver_options(p)
    p.add_argument("--omega-min", type=float, default=90.0)
    p.add_argument("--omega-max", type=float, default=160.0)
    p.add_argument("--step", type=float, default=1.0)
    p.set_defaults(func=_cmd_first_rub)

    p = sub.add_parser("sensitivity", help="exact derivatives of a response (E_coating, k_s)")
    p.add_argument("--omega", type=float, required=True, help="rotational speed, rad/s")
    add_model_options(p)
    p.add_argument("--wrt", default="E_coating,k_s", help="comma-separated parameter names")
    p.add_argument(
        "--response", default="mean_amplitude",
        help="mean_amplitude, max_penetration, max_normal_force or a state name (y1, ...)",
    )  # fmt: skip
    p.add_argument("--method", choices=("auto", "periodic", "trajectory"), default="auto")
    add_solver_options(p, ("n_transient", "n_record", "steps_per_rev", "epsilon"),
                        defaults=SENSITIVITY_DEFAULTS)  # fmt: skip
    p.add_argument("--n-lyapunov", type=int, default=N_LYAPUNOV,
                   help="revolutions for the exponent")  # fmt: skip
    p.set_defaults(func=_cmd_sensitivity)

    p = sub.add_parser("calibrate", help="fit Eq. (18) to a force-displacement curve")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--curve", metavar="FILE.csv", default=None,
                        help="columns displacement_m, force_N (header required)")  # fmt: skip
    source.add_argument("--reference", choices=("fe",), default="fe",
                        help="the geometrically nonlinear FE shaft (default)")  # fmt: skip
    add_model_options(p)
    p.add_argument("--fit", default="k_eq,alpha", help="k_eq, alpha, E, r, l (comma-separated)")
    p.add_argument("--max-displacement", type=float, default=0.016, help="FE range, m")
    p.add_argument("--n-points", type=int, default=33, help="FE curve points")
    p.add_argument("--n-elements", type=int, default=32, help="FE mesh (even)")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("grid", help="a grid study (TOML) into a resumable zarr store")
    p.add_argument("study", help="study file, e.g. studies/grids/fig09.toml")
    p.add_argument("--store", required=True, help="zarr store path (resumed if it exists)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="summary as one JSON line, no bar")
    p.add_argument(
        "--num-processes", type=int, default=None,
        help="processes sharing the store (multi-host): each runs every n-th chunk",
    )  # fmt: skip
    p.add_argument("--process-id", type=int, default=None, help="this process: 0 ... n-1")
    p.set_defaults(func=_cmd_grid)
    return parser


#: The subfolder of the compilation cache where the command line keeps its programs, so that
#: a warm run neither traces nor lowers them (`rotorjax._program_cache`).
PROGRAM_FOLDER = "programs"


def _command_in(argv) -> str | None:
    """The subcommand named in `argv`: its first word that is not an option (nor the value
    of `--cache-dir`), or None."""
    words = iter(argv)
    for word in words:
        if word == "--cache-dir":
            next(words, None)
        elif not word.startswith("-"):
            return word
    return None


def main(argv=None) -> int:
    """The `rotorjax` command: parse `argv`, set up the compilation cache, run; returns the
    exit status (2 for bad input)."""
    from .._platform import cache_dir, use_compilation_cache
    from .._program_cache import keep_programs

    args = build_parser(_command_in(sys.argv[1:] if argv is None else argv)).parse_args(argv)
    try:
        folder = use_compilation_cache(cache_dir(args.cache_dir, args.no_cache))
        with keep_programs(None if folder is None else folder / PROGRAM_FOLDER):
            args.func(args)
    except ValueError as error:
        print(f"rotorjax: error: {error}", file=sys.stderr)
        return 2
    return 0


#: The process's cyclic garbage collector runs once this many objects are allocated, not
#: CPython's 700: tracing allocates millions (`run`).
GC_ALLOCATIONS = 100_000


def run() -> None:
    """The console script and `python -m rotorjax`: `main`, then exit at once.

    Before it, the objects imported so far are set aside from the cyclic garbage collector
    (`gc.freeze`) and it runs every `GC_ALLOCATIONS` allocations: tracing JAX's programs
    otherwise took it through the whole heap hundreds of times, some 0.3 s of the README
    main job (BENCHMARKS.md, session 29). After it, with the exit handlers run and the
    streams and logs flushed, it skips the interpreter's teardown, which takes about 0.5 s
    once JAX's CPU backend has run (session 13). An exception still ends the process as
    usual.
    """
    gc.freeze()
    gc.set_threshold(GC_ALLOCATIONS, *gc.get_threshold()[1:])
    code = main()
    getattr(atexit, "_run_exitfuncs", lambda: None)()
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    run()

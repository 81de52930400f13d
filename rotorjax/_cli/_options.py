"""What the `rotorjax` subcommands share: the model and solver flags, output, checks."""

import json

import numpy as np


def params_from(args):
    from .._params import RotorParams

    fields = {"beta": args.beta}
    if args.k_s is not None:
        fields["k_s"] = args.k_s
    if getattr(args, "k_h_convention", None):
        fields["k_h_convention"] = args.k_h_convention
    if getattr(args, "friction", None):
        fields["friction"] = args.friction
    params = RotorParams(**fields)
    if args.E_coating is not None:
        params = params.replace(E1=args.E_coating, E2=args.E_coating)
    return params


def add_model_options(p):
    p.add_argument("--beta", type=float, default=0.0, help="axial load ratio N/P0 (default 0)")
    p.add_argument("--E-coating", type=float, default=None, help="coating modulus E1=E2, Pa")
    p.add_argument("--k-s", type=float, default=None, help="casing support stiffness, N/m")
    p.add_argument(
        "--k-h-convention", choices=("internal", "external"), default=None,
        help="Hertz radius convention (SPEC §2.1, default internal)",
    )  # fmt: skip
    p.add_argument(
        "--friction", choices=("paper", "slip"), default="paper",
        help="friction law: paper (Eq. 24, against the spin) or slip (against the slip speed "
        "at the contact point, SPEC §5) (default: paper)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")


#: The solver settings each command takes as flags (all from `SolverConfig`).
SOLVE_FLAGS = ("n_transient", "n_record", "samples_per_rev", "steps_per_rev", "contact",
               "adaptive", "epsilon", "rtol", "atol", "max_steps", "max_events")  # fmt: skip
ADAPTIVE = {"auto": None, "yes": True, "no": False}


def add_solver_options(p, names=SOLVE_FLAGS, defaults=None):
    """Add a flag for each `SolverConfig` setting in `names`: its default, type and help
    come from `SolverConfig` (or `defaults`, where a command has its own)."""
    from .._solver import CONTACT_MODES, SOLVER_DEFAULTS, SOLVER_HELP

    defaults = {**SOLVER_DEFAULTS, **(defaults or {})}
    for name in names:
        flag = "--" + name.replace("_", "-")
        default, info = defaults[name], SOLVER_HELP[name]
        units = f", {info['units']}" if info["units"] else ""
        text = info["help"] + units + ("" if default is None else f" (default: {default})")
        if name == "contact":
            p.add_argument(flag, choices=CONTACT_MODES, default=default, help=text)
        elif name == "adaptive":
            p.add_argument(
                flag, choices=tuple(ADAPTIVE), default="auto",
                help="adaptive steps (auto: the mode's default; 'exact' with 'no': fixed RK4 "
                "steps, each contact change located)",
            )  # fmt: skip
        elif name in ("steps_per_rev", "max_steps") or isinstance(default, int):
            p.add_argument(flag, type=int, default=default, help=text)
        else:
            p.add_argument(flag, type=float, default=default, help=text)
    p.set_defaults(solver_flags=tuple(names))


def solver_kwargs(args):
    """The `SolverConfig` settings given on the command line."""
    settings = {name: getattr(args, name) for name in args.solver_flags}
    if "adaptive" in settings:
        settings["adaptive"] = ADAPTIVE[settings["adaptive"]]
    return settings


def emit(out: dict, as_json: bool, number_format: str = "") -> None:
    """Print `out` as one JSON line or as aligned `key  value` lines."""
    if as_json:
        print(json.dumps(out))
        return
    width = max(len(key) for key in out)
    for key, value in out.items():
        print(f"{key:>{width}s}  {value:{number_format}}")


def check_writable(path, flag: str = "--out"):
    """Refuse a folder that cannot be created or written to, naming its `flag`."""
    from pathlib import Path

    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".rotorjax-write-test"
        probe.touch()
        probe.unlink()
    except OSError as error:
        raise ValueError(f"{flag} {str(path)!r} is not writable: {error.strerror}") from None


def finite_or_none(x):
    return float(x) if np.isfinite(x) else None


def real_parts(ds):
    """`ds` with each complex variable as two real ones (`<name>_real`, `<name>_imag`), which
    netCDF can hold."""
    for name in [n for n in ds.data_vars if np.iscomplexobj(ds[n].values)]:
        ds = ds.assign({f"{name}_real": ds[name].real, f"{name}_imag": ds[name].imag})
        ds = ds.drop_vars(name)
    return ds

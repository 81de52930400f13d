"""The `rotorjax` command line."""

import argparse
import json
import sys

import numpy as np


def _params_from(args):
    from ._params import RotorParams

    fields = {"beta": args.beta}
    if args.k_s is not None:
        fields["k_s"] = args.k_s
    if getattr(args, "k_h_convention", None):
        fields["k_h_convention"] = args.k_h_convention
    params = RotorParams(**fields)
    if args.E_coating is not None:
        params = params.replace(E1=args.E_coating, E2=args.E_coating)
    return params


def _add_model_options(p):
    p.add_argument("--beta", type=float, default=0.0, help="axial load ratio N/P0 (default 0)")
    p.add_argument("--E-coating", type=float, default=None, help="coating modulus E1=E2, Pa")
    p.add_argument("--k-s", type=float, default=None, help="casing support stiffness, N/m")
    p.add_argument(
        "--k-h-convention", choices=("internal", "external"), default=None,
        help="Hertz radius convention (SPEC §2.1, default internal)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print JSON")


def _add_solver_options(p):
    from ._solve import CONTACT_MODES

    p.add_argument("--contact", choices=CONTACT_MODES, default="smooth")
    p.add_argument("--n-transient", type=int, default=300, help="transient revolutions")
    p.add_argument("--n-record", type=int, default=64, help="recorded revolutions")
    p.add_argument("--samples-per-rev", type=int, default=256)


def _solver_kwargs(args):
    return dict(
        contact=args.contact, n_transient=args.n_transient, n_record=args.n_record,
        samples_per_rev=args.samples_per_rev,
    )  # fmt: skip


def _cmd_info(args):
    params = _params_from(args)
    p1, p2 = params.stage_thresholds
    info = {
        "beta": float(params.beta), "P0_N": float(params.P0), "N_N": float(params.N),
        "k_eq_N_per_m": float(params.k_eq), "alpha_N_per_m3": float(params.alpha),
        "natural_frequency_rad_per_s": float(params.natural_frequency),
        "k_h_N_per_m1.5": float(params.k_h), "p1_m": float(p1), "p2_m": float(p2),
    }  # fmt: skip
    if args.json:
        print(json.dumps(info))
    else:
        for key, value in info.items():
            print(f"{key:>28s}  {value:.6g}")


def _cmd_simulate(args):
    from ._solve import simulate

    params = _params_from(args)
    sol = simulate(params, args.omega, **_solver_kwargs(args))
    out = {
        "omega": args.omega,
        "beta": args.beta,
        "contact_fraction": float(sol.contact_fraction),
        "max_penetration_m": float(sol.max_penetration),
        "max_normal_force_N": float(sol.max_normal_force),
        "n_contact_changes": int(sol.n_contact_changes),
        "poincare_y1": np.asarray(sol.poincare[:, 1]).tolist(),
        "status": sol.status_name,
    }
    if args.json:
        print(json.dumps(out))
        return
    for key, value in out.items():
        if key == "poincare_y1":
            value = f"{len(value)} samples, last {value[-1]:.6e} m"
        print(f"{key:>20s}  {value}")


def _cmd_first_rub(args):
    from ._grid import first_rub_speed

    params = _params_from(args)
    omegas = np.arange(args.omega_min, args.omega_max + args.step / 2, args.step)
    speed, _ = first_rub_speed(params, omegas, **_solver_kwargs(args))
    out = {"beta": args.beta, "first_rub_omega": None if np.isnan(speed) else speed}
    if args.json:
        print(json.dumps(out))
    elif np.isnan(speed):
        print(f"no rub between {args.omega_min} and {args.omega_max} rad/s")
    else:
        print(f"first rub at {speed:g} rad/s (beta = {args.beta:g})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rotorjax", description="Rotor-casing system under axial load and radial rub."
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="derived model quantities (k_eq, alpha, k_h, stages)")
    _add_model_options(p)
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("simulate", help="one trajectory and its contact diagnostics")
    p.add_argument("--omega", type=float, required=True, help="rotational speed, rad/s")
    _add_model_options(p)
    _add_solver_options(p)
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("first-rub", help="lowest speed with contact, each speed from rest")
    _add_model_options(p)
    _add_solver_options(p)
    p.add_argument("--omega-min", type=float, default=90.0)
    p.add_argument("--omega-max", type=float, default=160.0)
    p.add_argument("--step", type=float, default=1.0)
    p.set_defaults(func=_cmd_first_rub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except ValueError as error:
        print(f"rotorjax: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fig. 6 of the paper, Eq. (18) against a nonlinear FE shaft up to δr = 16 mm:
`python -m studies.fig06 [--quick] [--out DIR]`."""

import json

import numpy as np

import rotorjax as rj
from rotorjax._shaft import (
    beam_column_stiffness,
    galerkin_cubic_stiffness,
    sine_mode_cubic_stiffness,
)

from ._common import BETA_LOADED, diagram, first_rub_settings, main, output_folder, pyplot

RANGE = 0.016  # m, the δr range of the paper's Fig. 6
PAPER_ERROR = 0.0707  # the paper's largest Eq. (18) error against ANSYS in that range


def figure(out, quick=False) -> dict:
    """Eq. (18) against a geometrically nonlinear FE shaft up to δr = 16 mm (Fig. 6), its
    calibration, the cubic term against Galerkin and FE, and the effect on first rub."""
    out = output_folder(out)
    n_elements = 16 if quick else 64
    n_points = 17 if quick else 65
    displacement = np.linspace(0.0, RANGE, n_points)
    small = np.linspace(0.0, 1e-3, n_points)  # same shape: no second compile
    result, curves = {}, {}
    for beta in (0.0, BETA_LOADED):
        params = rj.RotorParams(beta=beta)
        shaft = (params.E, params.r, params.l)
        curve = rj.fe_curve(params, displacement, n_elements=n_elements)
        fitted, report = rj.calibrate(curve, params)
        # FE at small δr: F/δ = k + α0 δ² + O(δ⁴), fitted on (0, 1 mm].
        F_small = np.asarray(rj.fe_curve(params, small, n_elements=n_elements).force)
        _, c1, c0 = np.polyfit(small[1:] ** 2, F_small[1:] / small[1:], 2)
        sine = float(sine_mode_cubic_stiffness(*shaft))
        with_sine = params.replace(alpha_factor=sine / float(params.alpha))
        errors = {
            "eq18": np.asarray(rj.relative_error(params, curve)),
            "calibrated": np.asarray(rj.relative_error(fitted, curve)),
            "sine_alpha": np.asarray(rj.relative_error(with_sine, curve)),
        }
        worst = {k: int(np.argmax(np.abs(v))) for k, v in errors.items()}
        # The last δr up to which Eq. (18) stays within the paper's 7.07% of the FE.
        within = np.abs(errors["eq18"]) <= PAPER_ERROR
        eq18_within_up_to = displacement[np.argmin(within) - 1] if not within.all() else None
        clearance = displacement <= float(params.delta0)
        curves[beta] = (curve, fitted, errors)
        result[f"beta={beta:g}"] = {
            "n_elements": n_elements,
            "fe_force_at_range_N": float(curve.force[-1]),
            "eq18_force_at_range_N": float(params.k_eq * RANGE + params.alpha * RANGE**3),
            # signed, at the worst point
            **{f"max_error_{k}": float(errors[k][worst[k]]) for k in errors},
            **{f"displacement_at_max_{k}_m": float(displacement[worst[k]]) for k in errors},
            "eq18_within_paper_error_up_to_m": None
            if eq18_within_up_to is None
            else float(eq18_within_up_to),
            "max_abs_error_eq18_within_clearance": float(np.abs(errors["eq18"][clearance]).max()),
            "k_eq_factor": float(fitted.k_eq_factor),
            "alpha_factor": float(fitted.alpha_factor),
            "calibration": report.summary(),
            "k_eq_eq16": float(params.k_eq),
            "k_fe_small": float(c0),
            "k_beam_column": float(beam_column_stiffness(*shaft, params.N)),
            "alpha_eq16": float(params.alpha),
            "alpha_sine_galerkin": sine,
            "alpha_linear_shape": float(galerkin_cubic_stiffness(*shaft, params.N)),
            "alpha_fe_small": float(c1),
            "alpha_fe_calibrated": float(fitted.alpha),
            "alpha_eq16_over_fe_small": float(params.alpha / c1),
            "alpha_sine_over_fe_small": float(sine / c1),
        }
        # Downstream: first rub from rest, default against calibrated shaft.
        omegas = np.arange(90.0, 162.0, 6.0) if quick else np.arange(90.0, 161.0)
        kwargs = first_rub_settings(quick)
        result[f"beta={beta:g}"]["first_rub_omega"] = {
            name: rj.first_rub_speed(shaft_params, omegas, **kwargs)[0]
            for name, shaft_params in (("default", params), ("calibrated", fitted))
        }
        result[f"beta={beta:g}"]["natural_frequency"] = {
            "default": float(params.natural_frequency),
            "calibrated": float(fitted.natural_frequency),
        }
    loaded = curves[BETA_LOADED][1]
    result["bifurcation"] = {
        name: diagram(shaft_params, out, f"fig06_bifurcation_{name}", f"β = 0.5, {name} shaft",
                      quick, omega_min=100.0, omega_max=300.0, n_full=41)
        for name, shaft_params in (("default", rj.RotorParams(beta=BETA_LOADED)),
                                   ("calibrated", loaded))
    }  # fmt: skip
    _plot(curves, displacement, out / "fig06.png")
    (out / "fig06.json").write_text(json.dumps(result, indent=1))
    return result


def _plot(curves, displacement, path):
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    mm = displacement * 1e3
    for beta, colour in ((0.0, "C0"), (BETA_LOADED, "C3")):
        curve, fitted, errors = curves[beta]
        base = rj.RotorParams(beta=beta)
        a.plot(mm, np.asarray(curve.force) / 1e3, color=colour, label=f"FE, β = {beta:g}")
        a.plot(mm, (base.k_eq * displacement + base.alpha * displacement**3) / 1e3, "--",
               color=colour, label="Eq. (18)")  # fmt: skip
        a.plot(mm, (fitted.k_eq * displacement + fitted.alpha * displacement**3) / 1e3, ":",
               color=colour, lw=2, label="Eq. (18) calibrated")  # fmt: skip
        for key, style, label in (("eq18", "--", "Eq. (18)"), ("calibrated", ":", "calibrated"),
                                  ("sine_alpha", "-.", "α = EAπ⁴/8l³")):  # fmt: skip
            b.plot(mm[1:], 100 * errors[key][1:], style, color=colour,
                   label=f"{label}, β = {beta:g}")  # fmt: skip
    b.axhline(100 * PAPER_ERROR, color="k", lw=0.6)
    b.text(9.5, 100 * PAPER_ERROR + 0.8, "paper's bound: 7.07%", fontsize="small")
    a.set(xlabel="δr (mm)", ylabel="F (kN)", title="(a) midspan force")
    b.set(xlabel="δr (mm)", ylabel="F_model/F_FE − 1 (%)", title="(b) relative error")
    a.legend(fontsize="x-small", ncol=2)
    b.legend(fontsize="x-small", ncol=2)
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    main(figure="fig06")

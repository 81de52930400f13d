"""The paper's figures as rerunnable studies (Figs. 6 and 8–15), each in quick or full mode.

Each study writes `figNN*.png` and its data (`.nc` or `.json`) to an output folder and
returns a dict of the numbers REPRODUCTION.md quotes.
"""

import json
from pathlib import Path

import numpy as np

from ._bifurcation import bifurcation, class_counts
from ._grid import first_rub_speed
from ._params import RotorParams, with_coating_modulus
from ._solve import Solution, simulate


def last_revolutions(sol: Solution, n: int) -> Solution:
    """The solution with its samples cut to the last `n` recorded revolutions."""
    import equinox as eqx

    per_rev = sol.ys.shape[-2] // sol.poincare.shape[-2]
    keep = min(n, sol.poincare.shape[-2]) * per_rev
    return eqx.tree_at(lambda s: (s.ts, s.ys), sol, (sol.ts[..., -keep:], sol.ys[..., -keep:, :]))


BETA_LOADED = 0.5
SOFT_COATINGS = (10e9, 1e9)  # Pa, Fig. 12
FIG13_MODULI = (210e9, 10e9, 1e9)  # Pa
SUPPORT_STIFFNESSES = (2e6, 200e6)  # N/m, Figs. 14–15


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _diagram_settings(quick, omega_min=100.0, omega_max=900.0, n_full=401):
    if quick:
        return dict(
            values=np.linspace(omega_min, omega_max, 6), n_transient=20, n_record=8,
            samples_per_rev=128, n_lyapunov=10, batch_size=None,
        )  # fmt: skip
    return dict(values=np.linspace(omega_min, omega_max, n_full), batch_size=32)


def _diagram(params, out, stem, title, quick, **range_kwargs):
    from ._plots import plot_bifurcation

    settings = _diagram_settings(quick, **range_kwargs)
    values = settings.pop("values")
    ds = bifurcation(params, values, **settings)
    ds.to_netcdf(out / f"{stem}.nc", engine="h5netcdf")
    fig, ax = plot_bifurcation(ds, color_by="motion")
    ax.set_title(title)
    fig.savefig(out / f"{stem}.png", dpi=110)
    _plt().close(fig)
    return {
        "motion_counts": class_counts(ds, "motion"),
        "converged_share": float(ds.converged.mean()),
        "first_contact_omega": _first(ds.omega.values, ds.max_penetration.values[:, 0] > 0),
    }


def _first(values, mask):
    return float(values[mask].min()) if mask.any() else None


def fig08(out, quick=False):
    """k_eq and α against β in [0, 0.5] (Eq. 16)."""
    import jax

    from ._params import with_field

    betas = np.linspace(0.0, 0.5, 11 if quick else 101)
    params = jax.vmap(lambda b: with_field(RotorParams(), "beta", b))(betas)
    k_eq, alpha = np.asarray(params.k_eq), np.asarray(params.alpha)
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2), constrained_layout=True)
    a.plot(betas, k_eq / 1e6)
    a.set(xlabel="β = N/P0", ylabel="k_eq (MN/m)", title="(a) linear stiffness")
    b.plot(betas, alpha / 1e10)
    b.set(xlabel="β = N/P0", ylabel="α (10¹⁰ N/m³)", title="(b) cubic stiffness")
    fig.savefig(out / "fig08.png", dpi=110)
    plt.close(fig)
    data = {"beta": betas.tolist(), "k_eq": k_eq.tolist(), "alpha": alpha.tolist()}
    (out / "fig08.json").write_text(json.dumps(data))
    return {
        "k_eq_decreasing": bool(np.all(np.diff(k_eq) < 0)),
        "alpha_increasing": bool(np.all(np.diff(alpha) > 0)),
        "k_eq_ratio": float(k_eq[-1] / k_eq[0]),
        "alpha_ratio": float(alpha[-1] / alpha[0]),
    }


FIG06_RANGE = 0.016  # m, the range of the paper's Fig. 6
PAPER_FIG06_ERROR = 0.0707  # the paper's largest Eq. (18) error against ANSYS in that range


def _galerkin_shape_alpha(params):
    """α (N/m³) of von Kármán theory at small δr, using the exact linear (beam-column) shape.

    With the ends held the axial force is uniform, so the membrane energy is
    ½ (EA/l) (½∫w'²)² and, per δr⁴, ½∫w'² = ½ h/g² (δ = g P, ∫w'² = h P², tan forms at
    T = −N): α = EA (h/g²)²/(2l). At N = 0, h/g² = 4.8/l and α = 11.52 EA/l³.
    """
    EI, EA, l, N = (float(x) for x in (params.E * params.I, params.E * params.A, params.l,
                                      params.N))  # fmt: skip
    if N == 0:
        return 11.52 * EA / l**3
    a, k = l / 2, np.sqrt(N / EI)
    u = k * a
    g = (np.tan(u) / k - a) / (2 * N)
    h = 2 * (a - 2 * np.tan(u) / k + (a / 2 + np.sin(2 * u) / (4 * k)) / np.cos(u) ** 2)
    return EA * (h / (4 * N**2) / g**2) ** 2 / (2 * l)


def fig06(out, quick=False):
    """Eq. (18) against a geometrically nonlinear FE shaft up to δr = 16 mm (Fig. 6), its
    calibration, the cubic term against Galerkin and FE, and the effect on first rub."""
    from ._calibrate import calibrate, relative_error
    from ._fe import fe_curve

    n_elements = 16 if quick else 64
    n_points = 17 if quick else 65
    displacement = np.linspace(0.0, FIG06_RANGE, n_points)
    small = np.linspace(0.0, 1e-3, n_points)  # same shape: no second compile
    result, curves = {}, {}
    for beta in (0.0, BETA_LOADED):
        params = RotorParams(beta=beta)
        curve = fe_curve(params, displacement, n_elements=n_elements)
        fitted, report = calibrate(curve, params)
        # FE at small δr: F/δ = k + α0 δ² + O(δ⁴), fitted on (0, 1 mm].
        F_small = np.asarray(fe_curve(params, small, n_elements=n_elements).force)
        _, c1, c0 = np.polyfit(small[1:] ** 2, F_small[1:] / small[1:], 2)
        EA, l = float(params.E * params.A), float(params.l)
        sine = EA * np.pi**4 / (8 * l**3)  # one sine mode, uniform axial force
        with_sine = params.replace(alpha_factor=sine / float(params.alpha))
        errors = {
            "eq18": np.asarray(relative_error(params, curve)),
            "calibrated": np.asarray(relative_error(fitted, curve)),
            "sine_alpha": np.asarray(relative_error(with_sine, curve)),
        }
        worst = {k: int(np.argmax(np.abs(v))) for k, v in errors.items()}
        # The last δr up to which Eq. (18) stays within the paper's 7.07% of the FE.
        within = np.abs(errors["eq18"]) <= PAPER_FIG06_ERROR
        eq18_within_up_to = displacement[np.argmin(within) - 1] if not within.all() else None
        clearance = displacement <= float(params.delta0)
        u = float(params.l) / 2 * np.sqrt(float(params.N) / float(params.E * params.I))
        beam_column = 48 * float(params.E * params.I) / l**3
        if u > 0:
            beam_column /= 3 * (np.tan(u) - u) / u**3
        curves[beta] = (curve, fitted, errors)
        result[f"beta={beta:g}"] = {
            "n_elements": n_elements,
            "fe_force_at_range_N": float(curve.force[-1]),
            "eq18_force_at_range_N": float(
                params.k_eq * FIG06_RANGE + params.alpha * FIG06_RANGE**3
            ),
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
            "k_beam_column": float(beam_column),
            "alpha_eq16": float(params.alpha),
            "alpha_sine_galerkin": float(sine),
            "alpha_linear_shape": float(_galerkin_shape_alpha(params)),
            "alpha_fe_small": float(c1),
            "alpha_fe_calibrated": float(fitted.alpha),
            "alpha_eq16_over_fe_small": float(params.alpha / c1),
            "alpha_sine_over_fe_small": float(sine / c1),
        }
        # Downstream: first rub from rest, default against calibrated shaft.
        omegas = np.arange(90.0, 162.0, 6.0) if quick else np.arange(90.0, 161.0)
        kwargs = dict(n_transient=30, n_record=2) if quick else {}
        result[f"beta={beta:g}"]["first_rub_omega"] = {
            name: first_rub_speed(shaft, omegas, **kwargs)[0]
            for name, shaft in (("default", params), ("calibrated", fitted))
        }
        result[f"beta={beta:g}"]["natural_frequency"] = {
            "default": float(params.natural_frequency),
            "calibrated": float(fitted.natural_frequency),
        }
    loaded = curves[BETA_LOADED][1]
    result["bifurcation"] = {
        name: _diagram(shaft, out, f"fig06_bifurcation_{name}", f"β = 0.5, {name} shaft",
                       quick, omega_min=100.0, omega_max=300.0, n_full=41)
        for name, shaft in (("default", RotorParams(beta=BETA_LOADED)), ("calibrated", loaded))
    }  # fmt: skip

    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
    mm = displacement * 1e3
    for beta, colour in ((0.0, "C0"), (BETA_LOADED, "C3")):
        curve, fitted, errors = curves[beta]
        base = RotorParams(beta=beta)
        a.plot(mm, np.asarray(curve.force) / 1e3, color=colour, label=f"FE, β = {beta:g}")
        a.plot(mm, (base.k_eq * displacement + base.alpha * displacement**3) / 1e3, "--",
               color=colour, label="Eq. (18)")  # fmt: skip
        a.plot(mm, (fitted.k_eq * displacement + fitted.alpha * displacement**3) / 1e3, ":",
               color=colour, lw=2, label="Eq. (18) calibrated")  # fmt: skip
        for key, style, label in (("eq18", "--", "Eq. (18)"), ("calibrated", ":", "calibrated"),
                                  ("sine_alpha", "-.", "α = EAπ⁴/8l³")):  # fmt: skip
            b.plot(mm[1:], 100 * errors[key][1:], style, color=colour,
                   label=f"{label}, β = {beta:g}")  # fmt: skip
    b.axhline(100 * PAPER_FIG06_ERROR, color="k", lw=0.6)
    b.text(9.5, 100 * PAPER_FIG06_ERROR + 0.8, "paper's bound: 7.07%", fontsize="small")
    a.set(xlabel="δr (mm)", ylabel="F (kN)", title="(a) midspan force")
    b.set(xlabel="δr (mm)", ylabel="F_model/F_FE − 1 (%)", title="(b) relative error")
    a.legend(fontsize="x-small", ncol=2)
    b.legend(fontsize="x-small", ncol=2)
    fig.savefig(out / "fig06.png", dpi=100)
    plt.close(fig)
    (out / "fig06.json").write_text(json.dumps(result, indent=1))
    return result


def fig09(out, quick=False):
    """Bifurcation diagrams 100–900 rad/s without (a) and with (b) axial load N = 0.5 P0."""
    return {
        "a": _diagram(RotorParams(), out, "fig09a", "(a) β = 0", quick),
        "b": _diagram(RotorParams(beta=BETA_LOADED), out, "fig09b", "(b) β = 0.5", quick),
    }


def fig10(out, quick=False):
    """Refined diagrams over 100–200 rad/s, without and with axial load."""
    kw = dict(omega_min=100.0, omega_max=200.0, n_full=201)
    return {
        "a": _diagram(RotorParams(), out, "fig10a", "(a) β = 0", quick, **kw),
        "b": _diagram(RotorParams(beta=BETA_LOADED), out, "fig10b", "(b) β = 0.5", quick, **kw),
    }


def _first_rub_views(cases, out, stem, quick):
    """First-rub speed of each (label, params, omegas) case, then its orbit and waveform."""
    from ._analysis import rub_form
    from ._plots import plot_orbit, plot_waveform

    plt = _plt()
    fig, axes = plt.subplots(2, len(cases), figsize=(4.2 * len(cases), 7), constrained_layout=True)
    result = {}
    # 256 steps per revolution even when quick: k_s = 200 MN/m needs at least 105.
    kwargs = dict(n_transient=30, n_record=2) if quick else {}
    for col, (label, params, omegas) in enumerate(cases):
        speed, _ = first_rub_speed(params, omegas, **kwargs)
        if np.isnan(speed):
            result[label] = {"first_rub_omega": None}
            continue
        sol = simulate(params, speed, **kwargs)
        tail = last_revolutions(sol, 8)
        plot_orbit(tail, params, ax=axes[0, col])
        axes[0, col].set_title(f"{label}: ω = {speed:g} rad/s")
        plot_waveform(tail, params, axes=[axes[1, col], axes[1, col]])
        axes[1, col].set_ylabel("y1 and δ (mm)")
        result[label] = {
            "first_rub_omega": speed,
            "rub_form": rub_form(sol),
            "contact_fraction": float(sol.contact_fraction),
            "max_penetration_m": float(sol.max_penetration),
            "max_normal_force_N": float(sol.max_normal_force),
        }
    fig.savefig(out / f"{stem}.png", dpi=110)
    plt.close(fig)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=1))
    return result


def fig11(out, quick=False):
    """First rub without and with axial load: speed, orbit, waveform and rub form."""
    cases = [
        ("beta=0", RotorParams(), np.arange(134.0, 146.0)),
        ("beta=0.5", RotorParams(beta=BETA_LOADED), np.arange(95.0, 107.0)),
    ]
    return _first_rub_views(cases, out, "fig11", quick)


def fig12(out, quick=False):
    """β = 0.5 with soft coatings (10 and 1 GPa), under both k_h conventions (SPEC §2.1)."""
    result = {}
    for convention in ("internal", "external"):
        for E in SOFT_COATINGS:
            params = with_coating_modulus(
                RotorParams(beta=BETA_LOADED, k_h_convention=convention), E
            )
            stem = f"fig12_{convention}_{E / 1e9:g}GPa"
            title = f"β = 0.5, E1 = E2 = {E / 1e9:g} GPa, k_h {convention}"
            result[stem] = _diagram(params, out, stem, title, quick, omega_max=500.0, n_full=201)
    return result


def fig13(out, quick=False):
    """Whirl orbits at ω = 148 rad/s, β = 0.5, for 210, 10 and 1 GPa, both conventions."""
    from ._analysis import rub_form
    from ._plots import plot_orbit

    plt = _plt()
    kwargs = dict(n_transient=30, n_record=4, samples_per_rev=64) if quick else {}
    fig, axes = plt.subplots(2, 3, figsize=(12, 8), constrained_layout=True)
    result = {}
    for row, convention in enumerate(("internal", "external")):
        for col, E in enumerate(FIG13_MODULI):
            params = with_coating_modulus(
                RotorParams(beta=BETA_LOADED, k_h_convention=convention), E
            )
            sol = simulate(params, 148.0, **kwargs)
            plot_orbit(last_revolutions(sol, 16), params, ax=axes[row, col])
            axes[row, col].set_title(f"{E / 1e9:g} GPa, k_h {convention}")
            amplitude = np.hypot(np.asarray(sol.ys[:, 0]), np.asarray(sol.ys[:, 1]))
            result[f"{convention}_{E / 1e9:g}GPa"] = {
                "rub_form": rub_form(sol),
                "max_radius_m": float(amplitude.max()),
                "contact_fraction": float(sol.contact_fraction),
                "k_h": float(params.k_h),
            }
    fig.savefig(out / "fig13.png", dpi=110)
    plt.close(fig)
    (out / "fig13.json").write_text(json.dumps(result, indent=1))
    return result


def fig14(out, quick=False):
    """Bifurcation diagrams at β = 0.5 for k_s = 2 and 200 MN/m."""
    return {
        f"k_s={k / 1e6:g}MN/m": _diagram(
            RotorParams(beta=BETA_LOADED, k_s=k),
            out,
            f"fig14_{k / 1e6:g}MNm",
            f"β = 0.5, k_s = {k / 1e6:g} MN/m",
            quick,
        )
        for k in SUPPORT_STIFFNESSES
    }


def fig15(out, quick=False):
    """First rub at β = 0.5 for k_s = 2 and 200 MN/m."""
    cases = [
        (f"k_s={k / 1e6:g}MN/m", RotorParams(beta=BETA_LOADED, k_s=k), np.arange(95.0, 107.0))
        for k in SUPPORT_STIFFNESSES
    ]
    return _first_rub_views(cases, out, "fig15", quick)


# --- beyond the paper: sensitivity maps ----------------------------------------------------

SENSITIVITY_SETTINGS = dict(n_transient=300, n_record=16, steps_per_rev=128)
SENSITIVITY_SEED_OMEGA = 500.0  # rad/s: a stable period-1 full annular rub at β = 0


def sensitivity_maps(out, quick=False):
    """Log-sensitivities of the period-1 full annular rub at β = 0 to the coating modulus
    (E1 = E2) and the support stiffness k_s, over (ω, E_coating) and (ω, k_s) maps."""
    from ._sensitivity import sensitivity_map

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params = RotorParams()
    seed = simulate(params, SENSITIVITY_SEED_OMEGA, n_transient=600, n_record=2,
                    samples_per_rev=128).poincare[-1]  # fmt: skip
    if quick:
        omegas, moduli, stiffnesses = [480.0, 500.0], [1e9, 210e9], [18e6, 20e6]
        responses = ("max_normal_force",)
    else:
        omegas = np.linspace(420.0, 560.0, 29)
        moduli, stiffnesses = np.geomspace(1e9, 210e9, 12), np.geomspace(2e6, 200e6, 13)
        responses = ("max_normal_force", "mean_amplitude")
    maps, result = {}, {}
    for response in responses:
        for axis, values, wrt in (("E_coating", moduli, "E_coating"), ("k_s", stiffnesses, "k_s")):
            ds = sensitivity_map(params, {"omega": omegas, axis: values}, response=response,
                                 wrt=("E_coating", "k_s"), y0=seed,
                                 **SENSITIVITY_SETTINGS)  # fmt: skip
            ds.to_netcdf(out / f"sensitivity_{response}_{axis}.nc", engine="h5netcdf")
            maps[response, axis] = ds
            dlog = ds[f"dlog_{wrt}"].where(ds.converged)
            result[f"{response}/{axis}"] = {
                "points": int(ds.value.size),
                "converged": int(ds.converged.sum()),
                "stable": int(ds.stable.sum()),
                f"dlog_{wrt}_min": float(dlog.min()),
                f"dlog_{wrt}_max": float(dlog.max()),
            }
    _plot_sensitivity_maps(maps, responses, out / "sensitivity_maps.png")
    (out / "sensitivity_maps.json").write_text(json.dumps(result, indent=1))
    return result


def _plot_sensitivity_maps(maps, responses, path):
    plt = _plt()
    fig, axes = plt.subplots(len(responses), 2, figsize=(10, 3.6 * len(responses)), squeeze=False)
    for row, response in enumerate(responses):
        for col, (axis, wrt, label) in enumerate(
            (("E_coating", "E_coating", "E1 = E2 (Pa)"), ("k_s", "k_s", "k_s (N/m)"))
        ):
            ds, ax = maps[response, axis], axes[row, col]
            dlog = ds[f"dlog_{wrt}"].where(ds.converged).transpose(axis, "omega")
            # Near folds and contact loss R → 0 and d ln R blows up: clip the colours there.
            low, high = np.nanpercentile(dlog.values, [2, 98]) if dlog.notnull().any() else (0, 1)
            mesh = ax.pcolormesh(ds.omega, ds[axis], dlog, shading="nearest", cmap="viridis",
                                 vmin=low, vmax=high)  # fmt: skip
            unstable = (ds.converged & ~ds.stable).transpose(axis, "omega")
            w, v = np.meshgrid(ds.omega, ds[axis])
            ax.plot(w[unstable.values], v[unstable.values], "x", color="red", ms=4)
            ax.set_yscale("log")
            ax.set(xlabel="ω (rad/s)", ylabel=label, title=f"d ln({response}) / d ln {wrt}")
            fig.colorbar(mesh, ax=ax)
    fig.suptitle(
        "period-1 rub orbits from the ω = 500 rad/s full annular rub, β = 0\n"
        "(blank: no orbit found; x: unstable; colours clipped to the 2–98% range)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


STUDIES = {"6": fig06, "8": fig08, "9": fig09, "10": fig10, "11": fig11, "12": fig12, "13": fig13,
           "14": fig14, "15": fig15}  # fmt: skip


def reproduce(figures=None, out="studies/out", quick=False) -> dict:
    """Run the studies for `figures` (e.g. ["9", "11"]; default all) into `out`."""
    figures = list(STUDIES) if not figures else [str(f).removeprefix("fig") for f in figures]
    unknown = [f for f in figures if f not in STUDIES]
    if unknown:
        raise ValueError(f"unknown figure(s) {unknown}: choose from {', '.join(STUDIES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = {f"fig{f}": STUDIES[f](out, quick=quick) for f in figures}
    (out / f"summary{'_quick' if quick else ''}.json").write_text(json.dumps(summary, indent=1))
    return summary


def study_main(figure: str, argv=None) -> None:
    """Command line of one study script: `python studies/figNN.py [--quick] [--out DIR]`."""
    import argparse

    parser = argparse.ArgumentParser(description=STUDIES[figure].__doc__)
    parser.add_argument("--quick", action="store_true", help="coarse grid, short runs")
    parser.add_argument("--out", default="studies/out", help="folder for the PNG and data")
    args = parser.parse_args(argv)
    print(json.dumps(reproduce([figure], out=args.out, quick=args.quick), indent=1))

"""What the figure modules share: settings, the diagram and first-rub views, the registry of
figures and the runner that writes `summary.json`."""

import argparse
import importlib
import json
import warnings
from pathlib import Path

import equinox as eqx
import numpy as np

import rotorjax as rj

#: Where the figures go by default (git-ignored).
DEFAULT_OUT = Path(__file__).resolve().parent / "out"

#: The paper's figures, in the order they run when none are named.
FIGURES = ("fig06", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15")
#: Studies beyond the paper: run only when named.
EXTRAS = ("sensitivity_maps", "ks_design", "basins", "friction")

BETA_LOADED = 0.5  # N/P0 of the loaded cases
SUPPORT_STIFFNESSES = (2e6, 200e6)  # N/m, Figs. 14–15


# --- settings ------------------------------------------------------------------------------


def diagram_settings(quick: bool, omega_min=100.0, omega_max=900.0, n_full=401) -> dict:
    """`rj.bifurcation` keywords, `values` (ω, rad/s) included, of a diagram over
    [omega_min, omega_max]: 6 speeds and short runs when quick, else `n_full` speeds."""
    if quick:
        return dict(
            values=np.linspace(omega_min, omega_max, 6), n_transient=20, n_record=8,
            samples_per_rev=128, n_lyapunov=10, batch_size=None,
        )  # fmt: skip
    return dict(values=np.linspace(omega_min, omega_max, n_full))


def first_rub_settings(quick: bool) -> dict:
    """`rj.first_rub_speed` / `rj.simulate` keywords: 30 transient and 2 recorded revolutions
    when quick, else the defaults (300 and 64). 256 steps per revolution either way:
    k_s = 200 MN/m needs at least 105."""
    return dict(n_transient=30, n_record=2) if quick else {}


# --- helpers -------------------------------------------------------------------------------


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def output_folder(out) -> Path:
    """`out` as a Path, created if missing."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def last_revolutions(sol: rj.Solution, n: int) -> rj.Solution:
    """The solution with its samples cut to the last `n` recorded revolutions."""
    per_rev = sol.ys.shape[-2] // sol.poincare.shape[-2]
    keep = min(n, sol.poincare.shape[-2]) * per_rev
    return eqx.tree_at(lambda s: (s.ts, s.ys), sol, (sol.ts[..., -keep:], sol.ys[..., -keep:, :]))


def first_true(values, mask):
    """The smallest of `values` where `mask` holds, or None."""
    return float(values[mask].min()) if mask.any() else None


def branch_settings(quick: bool) -> dict:
    """`rj.continuation` keywords of a study's synchronous branch: coarser steps when quick."""
    return dict(steps_per_rev=128, ds_max=0.1, max_points=400) if quick else {}


def diagram(params: rj.RotorParams, out: Path, stem: str, title: str, quick: bool,
            branch: bool = False, **range_kwargs) -> dict:  # fmt: skip
    """A bifurcation diagram against ω, coloured by motion type: writes `stem`.nc and .png and
    returns the motion counts, the converged share and the first speed with contact. With
    `branch`, the synchronous orbit continued over the same range (`rj.continuation`, from
    the lowest speed) is drawn over it, stable solid and unstable dashed, and its special
    points are returned too."""
    settings = diagram_settings(quick, **range_kwargs)
    values = settings.pop("values")
    ds = rj.bifurcation(params, values, **settings)
    ds.to_netcdf(out / f"{stem}.nc", engine="h5netcdf")
    fig, ax = rj.plot_bifurcation(ds, color_by="motion")
    result = {
        "motion_counts": rj.class_counts(ds, "motion"),
        "converged_share": float(ds.converged.mean()),
        "first_contact_omega": first_true(ds.omega.values, ds.max_penetration.values[:, 0] > 0),
    }
    if branch:
        result["branch"] = _overlay_branch(params, values, ax, quick)
    ax.set_title(title)
    fig.savefig(out / f"{stem}.png", dpi=110)
    pyplot().close(fig)
    return result


def _overlay_branch(params, values, ax, quick):
    """The synchronous branch over `values`' range drawn on `ax`; its special points, or
    the reason there is no branch (a seed that did not converge is reported, not raised)."""
    try:
        with warnings.catch_warnings():  # a branch that ends early is reported below
            warnings.simplefilter("ignore", UserWarning)
            branch = rj.continuation(params, "omega", float(values.min()), float(values.max()),
                                     **branch_settings(quick))  # fmt: skip
    except ValueError as error:
        return {"error": str(error)}
    rj.plot_branch(branch, y="strobe", state="y1", ax=ax)
    return {
        "n_points": int(branch.sizes["point"]),
        "reached_stop": bool(branch.attrs["reached_stop"]),
        "special_points": [
            {"type": str(kind), "omega": float(value), "stable_after": bool(after)}
            for kind, value, after in zip(
                branch.special_type.values,
                branch.special_value.values,
                branch.stable_after.values,
                strict=True,
            )
        ],
    }


def first_rub_views(cases, out: Path, stem: str, quick: bool) -> dict:
    """First-rub speed (rad/s) of each (label, params, omegas) case, then its orbit and
    waveform there: writes `stem`.png and .json and returns the JSON's content."""
    plt = pyplot()
    fig, axes = plt.subplots(2, len(cases), figsize=(4.2 * len(cases), 7), constrained_layout=True)
    result = {}
    kwargs = first_rub_settings(quick)
    for col, (label, params, omegas) in enumerate(cases):
        speed, _ = rj.first_rub_speed(params, omegas, **kwargs)
        if np.isnan(speed):
            result[label] = {"first_rub_omega": None}
            continue
        sol = rj.simulate(params, speed, **kwargs)
        tail = last_revolutions(sol, 8)
        rj.plot_orbit(tail, params, ax=axes[0, col])
        axes[0, col].set_title(f"{label}: ω = {speed:g} rad/s")
        rj.plot_waveform(tail, params, axes=[axes[1, col], axes[1, col]])
        axes[1, col].set_ylabel("y1 and δ (mm)")
        result[label] = {
            "first_rub_omega": speed,
            "rub_form": rj.rub_form(sol),
            "contact_fraction": float(sol.contact_fraction),
            "max_penetration_m": float(sol.max_penetration),
            "max_normal_force_N": float(sol.max_normal_force),
        }
    fig.savefig(out / f"{stem}.png", dpi=110)
    plt.close(fig)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=1))
    return result


# --- the registry and the runner -----------------------------------------------------------


def _canonical(name) -> str | None:
    name = str(name).strip().lower()
    if name in FIGURES + EXTRAS:
        return name
    number = name.removeprefix("fig")
    if number.isdigit() and f"fig{int(number):02d}" in FIGURES:
        return f"fig{int(number):02d}"
    return None


def figure_names(names=None) -> list[str]:
    """The module names of `names` ("fig09", "fig9" or "9"; "sensitivity_maps"), in order and
    without repeats; all of `FIGURES` when none are given. Raises ValueError on unknown names."""
    if not names:
        return list(FIGURES)
    unknown = [str(n) for n in names if _canonical(n) is None]
    if unknown:
        raise ValueError(
            f"unknown figure(s) {', '.join(unknown)}: choose from {', '.join(FIGURES + EXTRAS)} "
            "(or the figure numbers 6, 8–15)"
        )
    return list(dict.fromkeys(_canonical(n) for n in names))


def figure_function(name: str):
    """The `figure(out, quick=False) -> dict` of the study module `name`."""
    return importlib.import_module(f".{name}", __package__).figure


def summary_key(name: str) -> str:
    """The study's key in `summary.json`: "fig9" for fig09, as before; else the name."""
    return f"fig{int(name[3:])}" if name in FIGURES else name


def run(names=None, out=DEFAULT_OUT, quick: bool = False) -> dict:
    """Run the studies `names` (default: all of `FIGURES`) into `out` and write their results to
    `summary.json` (`summary_quick.json` when quick) there; returns the summary."""
    names = figure_names(names)  # before any compute
    out = output_folder(out)
    summary = {summary_key(name): figure_function(name)(out, quick=quick) for name in names}
    (out / f"summary{'_quick' if quick else ''}.json").write_text(json.dumps(summary, indent=1))
    return summary


def main(argv=None, figure: str | None = None) -> None:
    """Command line: `python -m studies [FIGURE ...]`, or `python -m studies.<figure>` when
    `figure` is given. Prints the summary as JSON; unknown names exit with status 2."""
    if figure is None:
        parser = argparse.ArgumentParser(
            prog="python -m studies", description="Rerun the paper's figures."
        )
        parser.add_argument(
            "figures", nargs="*", metavar="FIGURE",
            help=f"{', '.join(FIGURES + EXTRAS)}; 9 or fig9 work too "
            "(default: Figs. 6 and 8–15)",
        )  # fmt: skip
    else:
        doc = figure_function(figure).__doc__
        parser = argparse.ArgumentParser(prog=f"python -m studies.{figure}", description=doc)
    parser.add_argument("--quick", action="store_true", help="coarse grids, short runs")
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help="folder for the PNGs and data (studies/out)"
    )
    args = parser.parse_args(argv)
    try:
        names = figure_names([figure] if figure else args.figures)
    except ValueError as error:
        parser.error(str(error))
    print(json.dumps(run(names, out=args.out, quick=args.quick), indent=1))

"""Beyond the paper: does the dry whip survive a friction law that follows the slip?
`python -m studies.friction [--quick] [--out DIR]`.

Compares `friction="paper"` (Eq. 24: F_T = μ F_N against the spin, whatever the whirl does)
with `friction="slip"` (against the slip speed v_s = R1 ω + the tangential relative velocity
at the contact point, SPEC §5) on three things: Fig. 9's diagrams (β = 0 and 0.5), the
share of disturbances that end in dry whip against ω, and the synchronous branch's
stability. The slip can only change an answer where it reverses or nearly stops, so the
study also reports the smallest slip ratio v_s / (R1 ω) met at the Poincaré points: the
paper's law is the slip law wherever that ratio stays above slip_width / (R1 ω).
"""

import json
import time
import warnings

import numpy as np

import rotorjax as rj

from ._common import (
    BETA_LOADED,
    branch_settings,
    diagram_settings,
    main,
    output_folder,
    pyplot,
)
from .basins import QUICK_SETTINGS, _by_name, disturbances

LAWS = ("paper", "slip")
#: The attractor names of a backward full annular rub (`rotorjax.attractor_name`).
BACKWARD = ("dry_whip", "dry_whirl")
#: Table 1's disc, and a small rubbing radius (a seal-like rub, the clearance kept): there
#: the whip's whirl speed is near R1 ω / δ and the slip can stop or reverse.
DISCS = {"R1 = 300 mm": {}, "R1 = 10 mm": dict(R1=0.01, R2=0.0125)}
#: The basin sweep's settings (full mode): 1000 revolutions settle the whip (it is reached
#: within a few hundred) though not every deep synchronous rub (`studies.basins`).
BASIN_SETTINGS = dict(n_transient=1000, n_record=16, samples_per_rev=128, lyapunov=False)
#: Quick mode: the basins study's quick settings and start count, so that the paper law's
#: programs compiled there serve here too.
QUICK_BASIN_SETTINGS = QUICK_SETTINGS
QUICK_STARTS = 9


def slip_ratio(poincare, params, omega):
    """v_s / (R1 ω) at every Poincaré point (…, revolution, 8) of speed `omega` (…,)."""
    y = np.asarray(poincare)
    dz, dy = y[..., 0] - y[..., 2], y[..., 1] - y[..., 3]
    dvz, dvy = y[..., 4] - y[..., 6], y[..., 5] - y[..., 7]
    R1 = float(params.R1)
    omega = np.asarray(omega)[..., None]
    v_s = rj.equations.slip_speed(dz, dy, dvz, dvy, R1, omega)
    return np.asarray(v_s) / (R1 * omega)


def _diagrams(beta, quick):
    """Both laws' diagrams at `beta`: {law: dataset}."""
    settings = diagram_settings(quick)
    values = settings.pop("values")
    return {law: rj.bifurcation(rj.RotorParams(beta=beta, friction=law), values, **settings)
            for law in LAWS}  # fmt: skip


def _compare_diagrams(by_law) -> dict:
    paper, slip = by_law["paper"], by_law["slip"]
    same_motion = paper.motion.values == slip.motion.values
    same_rub = paper.rub_form.values == slip.rub_form.values
    strobe_gap = np.nanmax(np.abs(paper.strobe.values - slip.strobe.values))
    ratio = {law: slip_ratio(ds.poincare.values, rj.RotorParams(), ds.omega.values[:, None])
             for law, ds in by_law.items()}  # fmt: skip
    return {
        "n_speeds": int(paper.sizes["omega"]),
        "motion_counts": {law: rj.class_counts(ds, "motion") for law, ds in by_law.items()},
        "same_motion_share": float(same_motion.mean()),
        "same_rub_form_share": float(same_rub.mean()),
        "max_strobe_difference_m": float(strobe_gap),
        "min_slip_ratio": {law: float(np.nanmin(r)) for law, r in ratio.items()},
    }


def _branches(beta, quick):
    """The synchronous branch 90–900 rad/s under both laws: {law: dataset or error}."""
    out = {}
    for law in LAWS:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                out[law] = rj.continuation(rj.RotorParams(beta=beta, friction=law), "omega",
                                           90.0, 900.0, **branch_settings(quick))  # fmt: skip
        except ValueError as error:
            out[law] = str(error)
    return out


def _branch_summary(branch) -> dict:
    if isinstance(branch, str):
        return {"error": branch}
    omega = branch[branch.attrs["param"]].values
    invalid = ~branch.valid.values
    return {
        "n_points": int(branch.sizes["point"]),
        "stable_share": float(branch.stable.mean()),
        # Where the branch first leaves the validity envelope, and by which limits.
        "first_invalid_omega": float(omega[invalid][0]) if invalid.any() else None,
        "first_invalid_max_radius_m": (
            float(branch.max_radius.values[invalid][0]) if invalid.any() else None
        ),
        "violations": rj.violation_names(np.bitwise_or.reduce(branch.violations.values)),
        "special_points": [
            {"type": str(kind), "omega": round(float(value), 3)}
            for kind, value in zip(
                branch.special_type.values, branch.special_value.values, strict=True
            )
        ],
    }


def figure(out, quick=False) -> dict:
    """Fig. 9 under both friction laws (β = 0, 0.5), the dry-whip fraction of random
    disturbances against ω (β = 0) under both, and the synchronous branch under both."""
    out = output_folder(out)
    t0 = time.perf_counter()
    plt = pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(12, 12), constrained_layout=True)
    result = {"laws": LAWS, "slip_width_m_s": float(rj.RotorParams().slip_width)}

    for ax, beta in zip(axes[0], (0.0, BETA_LOADED), strict=True):
        by_law = _diagrams(beta, quick)
        result[f"fig09/beta={beta:g}"] = _compare_diagrams(by_law)
        for law, style in zip(LAWS, (dict(s=9, c="0.2"), dict(s=2, c="tab:orange")), strict=True):
            ds = by_law[law]
            omega = np.broadcast_to(ds.omega.values[:, None, None], ds.strobe.shape)
            ax.scatter(omega.ravel(), ds.strobe.values.ravel() * 1e3, label=law, lw=0, **style)
        ax.set(xlabel="ω (rad/s)", ylabel="y1 at t = kT (mm)", title=f"Fig. 9, β = {beta:g}")
        ax.legend(title="friction", markerscale=3)

    settings = QUICK_BASIN_SETTINGS if quick else BASIN_SETTINGS
    starts, _ = disturbances(QUICK_STARTS if quick else 48)
    omegas = np.linspace(150.0, 900.0, 3 if quick else 16)
    for ax, (case, disc) in zip(axes[1], DISCS.items(), strict=True):
        summary = {"n_starts": len(starts), "settings": settings, "disc": disc}
        for law, marker in zip(LAWS, ("o-", "s--"), strict=True):
            params = rj.RotorParams(friction=law, **disc)
            fractions = rj.basin_fractions(params, "omega", omegas, starts, **settings)
            shares = {name: _fraction_named(fractions, name) for name in BACKWARD}
            ratio = _backward_slip_ratio(fractions, params)
            summary[law] = {
                "omega": omegas.tolist(),
                **{k: v.tolist() for k, v in shares.items()},
                "unsettled": fractions.unsettled_fraction.values.tolist(),
                "backward_slip_ratio": [None if np.isnan(r) else float(r) for r in ratio],
                "fractions": [_by_name(fractions, i) for i in range(omegas.size)],
            }
            for name, share in shares.items():
                if law == "paper" or share.any():
                    ax.plot(omegas, share, marker, label=f"{name}, {law}")
            axes[2, 1].plot(omegas, ratio, marker, label=f"{case}, {law}")
        result[f"basins/beta=0/{case}"] = summary
        ax.set(xlabel="ω (rad/s)", ylabel="fraction of the starts", ylim=(-0.05, 1.05),
               title=f"β = 0, {case}: {len(starts)} random disturbances per speed")  # fmt: skip
        ax.legend(fontsize=8)
    axes[2, 1].axhline(0.0, color="0.5", lw=0.8)
    axes[2, 1].set(xlabel="ω (rad/s)", ylabel="mean v_s / (R1 ω)",
                   title="slip ratio of the backward whirl (0: rolling)")  # fmt: skip
    axes[2, 1].legend(fontsize=8)

    ax = axes[2, 0]
    branches = _branches(0.0, quick)
    for law, branch in branches.items():
        result.setdefault("branch/beta=0", {})[law] = _branch_summary(branch)
    if not isinstance(branches["paper"], str):
        rj.plot_branch(branches["paper"], y="max_radius", ax=ax)
    if not isinstance(branches["slip"], str):
        slip = branches["slip"]
        omega = slip[slip.attrs["param"]].values
        ax.plot(omega, slip.max_radius.values * 1e3, ":", color="tab:orange", lw=2,
                label="slip law")  # fmt: skip
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_title("synchronous branch, β = 0: paper law, slip law dotted")

    fig.savefig(out / "friction.png", dpi=80)
    plt.close(fig)
    result["seconds"] = round(time.perf_counter() - t0, 1)
    (out / "friction.json").write_text(json.dumps(result, indent=1))
    return result


def _fraction_named(fractions, name) -> np.ndarray:
    """The share of the starts in attractors called `name`, at every value."""
    labels, names = fractions.label.values, fractions.name.values
    share = np.zeros(labels.shape[0])
    for i in range(labels.shape[0]):
        settled = labels[i] >= 0
        share[i] = np.mean(settled & (names[i][np.where(settled, labels[i], 0)] == name))
    return share


def _backward_slip_ratio(fractions, params) -> np.ndarray:
    """The mean slip ratio v_s/(R1 ω) of the most common backward whirl (dry whip or
    whirl) at every value (NaN where there is none)."""
    param = fractions.attrs["param"]
    ratio = np.full(fractions.sizes[param], np.nan)
    for i, omega in enumerate(fractions[param].values):
        row = fractions.isel({param: i})
        backward = np.isin(row.name.values, BACKWARD) & (row["count"].values > 0)
        if backward.any():
            best = int(np.argmax(np.where(backward, row["count"].values, -1)))
            ratio[i] = np.nanmean(slip_ratio(row.poincare.values[best], params, omega))
    return ratio


if __name__ == "__main__":
    main(figure="friction")

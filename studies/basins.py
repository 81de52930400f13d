"""Beyond the paper, basins of attraction: which motion plausible disturbances lead to, and
how often: `python -m studies.basins [--quick] [--out DIR]`.

The disturbance set ("plausible disturbances", `disturbances`): `N_STARTS` random states
(`rj.random_disturbances`), half "near" (disc displaced up to 3 δ0 = 7.5 mm) and half "far"
(up to 30 mm, about the dry-whip orbit), each component uniform in ±scale: disc velocity
±1 m/s, casing displaced ±δ0/10 = 0.25 mm and moving ±0.1 m/s. The same starts are used at
every speed and support stiffness.
"""

import json
import time
import warnings

import numpy as np

import rotorjax as rj

from ._common import BETA_LOADED, main, output_folder, pyplot

DELTA0 = 2.5e-3  # m, the clearance of Table 1
N_STARTS = 100  # random disturbances per speed (full mode), half near and half far
#: The disturbance scales (m, m/s) of the two halves of the start set.
NEAR = dict(disc_position=3 * DELTA0, disc_velocity=1.0, casing_position=DELTA0 / 10,
            casing_velocity=0.1)  # fmt: skip
FAR = dict(NEAR, disc_position=30e-3)
#: `rj.basins` settings, full mode. The deep synchronous full annular rub converges slowly
#: (Poincaré gaps shrink by about 0.995 a revolution at 500 rad/s, β = 0): after 300 or
#: 1000 revolutions it is still "aperiodic", after 2000 partly "period_5" (the settling
#: gaps of a complex multiplier pair), after 3000 synchronous; hence 3000.
SETTINGS = dict(n_transient=3000, n_record=16, samples_per_rev=128, lyapunov=True)
QUICK_SETTINGS = dict(n_transient=100, n_record=8, samples_per_rev=64, lyapunov=False)
IMAGE_OMEGA = 500.0  # rad/s, β = 0: dry whip and two synchronous rubs coexist
IMAGE_RADIUS = 30e-3  # m, the half-width of the image's disc-displacement grid
KS_OMEGA = 500.0  # rad/s, of the k_s sweep at β = 0.5


def disturbances(n: int) -> tuple[np.ndarray, np.ndarray]:
    """`n` starts (m, m/s): the first n // 2 `NEAR`, the rest `FAR`; and the mask of the
    near ones."""
    near = rj.random_disturbances(n // 2, seed=1, **NEAR)
    far = rj.random_disturbances(n - n // 2, seed=2, **FAR)
    return np.concatenate([near, far]), np.arange(n) < n // 2


def figure(out, quick=False) -> dict:
    """Basin fractions of every attractor against ω (150–900 rad/s) for β = 0 and 0.5, with
    the run-up and run-down from rest on the same axes; against k_s (2–200 MN/m) at
    500 rad/s, β = 0.5; and a basin image over the disc's starting position at 500 rad/s,
    β = 0, with the synchronous rub orbit continued from it marked."""
    out = output_folder(out)
    t0 = time.perf_counter()
    settings = QUICK_SETTINGS if quick else SETTINGS
    starts, near = disturbances(9 if quick else N_STARTS)
    omegas = np.linspace(150.0, 900.0, 3 if quick else 26)
    stiffnesses = np.geomspace(2e6, 200e6, 3 if quick else 9)
    plt = pyplot()
    result = {
        "settings": {**settings, "n_starts": len(starts), "n_near": int(near.sum()),
                     "near": NEAR, "far": FAR, "seeds": {"near": 1, "far": 2}},
    }  # fmt: skip

    fig, axes = plt.subplots(2, 1, figsize=(10, 8), constrained_layout=True)
    for ax, beta in zip(axes, (0.0, BETA_LOADED), strict=True):
        params = rj.RotorParams(beta=beta)
        fractions = rj.basin_fractions(params, "omega", omegas, starts, **settings)
        hyst = rj.hysteresis(params, "omega", omegas, **settings)
        rj.plot_basin_fractions(fractions, hysteresis=hyst, ax=ax)
        ax.set_title(f"β = {beta:g}: {len(starts)} disturbances per speed")
        result[f"omega/beta={beta:g}"] = _summary(fractions, hyst, near)
    fig.savefig(out / "basins_omega.png", dpi=110)
    plt.close(fig)

    params = rj.RotorParams(beta=BETA_LOADED)
    fractions = rj.basin_fractions(params, "k_s", stiffnesses, starts, omega=KS_OMEGA, **settings)
    hyst = None if quick else rj.hysteresis(params, "k_s", stiffnesses, omega=KS_OMEGA, **settings)
    fig, ax = rj.plot_basin_fractions(fractions, hysteresis=hyst)
    fig.set_size_inches(10, 4.2)
    ax.set_xscale("log")
    ax.set_title(f"β = {BETA_LOADED:g}, ω = {KS_OMEGA:g} rad/s: {len(starts)} disturbances each")
    fig.savefig(out / "basins_k_s.png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    result[f"k_s/beta={BETA_LOADED:g}/omega={KS_OMEGA:g}"] = _summary(fractions, hyst, near)

    result["image"] = _image(out, quick, settings)
    result["seconds"] = round(time.perf_counter() - t0, 1)
    (out / "basins.json").write_text(json.dumps(result, indent=1))
    return result


def _by_name(fractions, i, mask=None) -> dict:
    """{attractor name: fraction} at value index `i`, over the starts in `mask` (all: None);
    attractors of the same name are summed, unsettled and failed included where present."""
    labels = fractions.label.values[i]
    mask = np.ones(labels.size, bool) if mask is None else mask
    names = fractions.name.values[i]
    shares = {}
    for label in np.unique(labels[mask]):
        name = {-1: "unsettled", -2: "failed"}.get(int(label)) or str(names[label])
        shares[name] = shares.get(name, 0.0) + float(np.mean(labels[mask] == label))
    return dict(sorted(shares.items(), key=lambda kv: -kv[1]))


def _present(fractions, i) -> list[dict]:
    """The attractors present at value index `i`: id, name, fraction, motion type
    (`rj.MOTIONS`; None without a Lyapunov exponent), whirl frequency ratio (multiples of ω)
    and mean radius (mm)."""
    row = fractions.isel({fractions.attrs["param"]: i})
    return [
        {"id": int(a), "name": str(r.name.values), "fraction": float(r.fraction),
         "motion": rj.MOTIONS[int(r.motion)] if int(r.motion) >= 0 else None,
         "whirl_frequency_ratio": round(float(r.whirl_frequency_ratio), 4),
         "mean_radius_mm": round(float(r.mean_radius) * 1e3, 3)}
        for a in row.attractor.values[row["count"].values > 0]
        for r in [row.sel(attractor=a)]
    ]  # fmt: skip


def _summary(fractions, hyst, near) -> dict:
    """The JSON summary of one `basin_fractions` sweep and its `hysteresis` (or None)."""
    param = fractions.attrs["param"]
    values = fractions[param].values
    rows = [_by_name(fractions, i) for i in range(values.size)]
    return {
        param: values.tolist(),
        "fractions": rows,  # per value: {name: share of all starts}
        "dry_whip": [r.get("dry_whip", 0.0) for r in rows],
        "dry_whip_near": [
            _by_name(fractions, i, near).get("dry_whip", 0.0) for i in range(values.size)
        ],
        "dry_whip_far": [
            _by_name(fractions, i, ~near).get("dry_whip", 0.0) for i in range(values.size)
        ],
        "unsettled": fractions.unsettled_fraction.values.tolist(),
        "failed": fractions.failed_fraction.values.tolist(),
        "n_attractors": int(fractions.sizes["attractor"]),
        "attractors": [_present(fractions, i) for i in range(values.size)],
        # The run-up and run-down from rest (None: not run, the quick k_s sweep).
        "run_up": None if hyst is None else hyst.name.sel(direction="up").values.tolist(),
        "run_down": None if hyst is None else hyst.name.sel(direction="down").values.tolist(),
    }


def _image(out, quick, settings) -> dict:
    """The basin image at `IMAGE_OMEGA`, β = 0, with the synchronous full annular rub that
    most starts reach continued a little in ω from its own state and marked."""
    params, n = rj.RotorParams(), 5 if quick else 21
    ds = rj.basins(params, IMAGE_OMEGA, rj.disc_displacement_grid(n, IMAGE_RADIUS), **settings)
    attractors = []
    for a in ds.attractor.values[ds.attractor.values >= 0]:
        r = ds.sel(attractor=a)
        attractors.append({"label": int(a), "name": str(r.name.values),
                           "fraction": float(r.fraction),
                           "whirl_frequency_ratio": float(r.whirl_frequency_ratio),
                           "mean_radius_mm": float(r.mean_radius) * 1e3,
                           "max_penetration_mm": float(r.max_penetration) * 1e3})  # fmt: skip
    shares = {}
    for name, fraction in zip(ds.name.values, ds.fraction.values, strict=True):
        shares[str(name)] = shares.get(str(name), 0.0) + float(fraction)
    # The most populous forward synchronous (ratio ≈ 1) full annular rub, named so or not
    # yet settled onto period 1 ("aperiodic" after a short transient).
    synchronous = [a for a in attractors if abs(a["whirl_frequency_ratio"] - 1) <= 0.02
                   and a["name"] in ("synchronous_full_annular_rub", "aperiodic")]  # fmt: skip
    branch, marked = None, None
    if synchronous:
        seed = ds.poincare.sel(attractor=synchronous[0]["label"]).values[-1]
        branch, marked = seed, {"state": "the attractor's last Poincaré point"}
    if synchronous and not quick:  # quick: the state itself, no continuation compile
        try:
            with warnings.catch_warnings():  # a branch that ends early is reported below
                warnings.simplefilter("ignore", UserWarning)
                branch = rj.continuation(params, "omega", IMAGE_OMEGA, IMAGE_OMEGA + 10.0,
                                         y_seed=seed, steps_per_rev=128, ds_max=0.1,
                                         max_points=20)  # fmt: skip
            first = branch.isel(point=0)
            marked = {"omega": float(first.omega), "stable": bool(first.stable),
                      "mean_radius_mm": float(first.mean_radius) * 1e3,
                      "max_multiplier": float(np.abs(first.multipliers).max())}  # fmt: skip
        except ValueError as error:
            marked = {"error": str(error)}
    fig, ax = rj.plot_basin_image(ds, n, branch=branch)
    ax.set_title(f"β = 0, ω = {IMAGE_OMEGA:g} rad/s: {n} × {n} disc starts at rest")
    fig.savefig(out / "basins_image.png", dpi=110)
    pyplot().close(fig)
    return {
        "omega": IMAGE_OMEGA, "beta": 0.0, "n": n, "radius_m": IMAGE_RADIUS,
        "fractions": shares, "unsettled": shares.get("unsettled", 0.0),
        "attractors": attractors, "marked_orbit": marked,
    }  # fmt: skip


if __name__ == "__main__":
    main(figure="basins")

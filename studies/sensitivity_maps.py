"""Beyond the paper, log-sensitivity maps of the full annular rub:
`python -m studies.sensitivity_maps [--quick] [--out DIR]`."""

import json

import numpy as np

import rotorjax as rj

from ._common import main, output_folder, pyplot

SETTINGS = dict(n_transient=300, n_record=16, steps_per_rev=128)  # of each map point
SEED_OMEGA = 500.0  # rad/s: a stable period-1 full annular rub at β = 0


def figure(out, quick=False) -> dict:
    """Log-sensitivities of the period-1 full annular rub at β = 0 to the coating modulus
    (E1 = E2) and the support stiffness k_s, over (ω, E_coating) and (ω, k_s) maps, each
    point shot from its own seed, continued from the ω = 500 rad/s orbit. In full mode
    each map's converged points are also counted as shot from the one ω = 500 seed."""
    out = output_folder(out)
    params = rj.RotorParams()
    seed = rj.simulate(params, SEED_OMEGA, n_transient=600, n_record=2,
                       samples_per_rev=128).poincare[-1]  # fmt: skip
    if quick:
        omegas, moduli, stiffnesses = [480.0, 500.0], [1e9, 210e9], [18e6, 20e6]
        responses = ("max_normal_force",)
    else:
        omegas = np.linspace(420.0, 560.0, 29)
        moduli, stiffnesses = np.geomspace(1e9, 210e9, 12), np.geomspace(2e6, 200e6, 13)
        responses = ("max_normal_force", "mean_amplitude")
    maps, result = {}, {}
    for axis, values in (("E_coating", moduli), ("k_s", stiffnesses)):
        axes = {"omega": omegas, axis: values}
        seeds = rj.continuation_seeds(params, axes, omega=SEED_OMEGA, y_seed=seed,
                                      steps_per_rev=SETTINGS["steps_per_rev"])  # fmt: skip
        one_seed = None  # shooting does not depend on the response: one map counts for all
        if not quick:
            one_seed = rj.sensitivity_map(params, axes, response=responses[0], y0=seed,
                                          **SETTINGS)  # fmt: skip
        for response in responses:
            ds = rj.sensitivity_map(params, axes, response=response, wrt=("E_coating", "k_s"),
                                    y0=seeds, **SETTINGS)  # fmt: skip
            ds.to_netcdf(out / f"sensitivity_{response}_{axis}.nc", engine="h5netcdf")
            maps[response, axis] = ds
            if one_seed is not None and response == responses[0]:
                # The same orbit: the same response and multipliers, to 1e-8.
                same = one_seed.converged & ds.converged
                for name in ("value", "max_multiplier"):
                    same &= np.isclose(ds[name], one_seed[name], rtol=1e-8, atol=0)
            dlog = ds[f"dlog_{axis}"].where(ds.converged)
            result[f"{response}/{axis}"] = {
                "points": int(ds.value.size),
                "seeded": int(seeds.notnull().all("state").sum()),
                "converged": int(ds.converged.sum()),
                "stable": int(ds.stable.sum()),
                f"dlog_{axis}_min": float(dlog.min()),
                f"dlog_{axis}_max": float(dlog.max()),
                # From the one ω = 500 seed (full mode only): converged, and on the same orbit.
                "converged_one_seed": None if quick else int(one_seed.converged.sum()),
                "converged_one_seed_same_orbit": None if quick else int(same.sum()),
            }
    _plot(maps, responses, out / "sensitivity_maps.png")
    (out / "sensitivity_maps.json").write_text(json.dumps(result, indent=1))
    return result


def _plot(maps, responses, path):
    plt = pyplot()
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
        "period-1 rub orbits continued from the ω = 500 rad/s full annular rub, β = 0\n"
        "(blank: no orbit found, or no contact: d ln of a zero force; x: unstable; colours "
        "clipped to the 2–98% range)"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main(figure="sensitivity_maps")

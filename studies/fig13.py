"""Fig. 13 of the paper, whirl orbits at 148 rad/s for three coating moduli:
`python -m studies.fig13 [--quick] [--out DIR]`."""

import json

import numpy as np

import rotorjax as rj

from ._common import BETA_LOADED, last_revolutions, main, output_folder, pyplot

MODULI = (210e9, 10e9, 1e9)  # Pa, E1 = E2
OMEGA = 148.0  # rad/s


def figure(out, quick=False) -> dict:
    """Whirl orbits at ω = 148 rad/s, β = 0.5, for 210, 10 and 1 GPa, both conventions."""
    out = output_folder(out)
    plt = pyplot()
    kwargs = dict(n_transient=30, n_record=4, samples_per_rev=64) if quick else {}
    fig, axes = plt.subplots(2, 3, figsize=(12, 8), constrained_layout=True)
    result = {}
    for row, convention in enumerate(("internal", "external")):
        for col, E in enumerate(MODULI):
            params = rj.with_coating_modulus(
                rj.RotorParams(beta=BETA_LOADED, k_h_convention=convention), E
            )
            sol = rj.simulate(params, OMEGA, **kwargs)
            rj.plot_orbit(last_revolutions(sol, 16), params, ax=axes[row, col])
            axes[row, col].set_title(f"{E / 1e9:g} GPa, k_h {convention}")
            amplitude = np.hypot(np.asarray(sol.ys[:, 0]), np.asarray(sol.ys[:, 1]))
            result[f"{convention}_{E / 1e9:g}GPa"] = {
                "rub_form": rj.rub_form(sol),
                "max_radius_m": float(amplitude.max()),
                "contact_fraction": float(sol.contact_fraction),
                "k_h": float(params.k_h),
            }
    fig.savefig(out / "fig13.png", dpi=110)
    plt.close(fig)
    (out / "fig13.json").write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main(figure="fig13")

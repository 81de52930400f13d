"""Fig. 12 of the paper, bifurcation diagrams with soft coatings:
`python -m studies.fig12 [--quick] [--out DIR]`."""

import rotorjax as rj

from ._common import BETA_LOADED, diagram, main, output_folder

SOFT_COATINGS = (10e9, 1e9)  # Pa, E1 = E2


def figure(out, quick=False) -> dict:
    """β = 0.5 with soft coatings (10 and 1 GPa), under both k_h conventions (SPEC §2.1)."""
    out = output_folder(out)
    result = {}
    for convention in ("internal", "external"):
        for E in SOFT_COATINGS:
            params = rj.with_coating_modulus(
                rj.RotorParams(beta=BETA_LOADED, k_h_convention=convention), E
            )
            stem = f"fig12_{convention}_{E / 1e9:g}GPa"
            title = f"β = 0.5, E1 = E2 = {E / 1e9:g} GPa, k_h {convention}"
            result[stem] = diagram(params, out, stem, title, quick, omega_max=500.0, n_full=201)
    return result


if __name__ == "__main__":
    main(figure="fig12")

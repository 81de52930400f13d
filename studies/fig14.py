"""Fig. 14 of the paper, bifurcation diagrams for two support stiffnesses:
`python -m studies.fig14 [--quick] [--out DIR]`."""

import rotorjax as rj

from ._common import BETA_LOADED, SUPPORT_STIFFNESSES, diagram, main, output_folder


def figure(out, quick=False) -> dict:
    """Bifurcation diagrams at β = 0.5 for k_s = 2 and 200 MN/m."""
    out = output_folder(out)
    return {
        f"k_s={k / 1e6:g}MN/m": diagram(
            rj.RotorParams(beta=BETA_LOADED, k_s=k),
            out,
            f"fig14_{k / 1e6:g}MNm",
            f"β = 0.5, k_s = {k / 1e6:g} MN/m",
            quick,
            branch=True,
        )
        for k in SUPPORT_STIFFNESSES
    }


if __name__ == "__main__":
    main(figure="fig14")

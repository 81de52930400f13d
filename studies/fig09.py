"""Fig. 9 of the paper, bifurcation diagrams over 100–900 rad/s:
`python -m studies.fig09 [--quick] [--out DIR]`."""

import rotorjax as rj

from ._common import BETA_LOADED, diagram, main, output_folder


def figure(out, quick=False) -> dict:
    """Bifurcation diagrams 100–900 rad/s without (a) and with (b) axial load N = 0.5 P0, with
    the synchronous branch over them."""
    out = output_folder(out)
    return {
        "a": diagram(rj.RotorParams(), out, "fig09a", "(a) β = 0", quick, branch=True),
        "b": diagram(
            rj.RotorParams(beta=BETA_LOADED), out, "fig09b", "(b) β = 0.5", quick, branch=True
        ),
    }


if __name__ == "__main__":
    main(figure="fig09")

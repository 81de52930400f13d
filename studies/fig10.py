"""Fig. 10 of the paper, refined bifurcation diagrams over 100–200 rad/s:
`python -m studies.fig10 [--quick] [--out DIR]`."""

import rotorjax as rj

from ._common import BETA_LOADED, diagram, main, output_folder


def figure(out, quick=False) -> dict:
    """Refined diagrams over 100–200 rad/s, without and with axial load."""
    out = output_folder(out)
    kw = dict(omega_min=100.0, omega_max=200.0, n_full=201)
    return {
        "a": diagram(rj.RotorParams(), out, "fig10a", "(a) β = 0", quick, True, **kw),
        "b": diagram(
            rj.RotorParams(beta=BETA_LOADED), out, "fig10b", "(b) β = 0.5", quick, True, **kw
        ),
    }


if __name__ == "__main__":
    main(figure="fig10")

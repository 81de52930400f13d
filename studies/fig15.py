"""Fig. 15 of the paper, the first rub for two support stiffnesses:
`python -m studies.fig15 [--quick] [--out DIR]`."""

import numpy as np

import rotorjax as rj

from ._common import BETA_LOADED, SUPPORT_STIFFNESSES, first_rub_views, main, output_folder


def figure(out, quick=False) -> dict:
    """First rub at β = 0.5 for k_s = 2 and 200 MN/m."""
    out = output_folder(out)
    cases = [
        (f"k_s={k / 1e6:g}MN/m", rj.RotorParams(beta=BETA_LOADED, k_s=k), np.arange(95.0, 107.0))
        for k in SUPPORT_STIFFNESSES
    ]
    return first_rub_views(cases, out, "fig15", quick)


if __name__ == "__main__":
    main(figure="fig15")

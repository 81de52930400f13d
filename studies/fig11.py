"""Fig. 11 of the paper, the first rub without and with axial load:
`python -m studies.fig11 [--quick] [--out DIR]`."""

import numpy as np

import rotorjax as rj

from ._common import BETA_LOADED, first_rub_views, main, output_folder


def figure(out, quick=False) -> dict:
    """First rub without and with axial load: speed, orbit, waveform and rub form."""
    out = output_folder(out)
    cases = [
        ("beta=0", rj.RotorParams(), np.arange(134.0, 146.0)),
        ("beta=0.5", rj.RotorParams(beta=BETA_LOADED), np.arange(95.0, 107.0)),
    ]
    return first_rub_views(cases, out, "fig11", quick)


if __name__ == "__main__":
    main(figure="fig11")

"""Fig. 8 of the paper, k_eq and α against β: `python -m studies.fig08 [--quick] [--out DIR]`."""

import json

import jax
import numpy as np

import rotorjax as rj

from ._common import main, output_folder, pyplot


def figure(out, quick=False) -> dict:
    """k_eq and α against β in [0, 0.5] (Eq. 16)."""
    out = output_folder(out)
    betas = np.linspace(0.0, 0.5, 11 if quick else 101)
    params = jax.vmap(lambda b: rj.with_field(rj.RotorParams(), "beta", b))(betas)
    k_eq, alpha = np.asarray(params.k_eq), np.asarray(params.alpha)
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.2), constrained_layout=True)
    a.plot(betas, k_eq / 1e6)
    a.set(xlabel="β = N/P0", ylabel="k_eq (MN/m)", title="(a) linear stiffness")
    b.plot(betas, alpha / 1e10)
    b.set(xlabel="β = N/P0", ylabel="α (10¹⁰ N/m³)", title="(b) cubic stiffness")
    fig.savefig(out / "fig08.png", dpi=110)
    plt.close(fig)
    data = {"beta": betas.tolist(), "k_eq": k_eq.tolist(), "alpha": alpha.tolist()}
    (out / "fig08.json").write_text(json.dumps(data))
    return {
        "k_eq_decreasing": bool(np.all(np.diff(k_eq) < 0)),
        "alpha_increasing": bool(np.all(np.diff(alpha) > 0)),
        "k_eq_ratio": float(k_eq[-1] / k_eq[0]),
        "alpha_ratio": float(alpha[-1] / alpha[0]),
    }


if __name__ == "__main__":
    main(figure="fig08")

"""matplotlib figures: bifurcation diagrams, continued branches, whirl orbits, waveforms and
full spectra."""

import numpy as np

from ._analysis import disc_spectrum
from ._params import RotorParams
from ._solution import Solution

MM = 1e3  # m → mm


def _axes(ax, **subplot_kw):
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True, **subplot_kw)
    return fig, ax


def plot_bifurcation(ds, *, color_by: str | None = None, ax=None, markersize: float = 1.0):
    """Bifurcation diagram: `strobe` (mm) against the swept parameter.

    **Arguments:**

    - `ds`: a dataset of `rotorjax.bifurcation`.
    - `color_by`: None (black), or a coded variable of `ds` to colour by: `"motion"`,
      `"rub_form"` or `"status"`.
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).
    - `markersize`: the marker size (points).

    **Returns:** (figure, axes).
    """
    fig, ax = _axes(ax)
    parameter = next(d for d in ds.strobe.dims if d not in ("ic", "revolution"))
    strobe = ds.strobe.transpose(parameter, "ic", "revolution").values * MM
    x = np.broadcast_to(ds[parameter].values[:, None, None], strobe.shape)
    if color_by is None:
        ax.plot(x.ravel(), strobe.ravel(), ",", color="k", markersize=markersize)
    else:
        if color_by not in ds:
            raise ValueError(f"color_by = {color_by!r}: the dataset has no {color_by!r} variable")
        names = ds[color_by].attrs["flag_meanings"].split()
        codes = np.broadcast_to(
            ds[color_by].transpose(parameter, "ic").values[..., None], strobe.shape
        )
        cmap = _category_colours(len(names))
        for code, name in enumerate(names):
            mask = codes == code
            if mask.any():
                ax.plot(x[mask], strobe[mask], ".", ms=markersize * 2, color=cmap[code], label=name)
        _legend_outside(ax, markerscale=4)
    unit = ds[parameter].attrs.get("units", "")
    ax.set_xlabel(f"{parameter} ({unit})" if unit else parameter)
    ax.set_ylabel(f"{ds.strobe.attrs.get('state', 'y1')} at t = kT (mm)")
    return fig, ax


def _legend_outside(ax, **kwargs):
    """A legend to the right of the axes, off the data."""
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0,
              **kwargs)  # fmt: skip


#: Marker of each special point of `plot_branch`.
_SPECIAL_MARKERS = {"fold": "s", "period_doubling": "D", "neimark_sacker": "o",
                    "branch_point": "^", "grazing": "v", "contact_loss": "P"}  # fmt: skip
_BRANCH_QUANTITIES = ("max_radius", "mean_radius", "max_penetration", "min_penetration",
                      "strobe")  # fmt: skip


def plot_branch(branch, *, y: str | None = None, bifurcation=None, state: str = "y1", ax=None):
    """A continued branch: stable parts solid, unstable dashed, special points marked.

    **Arguments:**

    - `branch`: a dataset of `rotorjax.continuation`.
    - `y`: what to draw (mm): `"max_radius"` (default), `"mean_radius"`,
      `"max_penetration"`, `"min_penetration"`, or `"strobe"`, the Poincaré value of
      `state` (default when `bifurcation` is given, to match its points).
    - `bifurcation`: a dataset of `rotorjax.bifurcation` over the same parameter, drawn
      underneath as grey points.
    - `state`: the state of `"strobe"` (`STATE_NAMES`; default that of `bifurcation`).
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).

    **Returns:** (figure, axes). The legend sits outside the axes, off the data.
    """
    fig, ax = _axes(ax)
    y = y or ("strobe" if bifurcation is not None else "max_radius")
    if y not in _BRANCH_QUANTITIES:
        raise ValueError(
            f"y = {y!r} is not allowed: must be one of {', '.join(_BRANCH_QUANTITIES)}"
        )
    param = branch.attrs["param"]
    if bifurcation is not None:
        state = bifurcation.strobe.attrs.get("state", state)
        plot_bifurcation(bifurcation, ax=ax)
        ax.lines[-1].set_color("0.6")
        ax.lines[-1].set_label("brute force")
    x = branch[param].values
    if y == "strobe":
        values = branch.poincare.sel(state=state).values * MM
        special = branch.special_state.sel(state=state).values * MM
    else:
        values = branch[y].values * MM
        special = _special_quantity(branch, y) * MM
    stable = branch.stable.values
    edges = np.flatnonzero(np.diff(stable.astype(int))) + 1
    for run in np.split(np.arange(stable.size), edges):
        piece = np.arange(run[0], min(run[-1] + 2, stable.size))  # joined to the next run
        ax.plot(x[piece], values[piece], "-" if stable[run[0]] else "--", color="C0", lw=1.2)
    ax.plot([], [], "-", color="C0", label="stable")
    ax.plot([], [], "--", color="C0", label="unstable")
    kinds = branch.special_type.values
    for kind, marker in _SPECIAL_MARKERS.items():
        chosen = kinds == kind
        if chosen.any():
            ax.plot(branch.special_value.values[chosen], special[chosen], marker, ls="none",
                    mfc="none", color="C3", label=kind.replace("_", " "))  # fmt: skip
    unit = branch[param].attrs.get("units", "")
    ax.set_xlabel(f"{param} ({unit})" if unit else param)
    ax.set_ylabel(f"{state} at t = kT (mm)" if y == "strobe" else f"{y.replace('_', ' ')} (mm)")
    _legend_outside(ax)
    return fig, ax


def _special_quantity(branch, y):
    """`y` at each special point, interpolated in the parameter between the branch points
    around it (`special_after` and the next)."""
    param = branch.attrs["param"]
    lam, quantity = branch[param].values, branch[y].values
    k = branch.special_after.values.astype(int)
    k1 = np.minimum(k + 1, lam.size - 1)
    span = np.where(lam[k1] != lam[k], lam[k1] - lam[k], 1.0)
    share = np.clip((branch.special_value.values - lam[k]) / span, 0, 1)
    return quantity[k] + share * (quantity[k1] - quantity[k])


def _category_colours(n):
    import matplotlib.pyplot as plt

    return [plt.get_cmap("tab10")(i % 10) for i in range(n)]


def plot_orbit(sol: Solution, params: RotorParams, *, ax=None):
    """Whirl orbits (mm) of the disc and casing over the recorded window, the disc relative
    to the casing, and the clearance circle δ0.

    **Arguments:**

    - `sol`: an unbatched `Solution`.
    - `params`: the model (`RotorParams`) it was solved with (for δ0).
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).

    **Returns:** (figure, axes).
    """
    fig, ax = _axes(ax)
    ys = np.asarray(sol.ys) * MM
    theta = np.linspace(0, 2 * np.pi, 361)
    delta0 = float(params.delta0) * MM
    ax.plot(delta0 * np.cos(theta), delta0 * np.sin(theta), "k:", lw=1, label="clearance δ0")
    ax.plot(ys[:, 0], ys[:, 1], lw=0.8, label="disc")
    ax.plot(ys[:, 0] - ys[:, 2], ys[:, 1] - ys[:, 3], lw=0.6, ls="--", label="disc − casing")
    ax.plot(ys[:, 2], ys[:, 3], lw=0.8, label="casing")
    ax.set_aspect("equal")
    ax.set_xlabel("z (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_title(f"ω = {float(sol.omega):g} rad/s")
    ax.legend(fontsize="small", loc="upper right")
    return fig, ax


def plot_waveform(sol: Solution, params: RotorParams, *, axes=None):
    """Waveforms over the recorded window: y1 (mm), and the relative radial displacement
    δ = |disc − casing| (mm) against the clearance δ0.

    **Arguments:**

    - `sol`: an unbatched `Solution`.
    - `params`: the model (`RotorParams`) it was solved with (for δ0).
    - `axes`: two matplotlib `Axes`, one above the other (None: a new figure).

    **Returns:** (figure, axes).
    """
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6.4, 4.8), constrained_layout=True)
    else:
        fig = axes[0].figure
    ts, ys = np.asarray(sol.ts), np.asarray(sol.ys)
    delta = np.hypot(ys[:, 0] - ys[:, 2], ys[:, 1] - ys[:, 3])
    axes[0].plot(ts, ys[:, 1] * MM, lw=0.8)
    axes[0].set_ylabel("y1 (mm)")
    axes[1].plot(ts, delta * MM, lw=0.8, label="δ")
    axes[1].axhline(float(params.delta0) * MM, color="k", ls=":", label="δ0")
    axes[1].set_ylabel("δ (mm)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize="small", loc="upper right")
    return fig, axes


def plot_spectrum(sol: Solution, *, ax=None, span: float = 5.0):
    """Full spectrum of z1 + i y1 (mm) against frequency/ω, forward (+) and backward (−).

    **Arguments:**

    - `sol`: an unbatched `Solution` (see `disc_spectrum`).
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).
    - `span`: the largest |frequency|/ω shown.

    **Returns:** (figure, axes).
    """
    fig, ax = _axes(ax)
    freq, amplitude = disc_spectrum(sol)
    keep = np.abs(freq) <= span
    ax.semilogy(freq[keep], np.maximum(amplitude[keep] * MM, 1e-12), lw=0.8)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("frequency / ω  (− backward, + forward whirl)")
    ax.set_ylabel("amplitude (mm)")
    return fig, ax

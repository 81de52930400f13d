"""matplotlib figures: bifurcation diagrams, whirl orbits, waveforms and full spectra."""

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
        ax.legend(markerscale=4, fontsize="small", loc="best")
    unit = ds[parameter].attrs.get("units", "")
    ax.set_xlabel(f"{parameter} ({unit})" if unit else parameter)
    ax.set_ylabel(f"{ds.strobe.attrs.get('state', 'y1')} at t = kT (mm)")
    return fig, ax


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

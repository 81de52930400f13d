"""matplotlib figures: bifurcation diagrams, continued branches, whirl orbits, waveforms and
full spectra."""

import numpy as np
import xarray as xr

from ._analysis import disc_spectrum
from ._params import RotorParams
from ._solution import Solution

MM = 1e3  # m → mm
#: The colour and legend entry of results outside the validity envelope (`rotorjax.Limits`):
#: a light grey, distinct from the basins' unsettled (0.75) and failed (0.4) greys.
ENVELOPE_GREY = "0.82"
ENVELOPE_LABEL = "outside validity envelope"


def _axes(ax, **subplot_kw):
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax.figure, ax
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True, **subplot_kw)
    return fig, ax


def plot_bifurcation(
    ds, *, color_by: str | None = None, ax=None, markersize: float = 1.0, envelope: bool = True
):
    """Bifurcation diagram: `strobe` (mm) against the swept parameter.

    **Arguments:**

    - `ds`: a dataset of `rotorjax.bifurcation`.
    - `color_by`: None (black), or a coded variable of `ds` to colour by: `"motion"`,
      `"rub_form"` or `"status"`.
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).
    - `markersize`: the marker size (points).
    - `envelope`: grey out the points outside the validity envelope (`ds.valid` False;
      `ENVELOPE_GREY`, legend entry "outside validity envelope"); a dataset without
      `valid` has none.

    **Returns:** (figure, axes). The first line holds the valid points (without
    `color_by`), the greyed points come last.
    """
    fig, ax = _axes(ax)
    parameter = next(d for d in ds.strobe.dims if d not in ("ic", "revolution"))
    strobe = ds.strobe.transpose(parameter, "ic", "revolution").values * MM
    x = np.broadcast_to(ds[parameter].values[:, None, None], strobe.shape)
    outside = np.zeros(strobe.shape, dtype=bool)
    if envelope and "valid" in ds:
        outside = np.broadcast_to(~ds.valid.transpose(parameter, "ic").values[..., None],
                                  strobe.shape)  # fmt: skip
    inside = ~outside
    if color_by is None:
        ax.plot(x[inside], strobe[inside], ",", color="k", markersize=markersize)
    else:
        if color_by not in ds:
            raise ValueError(f"color_by = {color_by!r}: the dataset has no {color_by!r} variable")
        names = ds[color_by].attrs["flag_meanings"].split()
        codes = np.broadcast_to(
            ds[color_by].transpose(parameter, "ic").values[..., None], strobe.shape
        )
        from matplotlib import colormaps

        cmap = [colormaps["tab10"](i % 10) for i in range(len(names))]
        for code, name in enumerate(names):
            mask = (codes == code) & inside
            if mask.any():
                ax.plot(x[mask], strobe[mask], ".", ms=markersize * 2, color=cmap[code], label=name)
    if outside.any():
        marker, size = (",", markersize) if color_by is None else (".", markersize * 2)
        ax.plot(x[outside], strobe[outside], marker, ms=size, color=ENVELOPE_GREY,
                label=ENVELOPE_LABEL)  # fmt: skip
    if color_by is not None or outside.any():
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
#: The branch's points outside the validity envelope: darker than the brute-force points.
_BRANCH_GREY = "0.55"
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

    **Returns:** (figure, axes). Points outside the validity envelope (`branch.valid`
    False) are drawn grey, solid or dashed as their stability, with the legend entry
    "outside validity envelope". The legend sits outside the axes, off the data.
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
        plot_bifurcation(bifurcation, ax=ax, envelope=False)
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
    inside = branch.valid.values if "valid" in branch else np.ones(stable.size, dtype=bool)
    kind = 2 * stable.astype(int) + inside.astype(int)
    edges = np.flatnonzero(np.diff(kind)) + 1
    for run in np.split(np.arange(stable.size), edges):
        piece = np.arange(run[0], min(run[-1] + 2, stable.size))  # joined to the next run
        ax.plot(x[piece], values[piece], "-" if stable[run[0]] else "--",
                color="C0" if inside[run[0]] else _BRANCH_GREY, lw=1.2)  # fmt: skip
    ax.plot([], [], "-", color="C0", label="stable")
    ax.plot([], [], "--", color="C0", label="unstable")
    if not inside.all():
        ax.plot([], [], "-", color=_BRANCH_GREY, label=ENVELOPE_LABEL)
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


def _attractor_colours(n):
    """`n` distinct colours: tab10's, then tab20's lighter shades, then evenly spaced hues;
    never a grey (greys mark unsettled and failed starts) and no repeats."""
    import matplotlib.pyplot as plt

    tab20 = plt.get_cmap("tab20")
    palette = [plt.get_cmap("tab10")(i) for i in range(10) if i != 7]
    palette += [tab20(2 * i + 1) for i in range(10) if i != 7]
    if n > len(palette):
        extra = n - len(palette)
        palette += [plt.get_cmap("hsv")(i / extra) for i in range(extra)]
    return palette[:n]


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


# --- basins ----------------------------------------------------------------------------------

#: Colours of the special basin classes: unsettled (−1) and failed (−2).
_SPECIAL_GREYS = {-1: "0.75", -2: "0.4"}
_SPECIAL_NAMES = {-1: "unsettled", -2: "failed"}


def _basin_colour(label):
    return _SPECIAL_GREYS.get(int(label)) or _attractor_colours(int(label) + 1)[-1]


def plot_basin_fractions(fractions, *, hysteresis=None, ax=None):
    """Basin fractions against the swept parameter, stacked (the basins curves of
    Attractors.jl): one band per matched attractor, unsettled and failed in grey on top.

    **Arguments:**

    - `fractions`: a dataset of `basin_fractions`.
    - `hysteresis`: a dataset of `hysteresis` over the same parameter, or None. Its
      states are drawn as markers in strips off the bands: the run-up (▲) above 1, the
      run-down (▼) below 0, each coloured as the attractor it matches
      (`hysteresis_labels`; white: no match).
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).

    **Returns:** (figure, axes): one `PolyCollection` per band (attractors in id order,
    then unsettled and failed where they occur). Where an attractor is outside the
    validity envelope (`fractions.valid` False), its band is greyed out around that value
    (hatched `ENVELOPE_GREY` patches, legend entry "outside validity envelope"). The legend
    sits outside the axes.
    """
    from ._basins._sweep import UNMATCHED, hysteresis_labels

    fig, ax = _axes(ax)
    param = fractions.attrs["param"]
    x = fractions[param].values
    order = np.argsort(x, kind="stable")
    bands = [(int(a), fractions.fraction.sel(attractor=a).values,
              f"{int(a)}: {fractions.attractor_name.sel(attractor=a).item()}")
             for a in fractions.attractor.values]  # fmt: skip
    for code, var in ((-1, "unsettled_fraction"), (-2, "failed_fraction")):
        if np.any(fractions[var].values > 0):
            bands.append((code, fractions[var].values, _SPECIAL_NAMES[code]))
    layers, colours = [b[1][order] for b in bands], [_basin_colour(b[0]) for b in bands]
    ax.stackplot(x[order], *layers, labels=[b[2] for b in bands], colors=colours,
                 edgecolor="white", lw=0.5)  # fmt: skip
    handles = ax.get_legend_handles_labels()[0]
    if "valid" in fractions:
        outside = [~fractions.valid.sel(attractor=a).values[order] if a >= 0
                   else np.zeros(x.size, dtype=bool) for a, *_ in bands]  # fmt: skip
        if _grey_out_bands(ax, x[order], layers, outside):
            from matplotlib.patches import Patch

            handles.append(Patch(facecolor=ENVELOPE_GREY, edgecolor="0.3", hatch="///",
                                 label=ENVELOPE_LABEL))  # fmt: skip
    if hysteresis is not None:
        from matplotlib.lines import Line2D

        labels = hysteresis_labels(fractions, hysteresis).values
        hx = hysteresis[param].values
        for d, (y, marker, name) in enumerate(((1.05, "^", "run-up"), (-0.05, "v", "run-down"))):
            colours = ["w" if lab == UNMATCHED else _basin_colour(lab) for lab in labels[d]]
            ax.scatter(hx, np.full(hx.size, y), c=colours, marker=marker, s=36, clip_on=False,
                       edgecolors="k", linewidths=0.6, label=f"{name} state")  # fmt: skip
            where = "above" if y > 0 else "below"
            handles.append(Line2D([], [], marker=marker, ls="none", mfc="0.5", mec="k",
                                  label=f"{name} state ({where}; white: no match)"))  # fmt: skip
        ax.set_ylim(-0.1, 1.1)
    else:
        ax.set_ylim(0, 1)
    if x.size > 1:
        ax.set_xlim(x.min(), x.max())
    unit = fractions[param].attrs.get("units", "")
    ax.set_xlabel(f"{param} ({unit})" if unit else param)
    ax.set_ylabel("basin fraction")
    _legend_outside(ax, handles=handles)
    return fig, ax


def _grey_out_bands(ax, x, layers, outside):
    """Hatched grey patches over each band of a stack plot (`layers` over `x`, ascending)
    where `outside` is True: from halfway to the previous value to halfway to the next (the
    bands are linear in between). **Returns:** whether any was drawn."""
    from matplotlib.patches import Polygon

    upper = np.cumsum(layers, axis=0)
    lower = upper - np.asarray(layers)
    mid = (x[1:] + x[:-1]) / 2
    left, right = np.concatenate([x[:1], mid]), np.concatenate([mid, x[-1:]])
    drawn = False
    for band, flags in enumerate(outside):
        for i in np.flatnonzero(flags):
            xs = np.unique([left[i], x[i], right[i]])
            lo = np.interp(xs, x, lower[band])
            hi = np.interp(xs, x, upper[band])
            if np.all(hi - lo <= 0):
                continue
            corners = np.concatenate([np.stack([xs, hi], 1), np.stack([xs[::-1], lo[::-1]], 1)])
            patch = Polygon(corners, closed=True, facecolor=ENVELOPE_GREY, alpha=0.85,
                            edgecolor="0.3", hatch="///", lw=0, label="_nolegend_")  # fmt: skip
            ax.add_patch(patch)
            drawn = True
    return drawn


def plot_basin_image(ds, n: int, *, branch=None, ax=None):
    """The attractor each start of a `disc_displacement_grid(n, radius)` start set reaches,
    as an n × n image over the disc's starting position (z1, y1) (mm).

    **Arguments:**

    - `ds`: a dataset of `rotorjax._basins.basins` over `disc_displacement_grid(n, ...)`.
    - `n`: the grid's points per axis.
    - `branch`: None; an `xarray.Dataset` of `rotorjax.continuation` in `"omega"`, whose
      point nearest `ds.attrs["omega"]` is marked (★) at its Poincaré disc position; or a
      Poincaré state, shape (8,) (m, m/s), marked the same way.
    - `ax`: the matplotlib `Axes` to draw in (None: a new figure).

    **Returns:** (figure, axes); one `AxesImage` of shape (n, n) (rows along y1, columns
    along z1, both ascending), categorical colours with names and fractions in the legend.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    labels = np.asarray(ds.label.values)
    if labels.size != n * n:
        raise ValueError(f"n = {n!r}: the dataset has {labels.size} starts, not n² = {n * n}")
    state, what = None, "continuation orbit at t = kT"
    if branch is not None:
        state = _branch_state(branch, float(ds.attrs["omega"]))
        what = what if isinstance(branch, xr.Dataset) else "the state given"
    if ax is None:  # wide enough for a square image and the names beside it
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(8.0, 4.2), constrained_layout=True)
    fig = ax.figure
    codes = [int(a) for a in ds.attractor.values]
    index = np.searchsorted(np.sort(codes), labels)  # codes sorted: −2, −1, 0, 1, …
    colours = [_basin_colour(c) for c in np.sort(codes)]
    z1 = ds.initial_state.sel(state="z1").values * MM
    y1 = ds.initial_state.sel(state="y1").values * MM
    half = (z1.max() - z1.min()) / (2 * (n - 1)) if n > 1 else 1.0
    extent = (z1.min() - half, z1.max() + half, y1.min() - half, y1.max() + half)
    ax.imshow(index.reshape(n, n), origin="lower", extent=extent, interpolation="nearest",
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(codes) - 0.5)  # fmt: skip
    handles = [Patch(color=_basin_colour(c), label=f"{c}: {ds.name.sel(attractor=c).item()} "
                     f"({ds.fraction.sel(attractor=c).item():.0%})") for c in codes]  # fmt: skip
    if state is not None:
        (marker,) = ax.plot(state[0] * MM, state[1] * MM, "*", ms=14, mfc="white", mec="k",
                            ls="none", label=what)  # fmt: skip
        handles.append(marker)
    ax.set_xlabel("z1 at t = 0 (mm)")
    ax.set_ylabel("y1 at t = 0 (mm)")
    ax.set_title(f"ω = {float(ds.attrs['omega']):g} rad/s")
    ax.set_anchor("W")  # the square image at the left, the legend beside it
    _legend_outside(ax, handles=handles)
    return fig, ax


def _branch_state(branch, omega):
    """The Poincaré state (z1, y1, …) to mark: `branch`'s point nearest `omega`, or the
    state given."""
    if isinstance(branch, xr.Dataset):
        if branch.attrs.get("param") != "omega":
            raise ValueError(
                f"branch is continued in {branch.attrs.get('param')!r}: must be in 'omega'"
            )
        k = int(np.argmin(np.abs(branch["omega"].values - omega)))
        return branch.poincare.isel(point=k).values
    state = np.asarray(branch, dtype=float)
    if state.shape != (8,):
        raise ValueError(f"branch has shape {state.shape}: must be a dataset or a state (8,)")
    return state

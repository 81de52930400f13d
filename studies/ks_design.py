"""Beyond the paper, a design study at β = 0.5: which support stiffness k_s gives the widest
speed range in which the synchronous rub orbit is stable?
`python -m studies.ks_design [--quick] [--out DIR]`.

The stable width W(k_s) is the length of the ω range in [90, 900] rad/s where the period-1
branch rubs (max p > 0) and is stable. Its ends are special points of the branch (grazing,
Neimark–Sacker, fold, …) or the range's ends, so dW/d ln k_s is the sum of the ends' speed
derivatives, each by the implicit function theorem on the end's defining system
(`rj.special_point_value`, forward mode), not by differencing. optax's Adam climbs W in
ln k_s from 20 MN/m. The Neimark–Sacker curve that bounds the unstable window is continued
in k_s (`rj.continue_special_point`) for the figure.
"""

import json
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

import rotorjax as rj

from ._common import BETA_LOADED, main, output_folder, pyplot

OMEGA_RANGE = (90.0, 900.0)  # rad/s
K_START = 20e6  # N/m, Table 1
K_BOUNDS = (1e6, 200e6)  # N/m: the design space (128 RK4 steps a revolution hold to 200 MN/m)
BRANCH = dict(steps_per_rev=128, ds_max=0.1, max_points=1000)
RUB_ENDS = ("grazing", "contact_loss")


def stable_rub_ends(branch) -> list[tuple[float, int | None]]:
    """The ends of the parts of `branch` that rub (max p > 0) and are stable, in branch
    order, as (ω in rad/s, special point index; None at the branch's ends, or where no
    located point explains the change): (begin, end) pairs."""
    stable = branch.stable.values & (branch.max_penetration.values > 0)
    omegas, rubs = branch.omega.values, branch.max_penetration.values > 0
    ends = [(float(omegas[0]), None)] if stable[0] else []
    for k in np.flatnonzero(stable[1:] != stable[:-1]):
        rub_changes = rubs[k] != rubs[k + 1]
        candidates = [
            i for i in np.flatnonzero(branch.special_after.values == k)
            if (str(branch.special_type.values[i]) in RUB_ENDS) == rub_changes
            and (rub_changes or branch.stable_before.values[i] != branch.stable_after.values[i])
        ]  # fmt: skip
        if candidates:
            ends.append((float(branch.special_value.values[candidates[0]]), int(candidates[0])))
        else:
            ends.append((float(omegas[k : k + 2].mean()), None))
    if stable[-1]:
        ends.append((float(np.clip(omegas[-1], *OMEGA_RANGE)), None))
    return ends


def stable_width(params, branch, fd_step=None):
    """(W in rad/s, dW/d ln k_s in rad/s, the ends) of `branch`, continued for `params`: W
    the length of the union of the stable rub parts' ω ranges (after a fold they overlap).
    Its derivative is that of the union's ends; with `fd_step` (in ln k_s) by central
    differences of the re-located ends, as a check, else by forward-mode IFT."""
    ends = stable_rub_ends(branch)
    log_k = jnp.log(jnp.asarray(params.k_s, dtype=float))

    def end_speed(x, index):
        return rj.special_point_value(eqx.tree_at(lambda p: p.k_s, params, jnp.exp(x)),
                                      branch, index)  # fmt: skip

    def speed_and_slope(x, index):
        return jax.jvp(lambda x: end_speed(x, index), (x,), (jnp.ones(()),))

    def end_slope(index):
        if index is None:
            return 0.0
        if fd_step is not None:  # the primal of the same forward-mode program: no new compile
            h = jnp.asarray(fd_step)
            up, down = (speed_and_slope(log_k + sign * h, index)[0] for sign in (1, -1))
            return float((up - down) / (2 * h))
        return float(speed_and_slope(log_k, index)[1])

    intervals = sorted(sorted(pair) for pair in zip(ends[::2], ends[1::2], strict=True))
    union = []  # merged [low end, high end]
    for low, high in intervals:
        if union and low[0] <= union[-1][1][0]:
            union[-1][1] = max(union[-1][1], high)
        else:
            union.append([low, high])
    width = sum(high[0] - low[0] for low, high in union)
    slope = sum(end_slope(high[1]) - end_slope(low[1]) for low, high in union)
    return float(width), float(slope), ends


def branch_at(k_s):
    """The synchronous branch over `OMEGA_RANGE` at β = 0.5 and support stiffness `k_s`."""
    params = rj.RotorParams(beta=BETA_LOADED, k_s=k_s)
    with warnings.catch_warnings():  # a branch that ends early is measured as far as it goes
        warnings.simplefilter("ignore", UserWarning)
        return params, rj.continuation(params, "omega", *OMEGA_RANGE, **BRANCH)


def measure(k_s, model=None):
    """One k_s: its branch's stable width, slope and ends (`model`: its (params, branch),
    if already continued)."""
    params, branch = model or branch_at(k_s)
    width, slope, ends = stable_width(params, branch)
    return {"k_s": k_s, "width": width, "dwidth_dlogk": slope,
            "ends": [omega for omega, _ in ends],
            "end_types": [None if i is None else str(branch.special_type.values[i])
                          for _, i in ends]}  # fmt: skip


def figure(out, quick=False) -> dict:
    """The stable width against k_s, Adam's climb from 20 MN/m, and the Neimark–Sacker curve
    in (k_s, ω)."""
    out = output_folder(out)
    params, branch = branch_at(K_START)
    start = measure(K_START, (params, branch))
    values = [10e6] if quick else np.geomspace(2e6, 200e6, 11)
    scan = sorted([start] + [measure(float(k)) for k in values if not np.isclose(k, K_START)],
                  key=lambda row: row["k_s"])  # fmt: skip
    # Adam on −W / 100 in x = ln k_s, inside the design space. W is only piecewise smooth
    # (kinks where an end changes kind, e.g. where the branch's fold enters the range), so
    # the rate decays and the momentum is short; the best iterate is the answer.
    optimizer = optax.adam(optax.exponential_decay(0.2, 1, 0.9), b1=0.5)
    x = jnp.log(K_START)
    state = optimizer.init(x)
    path = [start]
    for _ in range(1 if quick else 15):
        updates, state = optimizer.update(jnp.asarray(-path[-1]["dwidth_dlogk"] / 100), state)
        x = jnp.clip(optax.apply_updates(x, updates), *np.log(K_BOUNDS))
        path.append(measure(float(jnp.exp(x))))
    fd_slope = stable_width(params, branch, fd_step=1e-3)[1]
    ns = [i for i, kind in enumerate(branch.special_type.values) if kind == "neimark_sacker"]
    curve = rj.continue_special_point(params, branch, ns[-1], "k_s", K_START,
                                      9e6 if quick else K_BOUNDS[0], max_points=200)  # fmt: skip
    best = max(path + scan, key=lambda row: row["width"])
    result = {
        "scan": scan, "adam_path": path, "best": best,
        "slope_check": {"k_s": K_START, "ift": start["dwidth_dlogk"], "central_fd": fd_slope},
        "ns_curve": {"k_s": curve.k_s.values.tolist(), "omega": curve.omega.values.tolist(),
                     "reached_stop": bool(curve.attrs["reached_stop"])},
    }  # fmt: skip
    _plot(scan, path, curve, out / "ks_design.png")
    (out / "ks_design.json").write_text(json.dumps(result, indent=1))
    return {key: result[key] for key in ("best", "slope_check")} | {
        "ns_curve_min_k_s": float(curve.k_s.min()),
        "ns_curve_omega_at_min_k_s": float(curve.omega[int(np.argmin(curve.k_s.values))]),
    }


def _plot(scan, path, curve, file):
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    left.plot(curve.k_s / 1e6, curve.omega, "-", color="C3", label="Neimark–Sacker curve")
    for row in scan:
        ends = np.reshape(row["ends"], (-1, 2)) if row["ends"] else np.zeros((0, 2))
        for begin, end in ends:
            left.plot([row["k_s"] / 1e6] * 2, [begin, end], "-", color="C0", lw=4, alpha=0.6)
    left.plot([], [], "-", color="C0", lw=4, alpha=0.6, label="stable rub orbit")
    left.set(xscale="log", xlabel="k_s (MN/m)", ylabel="ω (rad/s)", ylim=OMEGA_RANGE,
             title="synchronous rub orbit, β = 0.5")  # fmt: skip
    left.legend(loc="upper left", fontsize=8)
    right.plot([r["k_s"] / 1e6 for r in scan], [r["width"] for r in scan], "o", color="C0",
               label="branches")  # fmt: skip
    right.plot([r["k_s"] / 1e6 for r in path], [r["width"] for r in path], ".-", color="C1",
               label="Adam from 20 MN/m")  # fmt: skip
    right.set(xscale="log", xlabel="k_s (MN/m)", ylabel="stable width W (rad/s)",
              title="stable rub range within {:g}–{:g} rad/s".format(*OMEGA_RANGE))  # fmt: skip
    right.legend(loc="lower left", fontsize=8)
    fig.savefig(file, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main(figure="ks_design")

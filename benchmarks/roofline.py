"""The smooth step against this CPU's arithmetic roof, as XLA compiles both:
python -m benchmarks.roofline.

- **The roof**: the rate, in fused operations a lane and second on one core, of a step loop
  whose step is one kernel of eight independent multiply-add chains on the W9 step's 401
  lanes. It is what XLA's CPU code reaches on elementwise float64 work when nothing is
  computed twice and no kernel waits on another.
- **The W9 step** (`benchmarks.profile`'s step loop, with its statistics): the operations its
  kernels run a step (`benchmarks.fused_ops`), the operations its equations hold (the step's
  jaxpr, each counted once) and its time, as rates against the roof.
- **A kernel's own cost**: a loop of steps of `KERNELS` one-operation kernels on 8 lanes
  (an iteration reads and writes 4 KB, past XLA's own threshold for making a loop one
  kernel, 1 KB). It is the floor of a single trajectory (W1), whose step is its kernels.

Run it as it is (rotorjax's default: every loop one kernel) and with
`ROTORJAX_CPU_LOOP_KERNELS=off` (XLA's own: a kernel launch per fusion and step).
"""

import argparse
import json
import os
import time

import jax
import jax.extend as jex
import jax.numpy as jnp
import numpy as np

from ._hlo import body_kernels, computations, innermost_loop

LANES, CHAINS, DEPTH, KERNELS = 401, 8, 32, 32
#: Elementwise primitives, each one operation a lane in a fused kernel.
_ELEMENTWISE = {"add", "sub", "mul", "div", "neg", "sqrt", "rsqrt", "max", "min", "select_n",
                "lt", "le", "gt", "ge", "eq", "ne", "and", "or", "not", "clamp", "abs",
                "integer_pow", "square", "convert_element_type", "shift_left",
                "shift_right_logical", "bitcast_convert_type", "sign", "exp", "log",
                "cos", "sin", "floor", "rem", "pow"}  # fmt: skip


def _seconds(fn, *args, repeats=5):
    """The fastest of `repeats` runs of jitted `fn` (s), after one to compile."""
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


def _roof_loop(steps):
    """(loop, fused operations a lane and step): eight multiply-add chains a step."""
    scales = 1.0 - 1e-6 * jnp.arange(1, CHAINS + 1)

    def step(_, x):
        chains = [x * scales[j] + 1e-7 * j for j in range(CHAINS)]
        for _ in range(DEPTH):
            chains = [c * 0.999999 + 1e-7 for c in chains]
        return sum(chains[1:], chains[0]) * (1.0 / CHAINS)

    ops = CHAINS * (2 + 2 * DEPTH) + CHAINS
    return jax.jit(lambda x: jax.lax.fori_loop(0, steps, step, x)), ops


def _kernel_loop(steps):
    """A loop of steps of `KERNELS` kernels of one multiply-add on 8 lanes (a carry of
    `KERNELS` arrays, each its own kernel)."""

    def step(_, xs):
        return tuple(x * (1.0 - 1e-9 * k) + 1e-9 for k, x in enumerate(xs))

    return jax.jit(lambda xs: jax.lax.fori_loop(0, steps, step, xs))


def _loop_kernels(fn, *args):
    found = computations(fn.lower(*args).compile().as_text())
    kinds, _, _ = body_kernels(found, innermost_loop(found))
    return sum(kinds.values())


def _body_equations(jaxpr):
    """Elementwise operations in the innermost loop body of `jaxpr` that depend on its
    carry (the step's own work: constants folded by XLA are left out), each counted once."""
    bodies = []

    def find(jaxpr):
        for eqn in jaxpr.eqns:
            if eqn.primitive.name == "while":  # (body, its invariant inputs)
                bodies.append((eqn.params["body_jaxpr"].jaxpr, eqn.params["body_nconsts"]))
            if eqn.primitive.name == "scan":  # a fori_loop of known length
                bodies.append((eqn.params["jaxpr"].jaxpr, eqn.params["num_consts"]))
            for sub in jex.core.jaxprs_in_params(eqn.params):
                find(sub)

    find(jaxpr)
    body, n_consts = bodies[-1]  # the innermost: found last, depth first
    return _count(body, set(map(id, body.invars[n_consts:])))


def _count(jaxpr, dynamic):
    n = 0
    for eqn in jaxpr.eqns:
        live = any(id(v) in dynamic for v in eqn.invars if not isinstance(v, jex.core.Literal))
        subs = list(jex.core.jaxprs_in_params(eqn.params))
        if subs and live:
            for sub in subs:  # a call (pjit, custom_jvp): its inputs follow the caller's
                inner = {id(s) for s, v in zip(sub.invars, eqn.invars, strict=False)
                         if not isinstance(v, jex.core.Literal) and id(v) in dynamic}  # fmt: skip
                n += _count(sub, inner)
        elif live and eqn.primitive.name in _ELEMENTWISE:
            n += 1
        if live:
            dynamic.update(map(id, eqn.outvars))
    return n


def measure(steps=4000):
    jax.config.update("jax_enable_x64", True)
    import rotorjax as rj

    from .fused_ops import count
    from .profile import N_STEPS, _steps

    x = jnp.linspace(0.5, 1.5, LANES)
    roof_loop, roof_ops = _roof_loop(steps)
    roof_s = _seconds(roof_loop, x)
    roof_rate = roof_ops * LANES * steps / roof_s

    omegas = jnp.linspace(100.0, 900.0, LANES)
    y0 = jnp.zeros((LANES, 8)).at[:, 0].set(2.6e-3)
    w9 = jax.jit(_steps(rj.SmoothContact(), True))
    w9_s = _seconds(w9, omegas, y0, repeats=3)
    fusions, lines, _ = count()
    fused = sum(lines.values())
    jaxpr = jax.make_jaxpr(_steps(rj.SmoothContact(), True))(omegas[:1], y0[:1]).jaxpr
    needed = _body_equations(jaxpr)
    per_step = w9_s / N_STEPS

    kernel_loop = _kernel_loop(steps)
    xs = tuple(jnp.full((8,), 1.0) for _ in range(KERNELS))
    kernels = _loop_kernels(kernel_loop, xs)
    kernel_s = _seconds(kernel_loop, xs) / (steps * kernels)
    return {
        "lanes": LANES,
        "roof_ops_per_lane_ns": roof_rate * 1e-9,
        "w9_fusions": fusions,
        "w9_fused_ops": fused,
        "w9_equation_ops": needed,
        "w9_ns_per_trajectory_step": per_step / LANES * 1e9,
        "w9_fused_ops_per_lane_ns": fused * LANES / per_step * 1e-9,
        "w9_equation_ops_per_lane_ns": needed * LANES / per_step * 1e-9,
        "w9_at_roof_ns_per_trajectory_step": needed / roof_rate * 1e9,
        "kernel_ns": kernel_s * 1e9,
        "kernels_in_kernel_loop": kernels,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="steps of the roof's loops")
    args = parser.parse_args(argv)
    out = measure(args.steps)
    print(json.dumps(out))
    roof = out["roof_ops_per_lane_ns"]
    print(f"roof: {roof:.1f} operations a ns (one core, {LANES} lanes)")
    print(f"W9 step: {out['w9_ns_per_trajectory_step']:.1f} ns a trajectory-step; "
          f"{out['w9_fused_ops']} fused operations ({out['w9_fused_ops_per_lane_ns']:.1f} a "
          f"ns, {out['w9_fused_ops_per_lane_ns'] / roof:.0%} of the roof), "
          f"{out['w9_equation_ops']} in its equations "
          f"({out['w9_equation_ops_per_lane_ns'] / roof:.0%} of the roof)")  # fmt: skip
    print(f"a kernel: {out['kernel_ns']:.1f} ns a step ({out['kernels_in_kernel_loop']} "
          f"kernels a step, 8 lanes); XLA_FLAGS {os.environ.get('XLA_FLAGS', '')!r}")  # fmt: skip


if __name__ == "__main__":
    main()

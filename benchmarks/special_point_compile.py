"""What the forward-mode derivative of a Neimark–Sacker point costs to compile:
`python -m benchmarks.special_point_compile` (from the repository root).

The ks_design study's branch at β = 0.5, k_s = 20 MN/m (`studies.ks_design.branch_at`), and
its last Neimark–Sacker point solved again (`special_point_value`) as a function of ln k_s:
the primal (optimistix's Newton loop, whose Jacobian is of second order in the map) and its
`jax.jvp` (the loop, then the implicit derivative: the defining system's Jacobian and its
tangent in k_s). Each is lowered and compiled ahead of time with JAX's `jit`, in one process
with no persistent cache.
"""

import time

import equinox as eqx
import jax
import jax.numpy as jnp


def _timed(name, fn, *args):
    start = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    traced = time.perf_counter()
    compiled = lowered.compile()
    built = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    print(f"| {name} | {traced - start:.1f} | {built - traced:.1f} | "
          f"{time.perf_counter() - built:.2f} | {out} |", flush=True)  # fmt: skip


def main():
    jax.config.update("jax_enable_x64", True)
    import rotorjax as rj
    from studies import ks_design

    params, branch = ks_design.branch_at(ks_design.K_START)
    kinds = list(branch.special_type.values)
    index = max(i for i, kind in enumerate(kinds) if kind == "neimark_sacker")
    log_k = jnp.log(jnp.asarray(params.k_s, dtype=float))

    def speed(x):
        changed = eqx.tree_at(lambda p: p.k_s, params, jnp.exp(x))
        return rj.special_point_value(changed, branch, index)

    print("| program | trace + lower (s) | XLA compile (s) | run (s) | value |")
    print("|---|---|---|---|---|")
    _timed("Newton (primal)", speed, log_k)
    _timed("Newton + implicit jvp", lambda x: jax.jvp(speed, (x,), (jnp.ones(()),)), log_k)


if __name__ == "__main__":
    main()

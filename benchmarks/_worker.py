"""One benchmark measurement, run in a fresh process: python -m benchmarks._worker SPEC_JSON.

Prints one JSON line: compile and run times, peak memory and the stroboscopic samples at the
accuracy-check speeds.
"""

import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

W9 = dict(omega_min=100.0, omega_max=900.0, n_omega=401, n_transient=300, n_record=64, steps=256)
#: Wgrid: omega x beta x E1=E2 x k_s, 25 x 4 x 10 x 20 = 20,000 trajectories at W9's settings.
WGRID = dict(
    omega=np.linspace(100.0, 900.0, 25), beta=np.linspace(0.0, 0.6, 4),
    E_coating=np.geomspace(1e9, 210e9, 10), k_s=np.geomspace(2e6, 200e6, 20),
)  # fmt: skip
#: Speeds of W9 where accuracy is compared (rad/s): 100 (no rub) and 500 (full annular rub)
#: are periodic; 140 is a partial rub with two contact changes per revolution.
CHECK_OMEGAS = (100.0, 140.0, 500.0)


def one_core():
    """Restrict the calling process to one of the cores it may run on (a `preexec_fn`)."""
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def run_on_devices(args, devices, what="worker", pin_one_core=False):
    """`python -m <args…>` in a fresh process on `devices` forced host devices (added to the
    caller's `XLA_FLAGS`); its last stdout line, parsed as JSON. Raises with the stderr's
    tail if it fails. `pin_one_core`: the process may use one core only (a "one core" row:
    a one-device process on a 2-core machine is otherwise free to use both)."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}"
    ).strip()
    if devices > 1:  # forced host devices only make sense on the CPU
        env["JAX_PLATFORMS"] = "cpu"
    out = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, env=env,
                         cwd=Path(__file__).parent.parent,
                         preexec_fn=one_core if pin_one_core else None)  # fmt: skip
    if out.returncode != 0:
        raise RuntimeError(f"{what} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _omegas(spec):
    omegas = np.linspace(W9["omega_min"], W9["omega_max"], W9["n_omega"])
    subset = spec.get("subset")
    if subset and spec["workload"] == "W9":  # evenly spaced subset, with the check speeds
        picked = np.unique(np.concatenate([omegas[:: max(1, omegas.size // subset)], CHECK_OMEGAS]))
        return picked
    if spec["workload"] == "W1":
        return np.array([140.0])
    if spec["workload"] == "Wgrid":
        mesh = np.meshgrid(*WGRID.values(), indexing="ij")
        points = np.stack([m.ravel() for m in mesh], axis=1)  # (20000, 4)
        return points[: spec["subset"]] if spec.get("subset") else points
    return omegas


def _peak_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _jax_impl(spec, omegas):
    import jax
    import jax.numpy as jnp

    import rotorjax as rj

    params = rj.RotorParams()
    mode = spec["impl"]
    kwargs = dict(n_transient=W9["n_transient"], n_record=W9["n_record"], samples_per_rev=1)
    if mode in ("smooth", "paper"):
        kwargs.update(contact=mode, steps_per_rev=W9["steps"])
    elif mode == "exact":  # fixed RK4 steps, each contact change located and stepped to
        kwargs.update(contact="exact", adaptive=False, steps_per_rev=W9["steps"])
    else:  # exact-adaptive: the event path (Dopri8 steps, each contact change located)
        kwargs.update(contact="exact", adaptive=True, max_events=64)

    def one(x):
        if x.ndim == 0:
            return rj.simulate(params, x, **kwargs)
        p = rj.with_field(rj.with_field(params, "beta", x[1]), "k_s", x[3])
        return rj.simulate(rj.with_coating_modulus(p, x[2]), x[0], **kwargs)

    def run(w):
        sol = jax.vmap(one)(w)
        return sol.poincare[..., 1], sol.status

    from rotorjax._batching import DEFAULT_CHUNK_LOCKSTEP, chunk_layout

    devices = jax.devices()
    n_dev = len(devices)
    if len(omegas) == 1:  # W1: one trajectory, a batch of one
        chunk, n_calls = 1, 1
    elif mode == "exact-adaptive":
        # In chunks, as the library lays out a batch whose lanes run in lockstep
        # (`map_in_chunks(lockstep=True)`): a chunk runs as long as its lane of most steps.
        chunk, n_chunks = chunk_layout(len(omegas), 1, spec.get("chunk", DEFAULT_CHUNK_LOCKSTEP))
        n_calls = -(-n_chunks // n_dev)
    else:  # as the library lays out a batch: whole vectors, at most 256 points a device
        chunk, n_calls = chunk_layout(len(omegas), n_dev, spec.get("chunk"))
    per_call = n_dev * chunk
    index = np.minimum(np.arange(n_calls * per_call), len(omegas) - 1)  # pad with the last
    padded = omegas[index]
    program = run
    if n_dev > 1:
        from jax.sharding import Mesh, NamedSharding, PartitionSpec

        mesh = Mesh(np.array(devices), ("batch",))
        sharding = NamedSharding(mesh, PartitionSpec("batch"))
        calls = [jax.device_put(jnp.asarray(padded[k * per_call : (k + 1) * per_call]), sharding)
                 for k in range(n_calls)]  # fmt: skip
        # As the library runs them (rotorjax._batching): each device its own program on its
        # own lanes, so nothing in a step waits for another device.
        program = jax.shard_map(run, mesh=mesh, in_specs=PartitionSpec("batch"),
                                out_specs=PartitionSpec("batch"), check_vma=False)  # fmt: skip
    else:
        calls = [jnp.asarray(padded[k * per_call : (k + 1) * per_call]) for k in range(n_calls)]
    t0 = time.perf_counter()
    compiled = jax.jit(program).lower(calls[0]).compile()
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        outs = [jax.block_until_ready(compiled(w)) for w in calls]
        times.append(time.perf_counter() - t0)
    poincare = np.concatenate([np.asarray(p) for p, _ in outs])[: len(omegas)]
    status = np.concatenate([np.asarray(s) for _, s in outs])[: len(omegas)]
    return compile_s, times, poincare, int(np.sum(status != 0))


def _numba_impl(spec, omegas):
    import rotorjax as rj

    from .baselines import model_constants, numba_rk4

    c = model_constants(rj.RotorParams())
    run = numba_rk4()
    t0 = time.perf_counter()
    run(np.array([100.0]), c, 1, 1, 4)
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        poincare = run(omegas, c, W9["n_transient"], W9["n_record"], W9["steps"])
        times.append(time.perf_counter() - t0)
    return compile_s, times, poincare, 0


def _scipy_impl(spec, omegas):
    import rotorjax as rj

    from .baselines import model_constants, solve_ivp_run

    c = model_constants(rj.RotorParams())
    times = []
    for _ in range(spec["repeats"]):
        t0 = time.perf_counter()
        poincare = solve_ivp_run(omegas, c, W9["n_transient"], W9["n_record"])
        times.append(time.perf_counter() - t0)
    return 0.0, times, poincare, 0


IMPLS = {"smooth": _jax_impl, "exact": _jax_impl, "exact-adaptive": _jax_impl,
         "paper": _jax_impl, "numba": _numba_impl, "scipy": _scipy_impl}  # fmt: skip


def main():
    spec = json.loads(sys.argv[1])
    omegas = _omegas(spec)
    compile_s, times, poincare, failed = IMPLS[spec["impl"]](spec, omegas)
    checks = {}
    if spec["workload"] == "W9":
        strobe_y1 = poincare if poincare.ndim == 2 else poincare[..., 1]
        for w in CHECK_OMEGAS:
            hit = np.flatnonzero(np.isclose(omegas, w))
            if hit.size:
                checks[str(w)] = strobe_y1[hit[0]].tolist()
    result = {
        **spec,
        "n_trajectories": len(omegas),
        "compile_s": compile_s,
        "run_s": times,
        "run_median_s": statistics.median(times),
        "peak_mb": _peak_mb(),
        "failed": failed,
        "checks": checks,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()

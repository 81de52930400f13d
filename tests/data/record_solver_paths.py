"""Record the Poincaré samples of every solver path (run before the solver refactor)."""
import json, sys
import jax, numpy as np
import rotorjax as rj

PATHS = {
    "smooth_rk4": dict(contact="smooth", samples_per_rev=4, steps_per_rev=128),
    "smooth_adaptive": dict(contact="smooth", adaptive=True, samples_per_rev=16, max_steps=100000),
    "exact_events": dict(contact="exact", samples_per_rev=16),
    "exact_located": dict(contact="exact", adaptive=False, samples_per_rev=4, steps_per_rev=128),
    "paper": dict(contact="paper", samples_per_rev=4, steps_per_rev=128),
    "smooth_then_exact_events": dict(contact="smooth_then_exact", samples_per_rev=32),
    "smooth_then_exact_located": dict(contact="smooth_then_exact", adaptive=False, samples_per_rev=4, steps_per_rev=128),
}
y0 = np.zeros(8); y0[0] = 2.3e-3; y0[5] = 0.3
params = rj.RotorParams(beta=0.0)
out = {"jax": jax.__version__, "jaxlib": jax.lib.__version__ if hasattr(jax.lib, "__version__") else "", "omega": 140.0, "y0": y0.tolist(), "n_transient": 6, "n_record": 3, "paths": {}}
for name, kw in PATHS.items():
    sol = rj.simulate(params, 140.0, y0=y0, n_transient=6, n_record=3, **kw)
    rec = {"settings": kw,
           "poincare": [float(v).hex() for v in np.asarray(sol.poincare).ravel()],
           "transient_poincare": [float(v).hex() for v in np.asarray(sol.transient_poincare).ravel()],
           "contact_fraction": float(sol.contact_fraction).hex(),
           "max_penetration": float(sol.max_penetration).hex(),
           "n_contact_changes": int(sol.n_contact_changes),
           "first_contact_time": float(sol.first_contact_time).hex(),
           "status": int(sol.status)}
    print(name, sol.status_name, int(sol.n_contact_changes), float(sol.max_penetration), float(sol.contact_fraction), float(sol.first_contact_time))
    out["paths"][name] = rec
json.dump(out, open(sys.argv[1], "w"), indent=1)

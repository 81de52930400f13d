"""What a solve returns: `Solution`, and the status codes that say what failed."""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import _limits

#: Status codes of `Solution.status` (and `PeriodicOrbit.status`); `STATUS_NAMES[code]`.
SUCCESS = 0
MAX_STEPS = 1  # an adaptive solve took max_steps steps
NONFINITE = 2  # the state became inf or NaN
TOO_MANY_EVENTS = 3  # more than max_events contact changes in one interval
EVENT_ROOT_FAILED = 4  # the Newton root find of a contact event did not converge
NEWTON_FAILED = 5  # a shooting (Newton) solve did not converge
STEP_FAILED = 6  # the adaptive step-size control failed (step too small, rejected, singular)
STATUS_NAMES = (
    "success",
    "max_steps_reached",
    "nonfinite_state",
    "too_many_contact_changes",
    "event_root_failed",
    "newton_failed",
    "step_failed",
)
"""The name of each `Solution.status` code, indexed by the code (0: success)."""


def status_name(status):
    """The name of a status code, or a NumPy array of names for a batch."""
    names = np.asarray(STATUS_NAMES)[np.asarray(status)]
    return str(names) if names.ndim == 0 else names


def status_from_diffrax(result) -> Int[Array, ""]:
    """The status code of a `diffrax.RESULTS` value (an event counts as success)."""
    import diffrax  # here, so that fixed-step solves never import it

    R = diffrax.RESULTS
    code = jnp.asarray(STEP_FAILED)
    for results, status in (
        ((R.successful, R.event_occurred), SUCCESS),
        ((R.max_steps_reached,), MAX_STEPS),
        ((R.nonfinite, R.nonfinite_input), NONFINITE),
        ((R.nonlinear_max_steps_reached, R.nonlinear_divergence), EVENT_ROOT_FAILED),
    ):
        for r in results:
            code = jnp.where(result == r, status, code)
    return code


def status_from_optimistix(result) -> Int[Array, ""]:
    """`SUCCESS`, or `NEWTON_FAILED` for any other `optimistix.RESULTS` value."""
    import optimistix as optx

    return jnp.where(result == optx.RESULTS.successful, SUCCESS, NEWTON_FAILED)


class Solution(eqx.Module):
    """A simulated trajectory; leading batch dimensions appear when `simulate` is vmapped.

    Times are in s, states in m and m/s, ordered as `rotorjax.STATE_NAMES`.

    **Fields:**

    - `omega`: rotational speed (rad/s).
    - `ts`: sample times over the recorded window (s), shape (n_samples,) with
      n_samples = n_record · samples_per_rev.
    - `ys`: the states at `ts`, shape (n_samples, 8).
    - `poincare`: the states at t = kT over the recorded window (T = 2π/ω), shape
      (n_record, 8).
    - `transient_poincare`: the states at t = kT for k < n_transient, shape (n_transient, 8).
    - `y_final`: the state at the end of the recorded window, shape (8,).
    - `contact_fraction`: the share of the recorded window in contact (p > 0).
    - `max_penetration`: the largest p over the recorded window (m).
    - `max_deflection`: the largest disc deflection √(z1² + y1²) over the recorded window
      (m). Both over every step end of the fixed-step paths and the saved points of the
      adaptive smooth path; on the event-located path, over each step's cubic through its
      ends' values and rates (out of contact, no higher than its ends where that cubic
      would peak above p = 0).
    - `max_normal_force`: F_N at that penetration, by the solve's contact law (N).
    - `n_contact_changes`: contact onsets plus losses in the recorded window.
    - `first_contact_time`: the first onset from t = 0 (s; inf when there is none).
    - `n_solves`: starts of the adaptive integration from t = 0; 0 for fixed steps. The
      adaptive smooth path counts its `diffrax.diffeqsolve` calls; the event-located exact
      path starts once and restarts at each located change (contact, or a slip band edge).
    - `status`: a code of `STATUS_NAMES` (0 is success).
    - `violations`: the validity limits passed (`rotorjax.Limits`), an int mask (bit i:
      `LIMIT_NAMES[i]`; 0: valid), checked by `simulate` on the host after the solve. Under
      a JAX transformation (vmap, jit, grad) it cannot be, and is `UNCHECKED` (−1):
      `check_limits(params)` checks a concrete result afterwards.
    """

    omega: Float[Array, "*batch"]
    ts: Float[Array, "*batch n_samples"]
    ys: Float[Array, "*batch n_samples 8"]
    poincare: Float[Array, "*batch n_record 8"]
    transient_poincare: Float[Array, "*batch n_transient 8"]
    y_final: Float[Array, "*batch 8"]
    contact_fraction: Float[Array, "*batch"]
    max_penetration: Float[Array, "*batch"]
    max_normal_force: Float[Array, "*batch"]
    max_deflection: Float[Array, "*batch"]
    n_contact_changes: Int[Array, "*batch"]
    first_contact_time: Float[Array, "*batch"]
    n_solves: Int[Array, "*batch"]
    status: Int[Array, "*batch"]
    violations: Int[Array, "*batch"]

    @property
    def succeeded(self) -> Bool[Array, "*batch"]:
        """Whether the solve succeeded (`status == 0`)."""
        return self.status == SUCCESS

    @property
    def status_name(self):
        """The status as a string, or a NumPy array of strings for a batch."""
        return status_name(self.status)

    @property
    def valid(self) -> Bool[Array, "*batch"]:
        """Whether the point is inside every validity limit (`violations == 0`; an
        unchecked point is not)."""
        return self.violations == 0

    @property
    def violation_names(self) -> list[str]:
        """The limits an unbatched solution passed, by name ([] when valid)."""
        return _limits.violation_names(self.violations)

    def check_limits(self, params) -> "Solution":
        """This solution with `violations` computed for `params` (its `limits`): host NumPy,
        for a concrete (possibly batched) result, e.g. after `jax.vmap(simulate)`.

        **Arguments:**

        - `params`: the model (`RotorParams`) it was solved with; fields batched like the
          solution broadcast against it.
        """
        mask = _limits.violations(self.max_deflection, self.max_penetration,
                                  self.contact_fraction, params)  # fmt: skip
        return dataclasses.replace(self, violations=mask)

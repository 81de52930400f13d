"""What a solve returns: `Solution`, and the status codes that say what failed."""

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int

#: Status codes of `Solution.status` (and `PeriodicOrbit.status`); `STATUS_NAMES[code]`.
SUCCESS = 0
MAX_STEPS = 1  # an adaptive solve took max_steps steps
NONFINITE = 2  # the state became inf or NaN
TOO_MANY_EVENTS = 3  # more than max_events contact changes in one sample interval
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


def status_name(status):
    """The name of a status code, or a NumPy array of names for a batch."""
    names = np.asarray(STATUS_NAMES)[np.asarray(status)]
    return str(names) if names.ndim == 0 else names


def status_from_diffrax(result) -> Int[Array, ""]:
    """The status code of a `diffrax.RESULTS` value (an event counts as success)."""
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
    - `max_normal_force`: F_N at that penetration, by the solve's contact law (N).
    - `n_contact_changes`: contact onsets plus losses in the recorded window.
    - `first_contact_time`: the first onset from t = 0 (s; inf when there is none).
    - `n_solves`: adaptive solves (`diffrax.diffeqsolve` calls) from t = 0; 0 for fixed
      steps. The event-located exact path makes one per sample interval plus one per
      contact change.
    - `status`: a code of `STATUS_NAMES` (0 is success).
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
    n_contact_changes: Int[Array, "*batch"]
    first_contact_time: Float[Array, "*batch"]
    n_solves: Int[Array, "*batch"]
    status: Int[Array, "*batch"]

    @property
    def succeeded(self) -> Bool[Array, "*batch"]:
        """Whether the solve succeeded (`status == 0`)."""
        return self.status == SUCCESS

    @property
    def status_name(self):
        """The status as a string, or a NumPy array of strings for a batch."""
        return status_name(self.status)

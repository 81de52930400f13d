"""The rotor's periodic orbits as zeros for the continuation engine: fixed points of the
period-n stroboscopic map, F(y, ω) = Pⁿ(y; ω) − y (the first piece of issue 15)."""

import equinox as eqx

from .._contact import SmoothContact
from .._solver import FixedRK4, SolverConfig
from .._vector_field import Coefficients


class StroboscopicResidual(eqx.Module):
    """F(u, (params, epsilon)) = Pⁿ(y; ω) − y for u = (y, ω): y the state at t = 0, shape
    (8,) (m, m/s), ω in rad/s, `epsilon` the smoothing width (m).

    Pⁿ is `period` revolutions of fixed-step RK4 (`steps_per_rev` a revolution) of the
    smoothed law. Hashable, so that `continue_branch` compiles once per setting.
    """

    steps_per_rev: int = eqx.field(static=True, default=256)
    period: int = eqx.field(static=True, default=1)

    def __call__(self, u, args):
        params, epsilon = args
        y, omega = u[:-1], u[-1]
        cfg = SolverConfig(samples_per_rev=self.steps_per_rev, epsilon=epsilon)
        strobe = FixedRK4(SmoothContact(epsilon)).revolution_map(
            Coefficients.from_params(params), omega, self.steps_per_rev, cfg, n_rev=self.period
        )
        return strobe(y) - y

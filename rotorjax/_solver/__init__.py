"""The solver family: one scheme per file, chosen from a `SolverConfig` in one table."""

from .._contact import SmoothContact
from ._base import AbstractScheme as AbstractScheme
from ._base import Record as Record
from ._base import Stats as Stats
from ._base import Transient as Transient
from ._compose import TransientThenRecord as TransientThenRecord
from ._config import CONTACT_MODES as CONTACT_MODES
from ._config import MIN_LOCATED_STEPS as MIN_LOCATED_STEPS
from ._config import SOLVER_DEFAULTS as SOLVER_DEFAULTS
from ._config import SOLVER_HELP as SOLVER_HELP
from ._config import ContactMode as ContactMode
from ._config import SolverConfig as SolverConfig
from ._config import check_setting_names as check_setting_names
from ._config import solver_config as solver_config
from ._located import LocatedExact as LocatedExact
from ._located import hermite_crossing as hermite_crossing
from ._located import located_stepper as located_stepper
from ._located import penetration_rate as penetration_rate
from ._paper import PaperRK4 as PaperRK4
from ._rk4 import AbstractFixedStep as AbstractFixedStep
from ._rk4 import FixedRK4 as FixedRK4
from ._rk4 import rk4_stepper as rk4_stepper
from ._rk4 import rotate as rotate
from ._rk4 import small_angle_cos_sin as small_angle_cos_sin
from ._rk4 import stack_state as stack_state
from ._rk4 import unstack_state as unstack_state


def __getattr__(name: str):
    """The adaptive schemes, imported on first use: they need diffrax, which fixed-step
    solves (and so every default CLI call) never import."""
    if name == "AdaptiveSmooth":
        from ._adaptive import AdaptiveSmooth

        return AdaptiveSmooth
    if name == "EventExact":
        from ._events import EventExact

        return EventExact
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _adaptive_smooth(cfg):
    from ._adaptive import AdaptiveSmooth

    return AdaptiveSmooth(SmoothContact(cfg.epsilon))


def _event_exact(cfg):
    from ._events import EventExact

    return EventExact()


#: (contact, adaptive) → the scheme that solves it, built from the config.
_SCHEMES = {
    ("smooth", False): lambda cfg: FixedRK4(SmoothContact(cfg.epsilon)),
    ("smooth", True): _adaptive_smooth,
    ("exact", False): lambda cfg: LocatedExact(),
    ("exact", True): _event_exact,
    ("paper", False): lambda cfg: PaperRK4(),
    ("smooth_then_exact", False): lambda cfg: TransientThenRecord(
        FixedRK4(SmoothContact(cfg.epsilon)), LocatedExact()
    ),
    ("smooth_then_exact", True): lambda cfg: TransientThenRecord(
        FixedRK4(SmoothContact(cfg.epsilon)), _event_exact(cfg)
    ),
}


def scheme_for(cfg: SolverConfig) -> AbstractScheme:
    """The scheme that solves `cfg` (its contact mode and whether it is adaptive)."""
    return _SCHEMES[cfg.contact, cfg.is_adaptive](cfg)


def fixed_step_scheme(cfg: SolverConfig) -> AbstractFixedStep:
    """The fixed-step scheme of the same contact law as the recorded window of `cfg`'s
    solve: the solve's own where it is fixed-step, else the fixed-step scheme of its law
    (`FixedRK4` of the smoothed law, `LocatedExact` of the exact one)."""
    scheme = scheme_for(cfg)
    if isinstance(scheme, TransientThenRecord):
        scheme = scheme.record_scheme
    if isinstance(scheme, AbstractFixedStep):
        return scheme
    if scheme.contact_name == "smooth":
        return FixedRK4(SmoothContact(cfg.epsilon))
    return LocatedExact()

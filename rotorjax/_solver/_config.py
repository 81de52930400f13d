"""`SolverConfig`: every solver setting and its default, in one place.

`simulate`, grids, TOML grid studies, `bifurcation`, `sensitivity` and the command line all
take their defaults from here (`SOLVER_DEFAULTS`), and `SolverConfig.resolved` is the one
place that decides whether a solve is adaptive and how many steps per revolution it takes.
"""

import dataclasses
import difflib
import types
from typing import Literal

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array

from .._arrays import as_float
from .._contact import DEFAULT_EPSILON

ContactMode = Literal["smooth", "exact", "paper", "smooth_then_exact"]
CONTACT_MODES = ("smooth", "exact", "paper", "smooth_then_exact")
"""The contact treatments of `simulate`'s `contact` (see `SolverConfig`)."""

#: Fewest steps per revolution of the located exact scheme (its phase rotations need
#: ω dt ≤ π/4).
MIN_LOCATED_STEPS = 8
#: Steps per revolution that the adaptive smooth solve may take, by default.
ADAPTIVE_STEPS_PER_REV = 1000
#: Steps per sample interval (or 16th of a revolution where samples are fewer) that the
#: event-located exact solve may take, by default.
EVENT_INTERVAL_MAX_STEPS = 4096


def _setting(default, help, *, static=True, units=None):
    metadata = {"help": help, "units": units}
    if static:
        return eqx.field(static=True, default=default, metadata=metadata)
    return eqx.field(converter=as_float, default=default, metadata=metadata)


class SolverConfig(eqx.Module):
    """The settings of a solve (`rotorjax.simulate`). Sizes and modes are static; the
    tolerances are traced arrays, so changing them never recompiles.

    **Fields:**

    - `n_transient`: revolutions before the recorded window.
    - `n_record`: revolutions recorded.
    - `samples_per_rev`: samples per recorded revolution.
    - `steps_per_rev`: fixed RK4 steps per revolution (None: `samples_per_rev`).
    - `contact`: `"smooth"`, `"exact"`, `"paper"` or `"smooth_then_exact"`.
    - `adaptive`: adaptive steps (None: the mode's default, see `resolved`).
    - `max_steps`: adaptive steps allowed (None: 1000 per revolution for the adaptive
      smooth solve; for the event-located exact one, 4096 per interval: a sample interval,
      or a 16th of a revolution where samples are fewer).
    - `max_events`: contact changes + 1 allowed per interval (event-located exact), so
      `max_events` − 1 changes fit.
    - `paper_max_iter`: step corrections allowed per step (`"paper"`).
    - `epsilon`: smoothing width of the smoothed law (m).
    - `rtol`, `atol`: adaptive tolerances (relative; m and m/s). rtol 5e-11: on the event
      path's Dopri8 steps no check speed of BENCHMARKS.md is less accurate than on Tsit5's
      at the earlier 1e-10.
    - `root_tol`: tolerance of the event times (s).
    - `paper_tolerance`: |p| accepted at a corrected contact step (m), Eq. (28)–(29).
    """

    n_transient: int = _setting(300, "transient revolutions")
    n_record: int = _setting(64, "recorded revolutions")
    samples_per_rev: int = _setting(256, "samples per recorded revolution")
    steps_per_rev: int | None = _setting(None, "fixed RK4 steps per revolution "
                                         "(default: samples per revolution)")  # fmt: skip
    contact: str = _setting("smooth", "contact treatment")
    adaptive: bool | None = _setting(None, "adaptive steps (default: the mode's default)")
    max_steps: int | None = _setting(None, "adaptive steps allowed (default: the mode's)")
    max_events: int = _setting(16, "contact changes + 1 per interval")
    paper_max_iter: int = _setting(20, "step corrections allowed per step (paper)")
    epsilon: Array = _setting(DEFAULT_EPSILON, "smoothing width", static=False, units="m")
    rtol: Array = _setting(5e-11, "adaptive relative tolerance", static=False)
    atol: Array = _setting(1e-13, "adaptive absolute tolerance", static=False, units="m")
    root_tol: Array = _setting(1e-14, "event time tolerance", static=False, units="s")
    paper_tolerance: Array = _setting(1e-9, "paper step tolerance", static=False, units="m")

    def __check_init__(self):
        _check_config(self)

    @property
    def is_adaptive(self) -> bool:
        """Whether the solve is adaptive. `adaptive=None` means the mode's default:
        adaptive (Dopri8 with located events) for `"exact"` and `"smooth_then_exact"`,
        fixed RK4 otherwise."""
        if self.adaptive is None:
            return self.contact in ("exact", "smooth_then_exact")
        return bool(self.adaptive)

    @property
    def steps(self) -> int:
        """Fixed RK4 steps per revolution (`steps_per_rev`, default `samples_per_rev`)."""
        return self.samples_per_rev if self.steps_per_rev is None else self.steps_per_rev

    @property
    def fixed_rk4_steps(self) -> int | None:
        """Steps per revolution of the fixed-step RK4 part of the solve, or None when the
        whole solve is adaptive."""
        if self.is_adaptive and self.contact in ("smooth", "exact"):
            return None
        return self.steps

    def rk4_steps_to_check(self, lyapunov: bool = False) -> int | None:
        """Fixed RK4 steps per revolution whose stability must be checked: the solve's
        (`fixed_rk4_steps`), or with `lyapunov` the exponent's, which always takes fixed
        steps (`steps`); None when nothing takes fixed steps."""
        if self.fixed_rk4_steps is not None:
            return self.fixed_rk4_steps
        return self.steps if lyapunov else None

    def resolved(self) -> "SolverConfig":
        """The same settings with every default decided: `adaptive` a bool,
        `steps_per_rev` and `max_steps` integers."""
        adaptive = self.is_adaptive
        max_steps = self.max_steps
        if max_steps is None:
            smooth_adaptive = self.contact == "smooth" and adaptive
            n_rev = self.n_transient + self.n_record
            per_rev = ADAPTIVE_STEPS_PER_REV * n_rev
            max_steps = per_rev if smooth_adaptive else EVENT_INTERVAL_MAX_STEPS
        return dataclasses.replace(
            self, adaptive=adaptive, steps_per_rev=self.steps, max_steps=max_steps
        )


SOLVER_DEFAULTS = types.MappingProxyType(
    {f.name: f.default for f in dataclasses.fields(SolverConfig)}
)
"""Every setting's default, read from `SolverConfig`'s fields (read-only)."""
#: Each setting's help text and units, for the command line and the docs.
SOLVER_HELP = {f.name: dict(f.metadata) for f in dataclasses.fields(SolverConfig)}


def solver_config(**settings) -> SolverConfig:
    """A `SolverConfig` from keyword settings; an unknown name is refused with the allowed
    ones (and a "did you mean")."""
    check_setting_names(settings)
    return SolverConfig(**settings)


def check_setting_names(settings, where: str = "") -> None:
    """Refuse names that are not `SolverConfig` fields."""
    for name in settings:
        if name not in SOLVER_DEFAULTS:
            near = difflib.get_close_matches(name, SOLVER_DEFAULTS, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ValueError(
                f"unknown solver setting {where + name!r}{hint}: allowed are "
                + ", ".join(SOLVER_DEFAULTS)
            )


def _check_config(cfg):
    def fail(name, value, allowed):
        raise ValueError(f"{name} = {value!r} is not allowed: must be {allowed}")

    if cfg.contact not in CONTACT_MODES:
        fail("contact", cfg.contact, "one of " + ", ".join(CONTACT_MODES))
    if cfg.adaptive is not None and not isinstance(cfg.adaptive, bool | np.bool_):
        fail("adaptive", cfg.adaptive, "True, False or None")
    for name in ("n_transient", "n_record", "samples_per_rev", "steps_per_rev", "max_steps",
                 "max_events", "paper_max_iter"):  # fmt: skip
        value = getattr(cfg, name)
        if value is None and name in ("steps_per_rev", "max_steps"):
            continue
        minimum = 0 if name == "n_transient" else 1
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < minimum:
            fail(name, value, f"an integer >= {minimum}")
    adaptive = cfg.is_adaptive
    if cfg.contact == "paper" and adaptive:
        fail("adaptive", cfg.adaptive, "False or None with contact='paper' (fixed RK4 steps)")
    if cfg.steps % cfg.samples_per_rev:
        fail("steps_per_rev", cfg.steps, f"a multiple of samples_per_rev = {cfg.samples_per_rev}")
    exact_mode = cfg.contact in ("exact", "smooth_then_exact")
    if exact_mode and adaptive and cfg.steps != cfg.samples_per_rev:
        fail("steps_per_rev", cfg.steps,
             "equal to samples_per_rev in adaptive exact modes (steps adapt)")  # fmt: skip
    if exact_mode and not adaptive and cfg.steps < MIN_LOCATED_STEPS:
        fail("steps_per_rev", cfg.steps, f">= {MIN_LOCATED_STEPS} in fixed-step exact modes")
    for name in ("epsilon", "rtol", "atol", "root_tol", "paper_tolerance"):
        value = getattr(cfg, name)
        if not isinstance(value, jax.core.Tracer) and not np.all(np.asarray(value) > 0):
            fail(name, float(value), "> 0")

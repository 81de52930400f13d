"""rotorjax: a differentiable JAX model of a rotor-casing system under axial load and radial rub.

Importing rotorjax enables JAX's float64 mode: the contact stages lie at sub-nanometre
penetrations and need it (SPEC §2.6). If JAX's backend has not started yet, it also
exposes every CPU core as a host device (`XLA_FLAGS`), so that batched entry points shard
over them; `ROTORJAX_HOST_DEVICES=off` (or your own `XLA_FLAGS` device count) prevents it.
On a CPU with AVX-512 it asks XLA for 512-bit vectors; `ROTORJAX_CPU_VECTOR_WIDTH=off` (or
your own `--xla_cpu_prefer_vector_width`) prevents it. It makes XLA's CPU compiler compile
each loop as one kernel, but in Newton's programs, skip LLVM's instruction schedulers and
emit its fusions with its faster-compiling LLVM IR emitters (`ROTORJAX_CPU_LOOP_KERNELS=off`
and `ROTORJAX_CPU_FAST_COMPILE=off`, or your own `--xla_backend_extra_options` and
`--xla_cpu_use_fusion_emitters`, prevent it).
The paper's equations, one function each, are in `rotorjax.equations`.
"""

import importlib as _importlib
import importlib.metadata as _metadata
import typing as _typing

from ._platform import use_all_cores as _use_all_cores
from ._platform import use_backend_options as _use_backend_options
from ._platform import use_fast_fusion_emitters as _use_fast_fusion_emitters
from ._platform import use_lane_independent_scheduler as _use_lane_independent_scheduler
from ._platform import use_wide_vectors as _use_wide_vectors

_use_all_cores()  # every core a host device, if JAX has not started (see README)
_use_wide_vectors()  # 512-bit vectors on a CPU with AVX-512, likewise
_use_backend_options()  # loops as one CPU kernel, LLVM's fast compile (see README)
_use_fast_fusion_emitters()  # XLA's faster-compiling fusion emitters (see README)
_use_lane_independent_scheduler()  # results independent of the chunk's lanes (see README)

import jax as _jax

_jax.config.update("jax_enable_x64", True)
# Checked without starting the backend, so that jax.distributed may still be initialised.
if _jax.dtypes.canonicalize_dtype(float) != _jax.numpy.float64:  # pragma: no cover
    raise RuntimeError("rotorjax needs float64: could not enable jax_enable_x64")

# The public API, as tools read it; at run time `__getattr__` imports each name on first use.
if _typing.TYPE_CHECKING:
    from . import equations as equations
    from ._analysis import MAP_CONTACTS as MAP_CONTACTS
    from ._analysis import PeriodicOrbit as PeriodicOrbit
    from ._analysis import disc_spectrum as disc_spectrum
    from ._analysis import find_periodic_orbit as find_periodic_orbit
    from ._analysis import full_spectrum as full_spectrum
    from ._analysis import lyapunov_exponent as lyapunov_exponent
    from ._analysis import map_lyapunov_exponent as map_lyapunov_exponent
    from ._analysis import whirl_direction as whirl_direction
    from ._basins import FAILED as FAILED
    from ._basins import UNSETTLED as UNSETTLED
    from ._basins import WHIRLS as WHIRLS
    from ._basins import attractor_name as attractor_name
    from ._basins import basin_fractions as basin_fractions
    from ._basins import basins as basins
    from ._basins import disc_displacement_grid as disc_displacement_grid
    from ._basins import hysteresis as hysteresis
    from ._basins import hysteresis_labels as hysteresis_labels
    from ._basins import random_disturbances as random_disturbances
    from ._bifurcation import bifurcation as bifurcation
    from ._bifurcation import class_counts as class_counts
    from ._bifurcation import initial_states as initial_states
    from ._calibrate import CalibrationReport as CalibrationReport
    from ._calibrate import calibrate as calibrate
    from ._calibrate import read_curve as read_curve
    from ._calibrate import relative_error as relative_error
    from ._classify import MOTIONS as MOTIONS
    from ._classify import RUB_FORMS as RUB_FORMS
    from ._classify import Classification as Classification
    from ._classify import chaos_threshold as chaos_threshold
    from ._classify import classify as classify
    from ._classify import rub_form as rub_form
    from ._classify import settling_period as settling_period
    from ._classify import stroboscopic_period as stroboscopic_period
    from ._contact import DEFAULT_EPSILON as DEFAULT_EPSILON
    from ._contact import AbstractContact as AbstractContact
    from ._contact import ExactContact as ExactContact
    from ._contact import SmoothContact as SmoothContact
    from ._continuation import BRANCH_POINTS as BRANCH_POINTS
    from ._continuation import DIFFERENTIABLE_POINTS as DIFFERENTIABLE_POINTS
    from ._continuation import continuation as continuation
    from ._continuation import continuation_seeds as continuation_seeds
    from ._continuation import continue_special_point as continue_special_point
    from ._continuation import special_point_value as special_point_value
    from ._continuation import switch_branch as switch_branch
    from ._fe import ForceDisplacementCurve as ForceDisplacementCurve
    from ._fe import fe_curve as fe_curve
    from ._fe import fe_force_displacement as fe_force_displacement
    from ._fe import fe_linear_stiffness as fe_linear_stiffness
    from ._grid import first_rub_speed as first_rub_speed
    from ._grid import grid as grid
    from ._limits import LIMIT_BITS as LIMIT_BITS
    from ._limits import LIMIT_NAMES as LIMIT_NAMES
    from ._limits import UNCHECKED as UNCHECKED
    from ._limits import Limits as Limits
    from ._limits import shaft_stress as shaft_stress
    from ._limits import violation_names as violation_names
    from ._limits import violations as violations
    from ._params import FRICTION_LAWS as FRICTION_LAWS
    from ._params import RotorParams as RotorParams
    from ._params import with_coating_modulus as with_coating_modulus
    from ._params import with_field as with_field
    from ._plots import plot_basin_fractions as plot_basin_fractions
    from ._plots import plot_basin_image as plot_basin_image
    from ._plots import plot_bifurcation as plot_bifurcation
    from ._plots import plot_branch as plot_branch
    from ._plots import plot_orbit as plot_orbit
    from ._plots import plot_spectrum as plot_spectrum
    from ._plots import plot_waveform as plot_waveform
    from ._runner import run_grid_study as run_grid_study
    from ._sensitivity import METHODS as METHODS
    from ._sensitivity import RESPONSES as RESPONSES
    from ._sensitivity import ChaoticResponseWarning as ChaoticResponseWarning
    from ._sensitivity import Sensitivity as Sensitivity
    from ._sensitivity import response_value as response_value
    from ._sensitivity import sensitivity as sensitivity
    from ._sensitivity_map import sensitivity_map as sensitivity_map
    from ._simulate import simulate as simulate
    from ._solution import STATUS_NAMES as STATUS_NAMES
    from ._solution import Solution as Solution
    from ._solver import CONTACT_MODES as CONTACT_MODES
    from ._solver import SOLVER_DEFAULTS as SOLVER_DEFAULTS
    from ._solver import SolverConfig as SolverConfig
    from ._store import open_grid as open_grid
    from ._study import GridStudy as GridStudy
    from ._study import load_grid_study as load_grid_study
    from ._vector_field import STATE_NAMES as STATE_NAMES


def _public_names() -> dict[str, tuple[str, str | None]]:
    """{name: (the module that defines it, its name there; None for a module)}, read from the
    `TYPE_CHECKING` imports above: one list, which tools (type checkers, griffe) read and
    `__getattr__` resolves."""
    import ast
    from pathlib import Path

    tree = ast.parse(Path(__file__).read_text(encoding="utf-8"))
    guard = next(
        node
        for node in tree.body
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)
    )
    return {alias.asname: ("." + alias.name, None) if node.module is None
            else ("." * node.level + node.module, alias.name)
            for node in guard.body for alias in node.names}  # fmt: skip


_PUBLIC = _public_names()


def __getattr__(name: str):
    """Import a public name on first use, so that `import rotorjax` (and every CLI call)
    loads only what it needs: xarray, zarr and optax wait for the first result that uses
    them."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'rotorjax' has no attribute {name!r}")
    module_name, attribute = _PUBLIC[name]
    module = _importlib.import_module(module_name, __name__)
    value = module if attribute is None else getattr(module, attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


try:
    __version__ = _metadata.version("rotorjax")
except _metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree
    __version__ = "0+unknown"

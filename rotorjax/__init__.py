"""rotorjax: a differentiable JAX model of a rotor-casing system under axial load and radial rub.

Importing rotorjax enables JAX's float64 mode: the contact stages lie at sub-nanometre
penetrations and need it (SPEC §2.6).
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)
if not _jax.numpy.zeros(()).dtype == _jax.numpy.float64:  # pragma: no cover
    raise RuntimeError("rotorjax needs float64: could not enable jax_enable_x64")

from ._analysis import MOTIONS as MOTIONS
from ._analysis import RUB_FORMS as RUB_FORMS
from ._analysis import PeriodicOrbit as PeriodicOrbit
from ._analysis import chaos_threshold as chaos_threshold
from ._analysis import disc_spectrum as disc_spectrum
from ._analysis import find_periodic_orbit as find_periodic_orbit
from ._analysis import full_spectrum as full_spectrum
from ._analysis import lyapunov_exponent as lyapunov_exponent
from ._analysis import map_lyapunov_exponent as map_lyapunov_exponent
from ._analysis import motion_code as motion_code
from ._analysis import motion_name as motion_name
from ._analysis import rub_form as rub_form
from ._analysis import rub_form_code as rub_form_code
from ._analysis import settling_period as settling_period
from ._analysis import stroboscopic_period as stroboscopic_period
from ._analysis import whirl_direction as whirl_direction
from ._bifurcation import bifurcation as bifurcation
from ._bifurcation import initial_states as initial_states
from ._calibrate import CalibrationReport as CalibrationReport
from ._calibrate import calibrate as calibrate
from ._calibrate import read_curve as read_curve
from ._calibrate import relative_error as relative_error
from ._contact import CHI as CHI
from ._contact import DEFAULT_EPSILON as DEFAULT_EPSILON
from ._contact import AbstractContact as AbstractContact
from ._contact import ExactContact as ExactContact
from ._contact import SmoothContact as SmoothContact
from ._contact import coating_share as coating_share
from ._contact import coating_share_closed_form as coating_share_closed_form
from ._contact import contact_force_components as contact_force_components
from ._contact import friction_force as friction_force
from ._contact import hertz_stiffness as hertz_stiffness
from ._contact import low_rub_coefficient as low_rub_coefficient
from ._contact import normal_force as normal_force
from ._contact import rub_coefficient as rub_coefficient
from ._contact import stage_thresholds as stage_thresholds
from ._fe import ForceDisplacementCurve as ForceDisplacementCurve
from ._fe import fe_curve as fe_curve
from ._fe import fe_force_displacement as fe_force_displacement
from ._fe import fe_linear_stiffness as fe_linear_stiffness
from ._grid import first_rub_speed as first_rub_speed
from ._grid import grid as grid
from ._grid import to_dataset as to_dataset
from ._params import RotorParams as RotorParams
from ._params import with_coating_modulus as with_coating_modulus
from ._params import with_field as with_field
from ._plots import plot_bifurcation as plot_bifurcation
from ._plots import plot_orbit as plot_orbit
from ._plots import plot_spectrum as plot_spectrum
from ._plots import plot_waveform as plot_waveform
from ._runner import run_study as run_study
from ._sensitivity import METHODS as METHODS
from ._sensitivity import RESPONSES as RESPONSES
from ._sensitivity import ChaoticResponseWarning as ChaoticResponseWarning
from ._sensitivity import Sensitivity as Sensitivity
from ._sensitivity import response_value as response_value
from ._sensitivity import sensitivity as sensitivity
from ._sensitivity import sensitivity_map as sensitivity_map
from ._shaft import buckling_load as buckling_load
from ._shaft import cubic_stiffness as cubic_stiffness
from ._shaft import linear_stiffness as linear_stiffness
from ._shaft import restoring_force as restoring_force
from ._solve import CONTACT_MODES as CONTACT_MODES
from ._solve import STATUS_NAMES as STATUS_NAMES
from ._solve import Solution as Solution
from ._solve import SolverConfig as SolverConfig
from ._solve import simulate as simulate
from ._store import open_grid as open_grid
from ._study import Study as Study
from ._study import load_study as load_study
from ._vector_field import STATE_NAMES as STATE_NAMES
from ._vector_field import Coefficients as Coefficients
from ._vector_field import penetration as penetration
from ._vector_field import rub_forces as rub_forces
from ._vector_field import vector_field as vector_field

__version__ = "0.1.0"

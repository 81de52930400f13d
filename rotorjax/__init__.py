"""rotorjax: a differentiable JAX model of a rotor-casing system under axial load and radial rub.

Importing rotorjax enables JAX's float64 mode: the contact stages lie at sub-nanometre
penetrations and need it (SPEC §2.6).
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)
if not _jax.numpy.zeros(()).dtype == _jax.numpy.float64:  # pragma: no cover
    raise RuntimeError("rotorjax needs float64: could not enable jax_enable_x64")

from ._contact import (
    CHI as CHI,
    DEFAULT_EPSILON as DEFAULT_EPSILON,
    AbstractContact as AbstractContact,
    ExactContact as ExactContact,
    SmoothContact as SmoothContact,
    coating_share as coating_share,
    coating_share_closed_form as coating_share_closed_form,
    contact_force_components as contact_force_components,
    friction_force as friction_force,
    hertz_stiffness as hertz_stiffness,
    low_rub_coefficient as low_rub_coefficient,
    normal_force as normal_force,
    rub_coefficient as rub_coefficient,
    stage_thresholds as stage_thresholds,
)
from ._params import (
    RotorParams as RotorParams,
    with_coating_modulus as with_coating_modulus,
    with_field as with_field,
)
from ._shaft import (
    buckling_load as buckling_load,
    cubic_stiffness as cubic_stiffness,
    linear_stiffness as linear_stiffness,
    restoring_force as restoring_force,
)
from ._vector_field import (
    STATE_NAMES as STATE_NAMES,
    Coefficients as Coefficients,
    penetration as penetration,
    rub_forces as rub_forces,
    vector_field as vector_field,
)

__version__ = "0.1.0"

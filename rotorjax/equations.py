"""The paper's equations, one function each (Eq. 16–27), for checking and extending.

    import rotorjax.equations as eq
    eq.linear_stiffness(E, r, l, N)  # k_eq of Eq. (16), N/m

The simulation itself needs none of these directly: `rotorjax.RotorParams` derives k_eq,
α, k_h and the stage thresholds, and `rotorjax.simulate` integrates Eq. (26).
"""

from ._coating_share import coating_share as coating_share
from ._coating_share import coating_share_closed_form as coating_share_closed_form
from ._contact import CHI as CHI
from ._contact import contact_force_components as contact_force_components
from ._contact import friction_force as friction_force
from ._contact import hertz_stiffness as hertz_stiffness
from ._contact import low_rub_coefficient as low_rub_coefficient
from ._contact import normal_force as normal_force
from ._contact import rub_coefficient as rub_coefficient
from ._contact import stage_thresholds as stage_thresholds
from ._friction import slip_sign as slip_sign
from ._friction import slip_speed as slip_speed
from ._shaft import beam_column_stiffness as beam_column_stiffness
from ._shaft import buckling_load as buckling_load
from ._shaft import cubic_stiffness as cubic_stiffness
from ._shaft import galerkin_cubic_stiffness as galerkin_cubic_stiffness
from ._shaft import linear_stiffness as linear_stiffness
from ._shaft import restoring_force as restoring_force
from ._shaft import sine_mode_cubic_stiffness as sine_mode_cubic_stiffness
from ._vector_field import penetration as penetration
from ._vector_field import rub_forces as rub_forces
from ._vector_field import vector_field as vector_field

__all__ = [
    "CHI", "beam_column_stiffness", "buckling_load", "coating_share", "coating_share_closed_form",
    "contact_force_components", "cubic_stiffness", "friction_force", "galerkin_cubic_stiffness",
    "hertz_stiffness",
    "linear_stiffness", "low_rub_coefficient", "normal_force", "penetration",
    "restoring_force", "rub_coefficient", "rub_forces", "sine_mode_cubic_stiffness",
    "slip_sign", "slip_speed",
    "stage_thresholds", "vector_field",
]  # fmt: skip

"""Continuation of periodic orbits: a generic pseudo-arclength engine and its special points
(`_arclength`, `_detect`), the rotor's stroboscopic map as its residual (`_rotor`), the
public `continuation` and `switch_branch` (`_branch`), and special points as
differentiable functions of the model (`_points`)."""

from ._arclength import Branch as Branch
from ._arclength import continue_branch as continue_branch
from ._branch import BRANCH_POINTS as BRANCH_POINTS
from ._branch import continuation as continuation
from ._branch import switch_branch as switch_branch
from ._detect import SPECIAL_POINTS as SPECIAL_POINTS
from ._detect import SpecialPoint as SpecialPoint
from ._detect import locate_special_points as locate_special_points
from ._points import DIFFERENTIABLE_POINTS as DIFFERENTIABLE_POINTS
from ._points import continue_special_point as continue_special_point
from ._points import special_point_value as special_point_value
from ._rotor import MapArgs as MapArgs
from ._rotor import PeriodicOrbitResidual as PeriodicOrbitResidual
from ._seeds import continuation_seeds as continuation_seeds

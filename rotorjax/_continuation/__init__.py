"""Pseudo-arclength continuation of zeros of F(x, λ) = 0, and its special points.

The engine of the continuation issue (#15), generic in F: `continue_branch` follows a branch
and `locate_special_points` finds folds, period doublings, Neimark–Sacker and branch points
on it; `StroboscopicResidual` makes the rotor's periodic orbits such zeros. The public
`rotorjax.continuation`, grazing and contact-loss points, branch switching, two-parameter
continuation and the derivatives of special points are not built yet.
"""

from ._arclength import Branch as Branch
from ._arclength import continue_branch as continue_branch
from ._detect import SPECIAL_POINTS as SPECIAL_POINTS
from ._detect import SpecialPoint as SpecialPoint
from ._detect import locate_special_points as locate_special_points
from ._rotor import StroboscopicResidual as StroboscopicResidual

"""Basins of attraction: which attractor each of many starting states reaches, and how often.

- `_starts`: sets of starting states (a disc-displacement grid, seeded random disturbances);
- `_features`: the on-device reduction of one trajectory to a few features, and the names a
  rotor engineer uses for them;
- `_attractors`: `basins`, the batched run, the grouping into attractors and the dataset;
- `_sweep`: `basin_fractions` (basins along a parameter, attractors matched across values)
  and `hysteresis` (run-up and run-down with the end state carried over).
"""

from ._attractors import FAILED as FAILED
from ._attractors import UNSETTLED as UNSETTLED
from ._attractors import basins as basins
from ._features import WHIRLS as WHIRLS
from ._features import attractor_name as attractor_name
from ._starts import disc_displacement_grid as disc_displacement_grid
from ._starts import random_disturbances as random_disturbances
from ._sweep import basin_fractions as basin_fractions
from ._sweep import feature_distance as feature_distance
from ._sweep import hysteresis as hysteresis
from ._sweep import hysteresis_labels as hysteresis_labels
from ._sweep import match_attractors as match_attractors

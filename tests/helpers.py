"""Shared assertions for the test suite."""

import numpy as np


def assert_significant(actual, desired, digits=6):
    """Assert agreement to `digits` significant digits (within 0.55 units of the last one)."""
    actual, desired = np.asarray(actual, dtype=float), np.asarray(desired, dtype=float)
    unit = 10.0 ** (np.floor(np.log10(np.abs(desired))) - (digits - 1))
    np.testing.assert_array_less(np.abs(actual - desired), 0.55 * unit)

"""Assertions shared by the test files, written so that rounding cannot change their outcome."""

import numpy as np
import scipy.optimize


def assert_spectra_match(actual, desired, *, rtol):
    """Two sets of (complex) eigenvalues agree as sets, to `rtol` of each one's magnitude.

    Each eigenvalue is paired with its nearest partner by an optimal assignment on the
    distance matrix, not by sorting: sorting orders a conjugate pair by real parts that may
    differ in their last bits between two computations, so a CPU's rounding could pair
    `a + jb` with `a − jb`."""
    actual, desired = np.asarray(actual).ravel(), np.asarray(desired).ravel()
    assert actual.shape == desired.shape, (actual.shape, desired.shape)
    distance = np.abs(actual[:, None] - desired[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(distance)
    np.testing.assert_allclose(actual[rows], desired[cols], rtol=rtol)

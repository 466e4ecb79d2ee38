"""What the test files share: parameter sets, and assertions written so that rounding cannot
change their outcome."""

import numpy as np
import scipy.optimize

# A quarter car for the simulation, sweep and identification tests [kg, N/m, N·s/m].
QUARTER_CAR = dict(m_s=320.0, m_u=40.0, k_s=20000.0, b_s=1500.0, k_t=180000.0, b_t=50.0)
# Another, for the model and modal tests (a passenger car's corner, as in the literature).
QUARTER_CAR_CORNER = dict(m_s=317.5, m_u=45.4, k_s=22e3, b_s=1.4e3, k_t=192e3, b_t=60.0)
# A full car with every corner different (no symmetry to hide a mixed-up corner), for the
# model and modal tests.
FULL_CAR_ASYMMETRIC = dict(
    m_s=1450.0,
    I_xx=520.0,
    I_yy=2300.0,
    m_u=[38.0, 39.0, 34.0, 35.0],
    k_s=[32e3, 31e3, 27e3, 28e3],
    b_s=[2600.0, 2500.0, 2200.0, 2300.0],
    k_t=[210e3, 205e3, 200e3, 198e3],
    b_t=[80.0, 90.0, 70.0, 75.0],
    a=1.15,
    b=1.55,
    t_f=1.58,
    t_r=1.54,
)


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

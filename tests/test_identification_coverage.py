"""A small version of `experiments/identification_coverage.py`: synthetic 7-DOF runs from the
experiment's numpy/scipy generator (not `bgjax.simulate`), each meeting the road at rest off
equilibrium, fitted with the defaults. The suite fails when the estimates or the coverage of
the 95 % intervals collapse (as they do with the initial state assumed, or with classical
intervals on coloured noise)."""

import numpy as np
import pytest

from experiments import identification_coverage as study

SEEDS = range(100, 106)  # not the experiment's own seeds


@pytest.fixture(scope="module")
def summary():
    fits = study.study(SEEDS, duration=10.0, rate=100.0)
    return study.summarise(fits)


def test_white_noise_estimates_and_coverage(summary):
    white = summary["white"]
    assert white["converged"] == len(SEEDS)
    assert white["max_error"] < 0.02, white
    # 48 intervals at a nominal 95 %: below 80 % is a collapse (p < 0.001 for a true 95 %).
    assert white["coverage"] >= 0.8, white


def test_coloured_noise_and_a_gain_error_keep_robust_coverage(summary):
    coloured = summary["coloured"]
    assert coloured["converged"] == len(SEEDS)
    assert coloured["coverage"] >= 0.75, coloured
    # The white-residual intervals are the ones that collapse here.
    assert coloured["coverage_classical"] < coloured["coverage"] - 0.2, coloured
    assert np.isfinite(coloured["max_abs_z"])

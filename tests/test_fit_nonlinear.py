"""Identification of the nonlinear-geometry half car: the swing axle's link lengths and its
chassis anchors from a kerb strike that swings the arms through large angles.

The records are simulated here from known parameters; the fit starts from geometry 5–15 %
away (anchors several centimetres off) and must recover the truth: exactly (to the
simulation's tolerance) from clean data, and inside honest intervals from noisy data. Trial
points the optimiser tries on the way may be invalid (a non-positive length, a pose that
cannot assemble); they must count as failed evaluations, not stop the fit."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import bgjax

AXLE = dict(r1=0.25, r2=0.20, r4=0.40)
ANCHORS = dict(L=(0.52, 0.36), E=(0.21, -0.04))
PARAMETERS = dict(
    m=620.0, J=260.0, m_1=42.0, m_2=38.0, k_1=31000.0, k_2=29000.0, b_1=2100.0, b_2=1900.0,
    k_p1=210000.0, k_p2=190000.0, b_p1=120.0, b_p2=80.0,
)  # fmt: skip
CHANNELS = ("sprung_acceleration_1", "sprung_acceleration_2", "suspension_deflection_1",
            "suspension_deflection_2")  # fmt: skip
FREE = {"geometry.r1": (0.2, 0.3), "geometry.r4": (0.33, 0.47), "L": (0.3, 0.6),
        "E": (-0.1, 0.3)}  # fmt: skip
TRUTH = np.array([AXLE["r1"], AXLE["r4"], *ANCHORS["L"], *ANCHORS["E"]])
START = np.array([0.23, 0.43, 0.48, 0.40, 0.18, -0.01])
# The same options for both fits: the second reuses the first one's compiled functions. The
# kerb strikes start at rest on a flat road: static equilibrium is the known initial state.
OPTIONS = dict(
    rtol=1e-8, atol=1e-10, simulate_options=dict(rtol=1e-8, atol=1e-10), initial_state="equilibrium"
)


@pytest.fixture(scope="module")
def kerb_strike():
    """An 80 mm kerb under the right wheel at 5 m/s, 0.8 s at 250 Hz: the right arm swings
    by about 12°, far outside the linear model's range."""
    profile = bgjax.kerb(0.08, ramp_length=0.05, start=1.0, road_length=4.0, spacing=0.02,
                         tracks="right")  # fmt: skip
    road = bgjax.wheel_inputs(profile, 5.0, layout="roll_half_car")
    truth = bgjax.NonlinearHalfCar(bgjax.SwingAxle(**AXLE), **ANCHORS, **PARAMETERS)
    clean = np.asarray(bgjax.simulate(truth, road, outputs=CHANNELS).outputs)
    start = eqx.tree_at(
        lambda c: (c.geometry.r1, c.geometry.r4, c.L, c.E), truth,
        (jnp.asarray(START[0]), jnp.asarray(START[1]), jnp.asarray(START[2:4]),
         jnp.asarray(START[4:6])),
    )  # fmt: skip
    return truth, road, clean, start


def _run(road, measured):
    units = tuple("m" if c.startswith("suspension") else "m/s^2" for c in CHANNELS)
    return bgjax.RideRun(road, jnp.asarray(measured), CHANNELS, units)


def test_the_kerb_strike_is_a_large_stroke(kerb_strike):
    truth, road, _, _ = kerb_strike
    states = np.asarray(bgjax.simulate(truth, road).states)
    beta5 = [float(truth.pose(jnp.asarray(q), 1).beta5) for q in states[:, :4]]
    assert np.ptp(beta5) > np.deg2rad(8.0)


def test_link_lengths_and_anchors_from_a_clean_record(kerb_strike):
    _, road, clean, start = kerb_strike
    result = bgjax.fit(start, _run(road, clean), free=FREE, **OPTIONS)
    assert result.labels == ("geometry.r1", "geometry.r4", "L[0]", "L[1]", "E[0]", "E[1]")
    assert result.converged, result.reason
    # Lengths to 0.1 %, anchor coordinates to 0.5 mm: the data determine all six.
    np.testing.assert_allclose(result.estimate[:2], TRUTH[:2], rtol=1e-3)
    np.testing.assert_allclose(result.estimate[2:], TRUTH[2:], atol=5e-4)
    assert not result.unidentifiable


def test_noisy_record_gives_honest_intervals(kerb_strike):
    _, road, clean, start = kerb_strike
    rng = np.random.default_rng(0)
    measured = clean + 0.02 * clean.std(axis=0) * rng.normal(size=clean.shape)
    result = bgjax.fit(start, _run(road, measured), free=FREE, **OPTIONS)
    assert result.converged, result.reason
    assert np.all(np.isfinite(result.std)) and np.all(result.std > 0)
    # Within three standard errors of the truth (a fixed seed: deterministic), and the lengths
    # within 3 %.
    z = np.abs(result.estimate - TRUTH) / result.std
    assert np.all(z < 3.0), dict(zip(result.labels, z))
    np.testing.assert_allclose(result.estimate[:2], TRUTH[:2], rtol=0.03)
    # The start was farther from the truth than the fit, in every parameter's own units.
    assert np.all(np.abs(result.estimate - TRUTH) < np.abs(START - TRUTH))


def test_a_start_whose_springs_cannot_carry_the_body_is_a_clear_error(kerb_strike):
    _, road, clean, start = kerb_strike
    # Inside the bounds, but with E and L at one height the damper mount D (E + r1 along the
    # horizontal arm) is level with L: the spring-damper axis is horizontal at the static pose.
    with pytest.raises(ValueError, match="cannot carry the body"):
        bgjax.fit(
            start,
            _run(road, clean),
            free=FREE,
            starts=[{"L": (0.52, 0.29), "E": (0.21, 0.29)}],
            **OPTIONS,
        )


def test_a_record_shorter_than_the_default_warm_up_says_what_to_do(kerb_strike):
    """An unknown initial state (the default) costs the nonlinear-geometry half car the
    slowest mode's decay time at the start of each run; a 0.8 s kerb strike is shorter."""
    _, road, clean, start = kerb_strike
    options = {k: v for k, v in OPTIONS.items() if k != "initial_state"}
    with pytest.raises(ValueError, match="initial_state='equilibrium'.*shorter warmup"):
        bgjax.fit(start, _run(road, clean), free=FREE, **options)
    with pytest.raises(ValueError, match="leaves 0 of its 201 samples"):
        bgjax.fit(start, _run(road, clean), free=FREE, warmup=1.0, **options)

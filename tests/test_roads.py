"""Road inputs against independent numpy/scipy references.

ISO 8608 (2016) values used: n0 = 0.1 cycles/m, waviness w = 2, class geometric means
G_d(n0) = 16, 64, 256, 1024, 4096, 16384, 65536, 262144 × 1e-6 m³ for classes A to H.
"""

import hashlib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal

from bgjax._roads import (
    ExponentialCoherence,
    IdenticalTracks,
    IndependentTracks,
    RoadProfile,
    bump,
    cosine_bump,
    iso8608_displacement_psd,
    iso8608_profile,
    iso8608_roughness,
    kerb,
    load_profile,
    pothole,
    sine_sweep,
    sine_sweep_in_time,
    wheel_inputs,
)

PROFILE_1 = (
    Path(__file__).resolve().parents[2]
    / "shared"
    / "data"
    / "road-profiles"
    / "sorel-iri-profile1"
    / "profile_1.txt"
)

# ---------------------------------------------------------------------------------------------
# ISO 8608


def test_iso8608_class_values_and_errors():
    published = {
        "A": 16e-6,
        "B": 64e-6,
        "C": 256e-6,
        "D": 1024e-6,
        "E": 4096e-6,
        "F": 16384e-6,
        "G": 65536e-6,
        "H": 262144e-6,
    }
    for letter, value in published.items():
        assert iso8608_roughness(letter) == pytest.approx(value, rel=1e-12)
    n = np.array([0.05, 0.1, 1.0])
    np.testing.assert_allclose(
        np.asarray(iso8608_displacement_psd(n, 256e-6)), 256e-6 * (n / 0.1) ** -2.0
    )
    key = jax.random.key(0)
    with pytest.raises(ValueError, match="road class 'Z'"):
        iso8608_profile(key, length=10.0, spacing=0.1, road_class="Z")
    with pytest.raises(ValueError, match="roughness"):
        iso8608_profile(key, length=10.0, spacing=0.1, roughness=-1e-6)
    with pytest.raises(ValueError, match="roughness"):
        iso8608_profile(key, length=10.0, spacing=0.1, roughness=0.0)
    with pytest.raises(ValueError, match="exactly one"):
        iso8608_profile(key, length=10.0, spacing=0.1, road_class="A", roughness=1e-6)
    with pytest.raises(ValueError, match="exactly one"):
        iso8608_profile(key, length=10.0, spacing=0.1)
    with pytest.raises(ValueError, match="band"):
        iso8608_profile(key, length=10.0, spacing=0.1, road_class="A", max_spatial_frequency=6.0)
    with pytest.raises(ValueError, match="tracks"):
        iso8608_profile(key, length=10.0, spacing=0.1, road_class="A", tracks="identical")


# One batch of long two-track roads, generated once and shared by the statistical tests.
SPACING = 0.05
LENGTH = 2000.0
BAND = (0.02, 4.0)
N_SEEDS = 16
COHERENCE = ExponentialCoherence(track_width=1.6, decay=2.0)


@pytest.fixture(scope="module")
def random_roads():
    keys = jax.random.split(jax.random.key(42), N_SEEDS)

    def make(key):
        road = iso8608_profile(
            key,
            length=LENGTH,
            spacing=SPACING,
            road_class="C",
            min_spatial_frequency=BAND[0],
            max_spatial_frequency=BAND[1],
            tracks=COHERENCE,
        )
        return road.elevation

    return np.asarray(jax.vmap(make)(keys))  # (seeds, points, 2)


def _welch_average(x, y=None):
    """Welch (cross-)spectra averaged over seeds; Hann, 100 m segments, 50 % overlap."""
    kwargs = dict(fs=1 / SPACING, nperseg=2000)
    if y is None:
        n, p = scipy.signal.welch(x, axis=-1, **kwargs)
    else:
        n, p = scipy.signal.csd(x, y, axis=-1, **kwargs)
    return n, p.mean(axis=0)


def test_iso8608_psd_matches_formula(random_roads):
    roughness = iso8608_roughness("C")
    for track in (0, 1):
        n, psd = _welch_average(random_roads[:, :, track])
        inside = (n >= 0.05) & (n <= 3.0)
        ratio = psd[inside] / (roughness * (n[inside] / 0.1) ** -2)
        # 16 seeds × 39 half-overlapping segments, and each 0.01 cycles/m bin pools about 20
        # harmonics: a few per cent of scatter per bin, so every bin within 15 % (> 4σ) and
        # the median over bins within 2 %. A wrong class, waviness or factor 2 fails.
        assert np.all(np.abs(ratio - 1) < 0.15), (track, ratio.min(), ratio.max())
        assert abs(np.median(ratio) - 1) < 0.02, (track, np.median(ratio))
        # outside the band nothing but window leakage
        above = n > 5.0
        assert np.all(psd[above] < 1e-3 * roughness * (BAND[1] / 0.1) ** -2)


def test_iso8608_variance_is_the_band_integral(random_roads):
    roughness = iso8608_roughness("C")
    n_min, n_max = BAND
    integral = roughness * 0.1**2 * (1 / n_min - 1 / n_max)  # ∫ G0 (n/n0)^-2 dn
    # the synthesis sums G(n_k)·Δn on the harmonics n_k = k/(N·dx); that Riemann sum differs
    # from the integral by about the end-point terms, G(n_min)·Δn/2, i.e. Δn/(2·n_min) relative
    frequency_step = 1 / (random_roads.shape[1] * SPACING)
    tolerance = frequency_step / n_min
    left_variance = random_roads[:, :, 0].var(axis=1)
    # random phases, deterministic amplitudes: every realisation has the same variance
    np.testing.assert_allclose(left_variance, integral, rtol=tolerance)
    # the correlated right track has it in expectation only
    np.testing.assert_allclose(random_roads[:, :, 1].var(axis=1).mean(), integral, rtol=0.1)


def test_exponential_coherence(random_roads):
    left, right = random_roads[:, :, 0], random_roads[:, :, 1]
    n, pxx = _welch_average(left)
    _, pyy = _welch_average(right)
    _, pxy = _welch_average(left, right)
    squared_coherence = np.abs(pxy) ** 2 / (pxx * pyy)
    inside = (n >= 0.05) & (n <= 2.0)
    expected = np.exp(-2.0 * 1.6 * n[inside]) ** 2  # γ² of γ = exp(-ρ·n·track)
    # pooled over 16 seeds × 39 segments the estimator scatters by about 0.01 per bin with a
    # bias below 0.005 (≈ (1 - γ²)²/averages): 0.06 per bin (> 4σ), 0.01 on the mean
    np.testing.assert_allclose(squared_coherence[inside], expected, atol=0.06)
    assert abs(np.mean(squared_coherence[inside] - expected)) < 0.01
    # scipy.signal.coherence on a single realisation agrees loosely (fewer averages)
    _, single = scipy.signal.coherence(left[0], right[0], fs=1 / SPACING, nperseg=2000)
    n_single = np.fft.rfftfreq(2000, SPACING)
    band = (n_single >= 0.05) & (n_single <= 0.3)
    np.testing.assert_allclose(
        single[band].mean(), np.mean(np.exp(-3.2 * n_single[band]) ** 2), atol=0.1
    )


def test_identical_and_independent_tracks():
    keys = jax.random.split(jax.random.key(3), 4)

    def make(key, tracks):
        return iso8608_profile(key, length=400.0, spacing=0.05, road_class="B", tracks=tracks)

    identical = make(keys[0], IdenticalTracks())
    np.testing.assert_array_equal(
        np.asarray(identical.elevation[:, 0]), np.asarray(identical.elevation[:, 1])
    )
    independent = np.stack([np.asarray(make(k, IndependentTracks()).elevation) for k in keys])
    n, pxx = scipy.signal.welch(independent[..., 0], fs=20.0, nperseg=2000)
    _, pyy = scipy.signal.welch(independent[..., 1], fs=20.0, nperseg=2000)
    _, pxy = scipy.signal.csd(independent[..., 0], independent[..., 1], fs=20.0, nperseg=2000)
    coherence = np.abs(pxy.mean(0)) ** 2 / (pxx.mean(0) * pyy.mean(0))
    inside = (n >= 0.05) & (n <= 2.5)
    # 4 seeds × 7 segments: the zero-coherence estimate has mean ≈ 1/28 and a long tail
    assert np.mean(coherence[inside]) < 0.07
    assert np.max(coherence[inside]) < 0.4
    # one track when `tracks` is None; same key, same road
    single = make(keys[1], None)
    assert single.n_tracks == 1
    np.testing.assert_array_equal(
        np.asarray(single.elevation), np.asarray(make(keys[1], None).elevation)
    )


def test_iso8608_gradient_with_respect_to_roughness():
    key = jax.random.key(7)

    def variance(roughness):
        road = iso8608_profile(key, length=50.0, spacing=0.1, roughness=roughness)
        return jnp.var(road.elevation)

    roughness = 256e-6
    gradient = jax.grad(variance)(roughness)
    step = 1e-8
    finite_difference = (variance(roughness + step) - variance(roughness - step)) / (2 * step)
    np.testing.assert_allclose(float(gradient), float(finite_difference), rtol=1e-6)
    # the profile scales with sqrt(roughness), its variance linearly
    np.testing.assert_allclose(float(gradient), float(variance(roughness)) / roughness, rtol=1e-9)


# ---------------------------------------------------------------------------------------------
# Discrete events


def test_event_shapes_against_formulas():
    spacing = 0.01
    x = spacing * np.arange(301)  # road_length 3 m

    half_sine = bump(0.05, 0.5, start=1.0, road_length=3.0, spacing=spacing)
    s = x - 1.0
    expected = np.where((s >= 0) & (s <= 0.5), 0.05 * np.sin(np.pi * s / 0.5), 0.0)
    np.testing.assert_allclose(np.asarray(half_sine.elevation[:, 0]), expected, atol=1e-15)
    np.testing.assert_allclose(np.asarray(half_sine.event_distances), [1.0, 1.5])
    assert half_sine.n_tracks == 1

    trapezoid = bump(
        0.04,
        0.8,
        shape="trapezoid",
        ramp_length=0.2,
        start=1.0,
        road_length=3.0,
        spacing=spacing,
        tracks="right",
    )
    expected = 0.04 * np.interp(x, [1.0, 1.2, 1.6, 1.8], [0.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(np.asarray(trapezoid.elevation[:, 1]), expected, atol=1e-14)
    np.testing.assert_array_equal(np.asarray(trapezoid.elevation[:, 0]), 0.0)
    np.testing.assert_allclose(np.asarray(trapezoid.event_distances), [1.0, 1.2, 1.6, 1.8])

    hole = pothole(0.06, 0.4, ramp_length=0.1, start=1.0, road_length=3.0, spacing=spacing)
    expected = -0.06 * np.interp(x, [1.0, 1.1, 1.3, 1.4], [0.0, 1.0, 1.0, 0.0])
    np.testing.assert_allclose(np.asarray(hole.elevation[:, 0]), expected, atol=1e-14)
    np.testing.assert_array_equal(np.asarray(hole.elevation[:, 1]), 0.0)  # left track default

    step = kerb(0.12, ramp_length=0.05, start=1.0, road_length=3.0, spacing=spacing)
    expected = 0.12 * np.clip((x - 1.0) / 0.05, 0, 1)
    np.testing.assert_allclose(np.asarray(step.elevation[:, 0]), expected, atol=1e-14)
    np.testing.assert_allclose(np.asarray(step.event_distances), [1.0, 1.05])
    ideal = kerb(0.12, start=1.0, road_length=3.0, spacing=spacing)
    np.testing.assert_allclose(np.asarray(ideal.event_distances), [1.0, 1.01])

    cosine = cosine_bump(0.03, 0.6, start=1.0, road_length=3.0, spacing=spacing)
    s = x - 1.0
    expected = np.where((s >= 0) & (s <= 0.6), 0.015 * (1 - np.cos(2 * np.pi * s / 0.6)), 0.0)
    np.testing.assert_allclose(np.asarray(cosine.elevation[:, 0]), expected, atol=1e-15)

    # default road: lead-out as long as the lead-in
    default = bump(0.05, 0.5, start=2.0, spacing=0.05)
    np.testing.assert_allclose(float(default.length), 4.5)


def test_sine_sweep_in_time_seen_by_a_wheel():
    speed, duration, f0, f1, amplitude = 15.0, 4.0, 0.5, 12.0, 0.01
    for law in ("linear", "logarithmic"):
        road = sine_sweep_in_time(
            amplitude, f0, f1, speed=speed, duration=duration, law=law, start=3.0, spacing=0.01
        )
        inputs = wheel_inputs(road, speed, layout="quarter_car")
        tau = np.asarray(inputs.ts) - 3.0 / speed
        inside = (tau >= 0) & (tau <= duration)
        if law == "linear":
            phase = 2 * np.pi * (f0 * tau + 0.5 * (f1 - f0) * tau**2 / duration)
        else:
            rate = np.log(f1 / f0) / duration
            phase = 2 * np.pi * f0 * (np.exp(rate * tau) - 1) / rate
        expected = amplitude * np.sin(phase)
        np.testing.assert_allclose(
            np.asarray(inputs.elevation[inside, 0]), expected[inside], atol=1e-9
        )
        np.testing.assert_allclose(
            np.asarray(inputs.jump_ts), [3.0 / speed, 3.0 / speed + duration], rtol=1e-12
        )
    spatial = sine_sweep(0.01, 0.2, 2.0, sweep_length=20.0, start=1.0, spacing=0.02)
    x = np.asarray(spatial.distance) - 1.0
    s = np.clip(x, 0, 20.0)
    expected = 0.01 * np.sin(2 * np.pi * (0.2 * s + 0.5 * 1.8 * s**2 / 20.0))
    np.testing.assert_allclose(np.asarray(spatial.elevation[:, 0]), expected, atol=1e-12)


def test_event_errors():
    with pytest.raises(ValueError, match="length"):
        bump(0.05, -0.5)
    with pytest.raises(ValueError, match="ramp_length"):
        bump(0.05, 0.5, shape="trapezoid", ramp_length=0.3)
    with pytest.raises(ValueError, match="shape"):
        bump(0.05, 0.5, shape="square")
    with pytest.raises(ValueError, match="depth"):
        pothole(-0.05, 0.5)
    with pytest.raises(ValueError, match="tracks"):
        kerb(0.1, tracks="middle")
    with pytest.raises(ValueError, match="road_length"):
        bump(0.05, 0.5, start=1.0, road_length=1.2)
    with pytest.raises(ValueError, match="law"):
        sine_sweep(0.01, 0.1, 1.0, sweep_length=10.0, law="cubic")


# ---------------------------------------------------------------------------------------------
# RoadProfile and wheel inputs


def _two_track_road():
    rng = np.random.default_rng(5)
    elevation = np.cumsum(rng.normal(scale=1e-3, size=(601, 2)), axis=0)
    return RoadProfile(start_distance=12.0, spacing=0.05, elevation=elevation), elevation


def test_full_car_wheel_inputs_against_numpy():
    road, elevation = _two_track_road()
    distance = 12.0 + 0.05 * np.arange(601)
    speed, wheelbase = 12.5, 2.63  # rear axle not on the grid
    inputs = wheel_inputs(road, speed, wheelbase=wheelbase)
    assert inputs.wheel_names == ("front_left", "front_right", "rear_left", "rear_right")

    dt = 0.05 / speed
    t = dt * np.arange(601)
    front = 12.0 + speed * t
    expected = np.stack(
        [
            np.interp(front, distance, elevation[:, 0]),
            np.interp(front, distance, elevation[:, 1]),
            np.interp(front - wheelbase, distance, elevation[:, 0]),
            np.interp(front - wheelbase, distance, elevation[:, 1]),
        ],
        axis=1,
    )
    np.testing.assert_allclose(np.asarray(inputs.ts), t, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(inputs.elevation), expected, atol=1e-14)
    # front wheels on the grid: the samples are the road itself
    np.testing.assert_allclose(np.asarray(inputs.elevation[:, :2]), elevation, atol=1e-14)
    rate = np.diff(expected, axis=0) / dt
    np.testing.assert_allclose(
        np.asarray(inputs.elevation_rate), np.vstack([rate, rate[-1:]]), rtol=1e-9, atol=1e-12
    )

    # the diffrax interpolation: z0 and ż0 at arbitrary times inside the record
    path = inputs.interpolation()
    rng = np.random.default_rng(6)
    for query in rng.uniform(t[0], t[-1], size=5):
        value = np.asarray(path.evaluate(query))
        np.testing.assert_allclose(
            value, [np.interp(query, t, expected[:, w]) for w in range(4)], atol=1e-14
        )
        k = int(np.searchsorted(t, query)) - 1
        np.testing.assert_allclose(np.asarray(path.derivative(query)), rate[k], rtol=1e-9)


def test_layouts_time_step_and_jump_ts():
    road, elevation = _two_track_road()
    right_left = wheel_inputs(road, 10.0, layout="roll_half_car")
    assert right_left.wheel_names == ("right", "left")
    np.testing.assert_allclose(np.asarray(right_left.elevation), elevation[:, ::-1], atol=1e-14)
    quarter = wheel_inputs(road, 10.0, layout="quarter_car")
    np.testing.assert_allclose(np.asarray(quarter.elevation[:, 0]), elevation[:, 0], atol=1e-14)
    pitch = wheel_inputs(road, 10.0, layout="pitch_half_car", wheelbase=2.5)
    assert pitch.wheel_names == ("front", "rear")

    # an explicit time step: as many samples as fit while the front axle is on the road
    explicit = wheel_inputs(road, 10.0, layout="quarter_car", time_step=0.0013)
    n = int(np.floor(30.0 / (10.0 * 0.0013))) + 1
    assert explicit.ts.shape == (n,)
    distance = 12.0 + 0.05 * np.arange(601)
    np.testing.assert_allclose(
        np.asarray(explicit.elevation[:, 0]),
        np.interp(12.0 + 10.0 * 0.0013 * np.arange(n), distance, elevation[:, 0]),
        atol=1e-14,
    )

    # a one-track bump: every wheel crosses both edges
    hump = bump(0.05, 0.5, start=1.0, road_length=6.0, spacing=0.01)
    inputs = wheel_inputs(hump, 5.0, wheelbase=2.0)
    offsets = np.array([0.0, 0.0, 2.0, 2.0])
    expected = np.sort(((np.array([1.0, 1.5])[:, None] + offsets[None, :]) / 5.0).ravel())
    np.testing.assert_allclose(np.asarray(inputs.jump_ts), expected, rtol=1e-12)
    # on a one-track road left and right see the same input
    np.testing.assert_array_equal(
        np.asarray(inputs.elevation[:, 0]), np.asarray(inputs.elevation[:, 1])
    )


def test_wheel_inputs_vmap_and_no_recompile():
    road, _ = _two_track_road()

    @jax.jit
    @eqx.debug.assert_max_traces(max_traces=1)
    def rear_left(speed):
        return wheel_inputs(road, speed, wheelbase=2.5).elevation[:, 2]

    speeds = jnp.array([8.0, 16.0])
    batched = jax.vmap(rear_left)(speeds)
    for speed, row in zip(speeds, batched):
        np.testing.assert_allclose(
            np.asarray(row), np.asarray(wheel_inputs(road, speed, wheelbase=2.5).elevation[:, 2])
        )
    rear_left(jnp.array(20.0, dtype=float))
    rear_left(jnp.array(25.0, dtype=float))  # a second trace would raise

    # gradient of the inputs with respect to an event's height: linear in it
    def total(height):
        road = bump(height, 0.5, spacing=0.05)
        return wheel_inputs(road, 10.0, layout="quarter_car").elevation.sum()

    gradient = jax.grad(total)(0.05)
    step = 1e-6
    np.testing.assert_allclose(
        float(gradient), float((total(0.05 + step) - total(0.05 - step)) / (2 * step)), rtol=1e-8
    )


def test_profile_and_wheel_input_errors():
    with pytest.raises(ValueError, match="n_tracks"):
        RoadProfile(0.0, 0.1, np.zeros((10, 3)))
    with pytest.raises(ValueError, match="at least 2"):
        RoadProfile(0.0, 0.1, np.zeros((1, 1)))
    with pytest.raises(ValueError, match="spacing"):
        RoadProfile(0.0, -0.1, np.zeros((10, 1)))
    with pytest.raises(ValueError, match="finite"):
        RoadProfile(0.0, 0.1, np.full((10, 1), np.nan))
    road = RoadProfile(0.0, 0.1, np.linspace(0, 1, 11))
    np.testing.assert_allclose(
        np.asarray(road.elevation_at(np.array([-5.0, 0.25, 9.0]))), [[0.0], [0.25], [1.0]]
    )
    with pytest.raises(ValueError, match="layout"):
        wheel_inputs(road, 10.0, layout="bicycle")
    with pytest.raises(ValueError, match="wheelbase"):
        wheel_inputs(road, 10.0, layout="full_car")
    with pytest.raises(ValueError, match="speed"):
        wheel_inputs(road, 0.0, layout="quarter_car")
    with pytest.raises(ValueError, match="n_times"):
        jax.jit(lambda v: wheel_inputs(road, v, layout="quarter_car", time_step=0.01).ts)(10.0)


# ---------------------------------------------------------------------------------------------
# Measured profiles


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_profile_formats_and_resampling(tmp_path):
    rows = [(0.0, 0.001), (0.1, 0.002), (0.2, -0.001), (0.3, 0.0)]
    csv = _write(tmp_path, "p.csv", "distance,elevation\n" + "".join(f"{d},{z}\n" for d, z in rows))
    road = load_profile(csv, header_rows=1)
    np.testing.assert_allclose(np.asarray(road.elevation[:, 0]), [z for _, z in rows])
    np.testing.assert_allclose(float(road.spacing), 0.1)
    spaces = _write(tmp_path, "p.txt", "# comment\n" + "".join(f"{d}  \t{z}\n" for d, z in rows))
    np.testing.assert_allclose(
        np.asarray(load_profile(spaces).elevation[:, 0]), [z for _, z in rows]
    )

    # irregular distances resampled onto a uniform grid by linear interpolation
    rng = np.random.default_rng(8)
    distance = np.cumsum(rng.uniform(0.05, 0.3, size=200))
    elevation = rng.normal(scale=1e-3, size=200)
    text = "".join(f"{float(d)!r} {float(z)!r}\n" for d, z in zip(distance, elevation))
    irregular = _write(tmp_path, "irregular.txt", text)
    resampled = load_profile(irregular, spacing=0.1)
    grid = distance[0] + 0.1 * np.arange(int(np.floor((distance[-1] - distance[0]) / 0.1)) + 1)
    np.testing.assert_allclose(np.asarray(resampled.distance), grid, rtol=1e-12)
    np.testing.assert_allclose(
        np.asarray(resampled.elevation[:, 0]), np.interp(grid, distance, elevation), atol=1e-15
    )
    detrended = load_profile(irregular, spacing=0.1, detrend="linear")
    line = np.polyfit(grid, np.asarray(detrended.elevation[:, 0]), 1)
    np.testing.assert_allclose(line, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("0 0\n0.1 abc\n0.2 0\n", r"bad\.txt: row 2, column 2 \(elevation\): 'abc' is not a"),
        ("0 0\nx 0\n0.2 0\n", r"bad\.txt: row 2, column 1 \(distance\)"),
        ("0 0\n0.1 nan\n0.2 0\n", r"bad\.txt: row 2, column 2 \(elevation\): 'nan' is not finite"),
        ("0 0\n0.1 0\n0.2 inf\n", r"bad\.txt: row 3, column 2 .*not finite"),
        ("0 0\n0.1 0\n0.1 0\n0.3 0\n", r"bad\.txt: row 3, column 1 \(distance\): .*increase"),
        ("0 0\n0.2 0\n0.1 0\n", r"bad\.txt: row 3, column 1 \(distance\)"),
        ("0 0\n", r"bad\.txt: too few rows: 1"),
        ("0 0\n0.1 0 5\n0.2 0\n", r"bad\.txt: row 2: expected 2 columns .* found 3"),
        ("0 0\n0.1\n0.2 0\n", r"bad\.txt: row 2: expected 2 columns .* found 1"),
    ],
)
def test_load_profile_errors_name_file_row_column(tmp_path, text, message):
    path = _write(tmp_path, "bad.txt", text)
    before = (path.read_bytes(), path.stat().st_mtime_ns)
    with pytest.raises(ValueError, match=message):
        load_profile(path)
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before


def test_load_the_measured_profile():
    if not PROFILE_1.exists():
        pytest.skip(f"shared profile not found at {PROFILE_1}")
    digest = hashlib.sha256(PROFILE_1.read_bytes()).hexdigest()
    data = np.loadtxt(PROFILE_1)
    road = load_profile(PROFILE_1)
    assert road.n_points == 2177
    np.testing.assert_allclose(float(road.spacing), 0.25)
    np.testing.assert_allclose(float(road.start_distance), 478.0)
    np.testing.assert_allclose(np.asarray(road.distance), data[:, 0], rtol=1e-14)
    np.testing.assert_allclose(np.asarray(road.elevation[:, 0]), data[:, 1], rtol=1e-14)
    assert hashlib.sha256(PROFILE_1.read_bytes()).hexdigest() == digest

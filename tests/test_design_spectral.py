"""Design on exact metrics: stationary roads evaluated spectrally (against long time-domain
runs, within their statistical error), the physical limits (against hand formulas and numpy
eigenvalues, active as constraints), and infeasible limits reported with their best
achievable value (against a grid search)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import bgjax
from bgjax._design import DesignProblem, design, pareto_front
from bgjax._design._physical import physical_metrics

G = bgjax.STANDARD_GRAVITY
SPEEDS = [10.0, 20.0, 30.0]
# The structure of `bgjax design`'s defaults (quarter car, k_s and b_s free, two stationary
# roads with independent tracks, three speeds, both ride limits, both physical limits, 200
# steps): the designs below share one compilation of the optimiser step.
FREE = ["k_s", "b_s"]
LIMITS = {"working_space_rms": 0.015, "tyre_load_ratio": 0.3}


@eqx.filter_jit
def _batch_metrics(problem, theta):
    return problem.batch_metrics(theta)


def _roads(*classes):
    return [bgjax.ISO8608Road(c, tracks=bgjax.IndependentTracks()) for c in classes]


@pytest.fixture(scope="module")
def designed():
    """The design `bgjax design` makes with its defaults, as a library call."""
    car = bgjax.example_quarter_car()
    return design(car, _roads("B", "C"), SPEEDS, free=FREE, limits=LIMITS, steps=200)


# A tyre-load ratio of 0.2 on class C at 30 m/s is out of reach of any spring and damper.
INFEASIBLE = {"working_space_rms": 0.015, "tyre_load_ratio": 0.2}


@pytest.fixture(scope="module")
def infeasible(designed):
    """The design of `designed`'s problem structure with an out-of-reach limit (the same
    compiled step)."""
    car = bgjax.example_quarter_car()
    return design(car, _roads("B", "C"), SPEEDS, free=FREE, limits=INFEASIBLE, steps=200)


def test_spectral_objective_agrees_with_long_time_domain_runs_and_the_design_improves(designed):
    car = bgjax.example_quarter_car()
    spectral = DesignProblem(car, _roads("C"), [20.0], free=FREE)
    # Eight independent 400 m realisations (20 s each at 20 m/s), simulated.
    road = bgjax.ISO8608Road("C", tracks=bgjax.IndependentTracks())
    profiles = [road.profile(jax.random.key(i), length=400.0, spacing=0.05) for i in range(8)]
    simulated = DesignProblem(car, profiles, [20.0], free=FREE)
    theta = spectral.theta_start
    exact, _ = _batch_metrics(spectral, theta)
    runs, ok = _batch_metrics(simulated, theta)
    assert bool(np.all(ok))
    for name in ("comfort_wk", "working_space_rms", "tyre_load_ratio"):
        x = np.asarray(runs[name])[:, 0]
        mean, se = x.mean(), x.std(ddof=1) / np.sqrt(x.size)
        value = float(exact[name][0, 0])
        # within 3.5 standard errors, plus 1 % for the profiles' linear interpolation
        assert abs(mean - value) < 3.5 * se + 0.01 * value, (name, mean, se, value)
    # The spectrally designed car rides better on the very same simulated roads.
    after, _ = _batch_metrics(simulated, simulated.space.to_theta(jnp.asarray(designed.parameters)))
    before = np.asarray(runs["comfort_wk"])[:, 0]
    assert np.all(np.asarray(after["comfort_wk"])[:, 0] < 0.97 * before)


def test_physical_metrics_against_hand_formulas_and_numpy():
    car = bgjax.example_quarter_car()
    metrics = eqx.filter_jit(physical_metrics)
    m = {k: float(v) for k, v in metrics(car).items()}
    np.testing.assert_allclose(m["static_sag"], 320.0 * G / 20000.0, rtol=1e-12)
    M = np.diag([320.0, 40.0])
    K = np.array([[20000.0, -20000.0], [-20000.0, 200000.0]])
    body = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)[0]) / (2 * np.pi)
    np.testing.assert_allclose(m["body_bounce_frequency"], body, rtol=1e-10)
    # Full car: each corner sags by its share of the sprung weight over its spring.
    full = bgjax.example_full_car()
    m = {k: float(v) for k, v in metrics(full).items()}
    tyre = np.asarray(bgjax.static_tyre_loads(full))
    corner = tyre - np.asarray(full.m_u) * G
    for i, c in enumerate(bgjax.CORNERS):
        np.testing.assert_allclose(m[f"static_sag_{c}"], corner[i] / float(full.k_s[i]), rtol=1e-9)
    assert 1.0 < m["body_bounce_frequency"] < 2.0


def test_physical_limits_are_active_constraints_not_clipping(designed):
    # Comfort alone softens the spring: the sag limit stops it, at the limit (the spring is
    # unbounded, moved in log space: nothing clips it).
    result = designed
    assert result.satisfied and result.comfort < 0.95 * result.start_comfort
    sag = result.constraints["static_sag"]
    assert sag["limit"] == 0.2 and 0.995 * 0.2 < sag["worst"] <= 0.2 * 1.001
    np.testing.assert_allclose(result.parameters[0], 320.0 * G / sag["worst"], rtol=1e-9)
    assert result.best_achievable is None and result.infeasible == ()
    f = result.vehicle_metrics["body_bounce_frequency"]
    assert result.constraints["body_bounce_frequency"]["worst"] == f and 1.0 <= f <= 2.0
    assert result.constraints["body_bounce_frequency"]["limit"] == [1.0, 2.0]
    # Every run within the ride limits, at the spectral values of the designed car.
    exact = [
        bgjax.spectral_ride_metrics(
            result.vehicle, v, road_class=c, tracks=bgjax.IndependentTracks()
        )
        for c in "BC"
        for v in SPEEDS
    ]
    worst = max(float(m["working_space_rms"]) for m in exact)
    np.testing.assert_allclose(result.constraints["working_space_rms"]["worst"], worst, rtol=1e-9)
    assert worst <= 0.015 * 1.001
    car = bgjax.example_quarter_car()
    with pytest.raises(ValueError, match="unknown physical limit 'sag'"):
        DesignProblem(car, _roads("C"), SPEEDS, free=FREE, physical_limits={"sag": 0.1})
    with pytest.raises(ValueError, match="0 < lo < hi"):
        DesignProblem(car, _roads("C"), SPEEDS, free=FREE,
                      physical_limits={"body_bounce_frequency": (2.0, 1.0)})  # fmt: skip


def test_an_infeasible_limit_is_reported_with_its_best_achievable_value(infeasible):
    car, result = bgjax.example_quarter_car(), infeasible
    assert not result.satisfied
    assert result.infeasible == ("tyre_load_ratio",)
    best = result.best_achievable["tyre_load_ratio"]
    assert result.n_traces == 0 and best["limit"] == 0.2 and not best["achievable"]
    assert set(best["parameters"]) == {"k_s", "b_s"}
    # A grid over the spring and damper (within the sag limit) finds the same minimum of the
    # worst run (class C at 30 m/s) to the grid's resolution, and no lower one.
    k = np.geomspace(320.0 * G / 0.2, 60000.0, 41)
    b = np.geomspace(300.0, 8000.0, 61)
    kk, bb = (x.ravel() for x in np.meshgrid(k, b, indexing="ij"))

    @jax.jit
    @jax.vmap
    def worst(k_s, b_s):
        c = eqx.tree_at(lambda q: (q.k_s, q.b_s), car, (k_s, b_s))
        return bgjax.spectral_ride_metrics(
            c, 30.0, road_class="C", tracks=bgjax.IndependentTracks()
        )["tyre_load_ratio"]

    grid = float(np.min(np.asarray(worst(jnp.asarray(kk), jnp.asarray(bb)))))
    assert grid * (1 - 0.002) < best["best"] < grid * 1.01
    for key in ("working_space_rms", "static_sag", "body_bounce_frequency"):
        assert result.best_achievable[key]["achievable"], key
    text = result.format_table()
    assert "infeasible: tyre_load_ratio" in text and "NO: infeasible" in text
    assert result.record()["infeasible"] == ["tyre_load_ratio"]


def test_a_pareto_front_that_violates_a_limit_reports_its_best_achievable_value(infeasible):
    car = bgjax.example_quarter_car()
    # Four weights: as many designs as `infeasible`'s best-achievable run (one per limit), so
    # the compiled step is that run's.
    weights = [0.0, 1 / 3, 2 / 3, 1.0]
    front = pareto_front(
        car, _roads("B", "C"), SPEEDS, free=FREE, limits=INFEASIBLE, weights=weights, steps=200
    )
    assert front.n_traces == 0
    assert not front.satisfied.any()
    assert front.infeasible == ("tyre_load_ratio",)
    single = infeasible
    assert set(front.best_achievable) == set(single.best_achievable)
    for key, best in front.best_achievable.items():  # the same analysis as design's
        np.testing.assert_allclose(best["best"], single.best_achievable[key]["best"], rtol=1e-9)
    # No front member does better on the infeasible limit than its best achievable value.
    best = front.best_achievable["tyre_load_ratio"]["best"]
    assert np.all(front.worst["tyre_load_ratio"] >= best * (1 - 1e-6))
    assert "infeasible: tyre_load_ratio" in front.format_table()
    assert front.record()["best_achievable"]["tyre_load_ratio"]["achievable"] is False
    assert front.record()["infeasible"] == ["tyre_load_ratio"]
    unanalysed = pareto_front(car, _roads("B", "C"), SPEEDS, free=FREE, limits=INFEASIBLE,
                              weights=weights, steps=200, best_achievable=False)  # fmt: skip
    assert unanalysed.best_achievable is None and unanalysed.infeasible == ()
    assert "best achievable" not in unanalysed.format_table()


def test_roads_of_other_classes_reuse_the_compiled_design(designed):
    # The same problem structure as `designed` on classes C and D: the class letters are
    # labels, the roughness numbers data.
    car = bgjax.example_quarter_car()
    result = design(car, _roads("C", "D"), SPEEDS, free=FREE, limits=LIMITS, steps=200)
    assert result.n_traces == 0
    assert result.road_labels == ("class C", "class D")


def test_mixed_batches_and_bad_roads():
    car = bgjax.example_quarter_car()
    spectral = bgjax.ISO8608Road("C")
    bump = bgjax.bump(0.05, 0.5, start=5.0, road_length=10.0, spacing=0.05)
    problem = DesignProblem(car, [spectral, bump], [10.0], free=FREE)
    assert problem.road_labels == ("class C", "road_0")
    # only the metrics both routes define: a spectrum has no peaks
    assert "working_space_peak" not in problem.metric_names
    metrics, ok = _batch_metrics(problem, problem.theta_start)
    assert metrics["comfort_wk"].shape == (2, 1) and bool(np.all(ok))
    exact = bgjax.spectral_ride_metrics(car, 10.0, road_class="C")
    np.testing.assert_allclose(metrics["comfort_wk"][0, 0], exact["comfort_wk"], rtol=1e-12)
    with pytest.raises(ValueError, match="names no ride metric"):
        DesignProblem(car, [spectral], [10.0], free=FREE, limits={"working_space_peak": 0.05})
    with pytest.raises(ValueError, match="wheel layout"):
        DesignProblem(bgjax.example_half_car(), [spectral], [10.0], free=["k_1"],
                      layout="pitch_half_car")  # fmt: skip
    with pytest.raises(ValueError, match="exactly one of"):
        bgjax.ISO8608Road()
    with pytest.raises(ValueError, match="band must satisfy"):
        bgjax.ISO8608Road("C", min_spatial_frequency=0.0)

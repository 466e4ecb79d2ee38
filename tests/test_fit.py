"""Identification: parameters recovered from synthetic noisy ride data generated here, honest
intervals, identifiability warnings and clear errors."""

import dataclasses
import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optimistix as optx
import pytest
from helpers import QUARTER_CAR as QC

import bgjax
from bgjax._identify import IdentifiabilityWarning, RideRun, fit


def synthetic_run(vehicle, inputs, channels, noise=0.05, seed=0):
    """Simulated channels plus white sensor noise of `noise` times each channel's std."""
    sim = np.asarray(bgjax.simulate(vehicle, inputs, outputs=channels).outputs)
    rng = np.random.default_rng(seed)
    meas = sim + noise * sim.std(axis=0) * rng.normal(size=sim.shape)
    units = tuple("m" if c.startswith("suspension") else "m/s^2" for c in channels)
    return RideRun(inputs, jnp.asarray(meas), tuple(channels), units, name=f"seed{seed}")


def qc_run(seed=0):
    road = bgjax.iso8608_profile(jax.random.key(1), length=60.0, spacing=0.05, road_class="C")
    inputs = bgjax.wheel_inputs(road, 10.0, layout="quarter_car")
    return synthetic_run(
        bgjax.QuarterCar(**QC), inputs, ("sprung_acceleration", "suspension_deflection"), seed=seed
    )


def test_quarter_car_stiffness_and_damping_are_recovered(tmp_path):
    run = qc_run()
    start = bgjax.QuarterCar(**dict(QC, k_s=14000.0, b_s=2100.0))
    res = fit(start, run, free=["k_s", "b_s"])
    truth = np.array([QC["k_s"], QC["b_s"]])
    assert res.converged, res.reason
    assert res.result is bgjax.RESULTS.successful
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.estimate = truth  # results are immutable
    np.testing.assert_allclose(res.estimate, truth, rtol=0.01)
    assert np.all(np.abs(res.estimate - truth) < 3 * res.std)
    assert res.history[-1] < res.history[0] and len(res.history) == res.n_steps + 1
    np.testing.assert_allclose(res.model.k_s, res.estimate[0])
    np.testing.assert_allclose(np.diag(res.correlation), 1.0)

    # The report: written atomically, the fitted car as a vehicle file, never replaced
    # without force, and a folder left aside by an earlier crash does not block force.
    out = tmp_path / "report"
    bgjax.write_fit_report(out, res, [run], res.simulate([run]), units=bgjax.PARAMETER_UNITS)
    assert bgjax.load_vehicle(out / "vehicle.json").k_s == res.model.k_s
    assert json.loads((out / "result.json").read_text())["result"] == "successful"
    with pytest.raises(FileExistsError, match="force=True"):
        bgjax.write_fit_report(out, res, [run], res.simulate([run]), units={})
    (tmp_path / ".report.old").mkdir()
    bgjax.write_fit_report(out, res, [run], res.simulate([run]), units={}, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".report.old", "report"]


def test_full_car_eight_parameters_from_forty_percent_off():
    """Acceptance: 7-DOF, free k_s and b_s (8 parameters), 5 % sensor noise, starts ±40 %
    away: each within 2 % of truth and the truth inside the 95 % intervals. Exact per-parameter
    95 % intervals cover all eight at once only with probability 0.95⁸ ≈ 0.66, so the joint
    claim is checked with the simultaneous (Bonferroni) 95 % intervals, which cover all eight
    with probability ≥ 0.95; the per-parameter ones must cover at least six of eight."""
    truth = bgjax.FullCar(
        m_s=1200.0, I_xx=420.0, I_yy=1800.0, m_u=[40.0, 40.0, 36.0, 36.0],
        k_s=[30000.0, 28000.0, 25000.0, 26000.0], b_s=[2200.0, 2000.0, 1900.0, 2100.0],
        k_t=200000.0, b_t=60.0, a=1.1, b=1.5, t_f=1.5, t_r=1.48,
    )  # fmt: skip
    road = bgjax.iso8608_profile(
        jax.random.key(2),
        length=100.0,
        spacing=0.05,
        road_class="C",
        tracks=bgjax.IndependentTracks(),
    )
    inputs = bgjax.wheel_inputs(road, 10.0, layout="full_car", wheelbase=2.6)
    channels = ["heave_acceleration", "roll_acceleration", "pitch_acceleration"] + [
        f"suspension_deflection_{c}" for c in bgjax.CORNERS
    ]
    run = synthetic_run(truth, inputs, channels, seed=3)
    sign = np.array([1, -1, 1, -1])
    start = eqx.tree_at(
        lambda c: (c.k_s, c.b_s),
        truth,
        (truth.k_s * (1 + 0.4 * sign), truth.b_s * (1 - 0.4 * sign)),
    )
    res = fit(start, run, free=["k_s", "b_s"])
    want = np.concatenate([np.asarray(truth.k_s), np.asarray(truth.b_s)])
    np.testing.assert_allclose(np.abs(res.start / want - 1), 0.4, rtol=1e-12)
    assert res.converged, res.reason
    np.testing.assert_allclose(res.estimate, want, rtol=0.02)
    lower, upper = res.intervals(0.95, simultaneous=True)
    assert np.all((lower <= want) & (want <= upper)), (res.estimate - want) / res.std
    assert np.sum((res.lower <= want) & (want <= res.upper)) >= 6


def test_half_car_geometry_is_fitted_with_stiffness_and_damping():
    """Acceptance: half car with geometry, free k, b, alpha and l_m/l: within 3 %."""
    p = dict(
        m=620.0,
        J=260.0,
        m_1=42.0,
        m_2=38.0,
        k_1=31000.0,
        k_2=29000.0,
        b_1=2100.0,
        b_2=1900.0,
        k_p1=210000.0,
        k_p2=190000.0,
        b_p1=100.0,
        b_p2=100.0,
        alpha=1.25,
        l=0.42,
        l_m=0.31,
        l_s=0.52,
        l_i=0.21,
    )
    truth = bgjax.HalfCar(**p)
    road = bgjax.iso8608_profile(
        jax.random.key(4),
        length=100.0,
        spacing=0.05,
        road_class="C",
        tracks=bgjax.IndependentTracks(),
    )
    inputs = bgjax.wheel_inputs(road, 10.0, layout="roll_half_car")
    channels = [
        "heave_acceleration",
        "roll_acceleration",
        "suspension_deflection_1",
        "suspension_deflection_2",
    ]
    run = synthetic_run(truth, inputs, channels, seed=5)
    start = bgjax.HalfCar(
        **dict(p, k_1=24000.0, k_2=35000.0, b_1=2600.0, b_2=1500.0, alpha=1.05, l_m=0.25)
    )
    free = {"k_1": None, "k_2": None, "b_1": None, "b_2": None, "alpha": (0.2, 2.9), "l_m": None}
    res = fit(start, run, free=free)
    want = np.array([p[k] for k in free])
    np.testing.assert_allclose(res.estimate, want, rtol=0.03)
    assert not res.unidentifiable


def test_a_combination_the_data_cannot_separate_is_reported():
    # Without the wheel-position accelerations, l and l_m act only through l_m / l.
    p = dict(
        m=620.0,
        J=260.0,
        m_1=42.0,
        m_2=38.0,
        k_1=31000.0,
        k_2=29000.0,
        b_1=2100.0,
        b_2=1900.0,
        k_p1=210000.0,
        k_p2=190000.0,
        b_p1=100.0,
        b_p2=100.0,
        alpha=1.25,
        l=0.42,
        l_m=0.31,
        l_s=0.52,
        l_i=0.21,
    )
    road = bgjax.iso8608_profile(
        jax.random.key(4),
        length=30.0,
        spacing=0.05,
        road_class="C",
        tracks=bgjax.IndependentTracks(),
    )
    inputs = bgjax.wheel_inputs(road, 10.0, layout="roll_half_car")
    run = synthetic_run(bgjax.HalfCar(**p), inputs, ["heave_acceleration", "roll_acceleration"])
    with pytest.warns(IdentifiabilityWarning, match="l_m"):
        res = fit(bgjax.HalfCar(**p), run, free=["l", "l_m"], max_steps=5)
    assert len(res.unidentifiable) == 1
    combo = res.unidentifiable[0]
    assert "l^" in combo and "l_m^" in combo and "-1" in combo
    assert np.all(np.isinf(res.std))


def test_a_minimiser_and_multistart_also_fit():
    run = qc_run(seed=1)
    start = bgjax.QuarterCar(**dict(QC, k_s=16000.0, b_s=1800.0))
    res = fit(start, run, free=["k_s", "b_s"], n_starts=2, key=jax.random.key(7))
    assert res.starts_tried == 2
    np.testing.assert_allclose(res.estimate, [QC["k_s"], QC["b_s"]], rtol=0.01)
    bfgs = fit(
        start, run, free=["k_s", "b_s"], solver=optx.BFGS(rtol=1e-9, atol=1e-12), max_steps=200
    )
    np.testing.assert_allclose(bfgs.estimate, res.estimate, rtol=1e-3)


@pytest.mark.parametrize("solver", [None, optx.Dogleg(rtol=1e-8, atol=1e-8)],
                         ids=["levenberg-marquardt", "dogleg"])  # fmt: skip
def test_residuals_evaluated_ahead_of_the_step_give_the_steps_own_evaluation(solver, monkeypatch):
    """The Gauss–Newton family is stepped with the residuals and Jacobian evaluated before
    each step, where the solver asks for them; the route where the step evaluates them
    itself (a host callback inside it) must give the same iterates, to rounding."""
    from bgjax._identify import _fit

    run = qc_run(seed=3)
    start = bgjax.QuarterCar(**dict(QC, k_s=15000.0, b_s=1700.0))
    ahead = fit(start, run, free=["k_s", "b_s"], solver=solver)
    monkeypatch.setattr(_fit, "_evaluates_ahead", lambda solver: False)
    inside = fit(start, run, free=["k_s", "b_s"], solver=solver)
    assert ahead.converged and inside.converged
    assert ahead.n_steps == inside.n_steps
    np.testing.assert_allclose(ahead.history, inside.history, rtol=1e-12, atol=0)
    np.testing.assert_allclose(ahead.estimate, inside.estimate, rtol=1e-12, atol=0)


def test_an_optax_minimiser_descends():
    run = qc_run(seed=1)
    start = bgjax.QuarterCar(**dict(QC, k_s=16000.0, b_s=1800.0))
    adam = optx.OptaxMinimiser(optax.adam(0.05), rtol=1e-9, atol=1e-12)
    slow = fit(start, run, free=["k_s", "b_s"], solver=adam, max_steps=60)
    assert slow.history[-1] < 0.2 * slow.history[0]
    assert not slow.converged and slow.result is bgjax.RESULTS.max_steps_reached


def test_band_limited_fit():
    run = qc_run(seed=2)
    start = bgjax.QuarterCar(**dict(QC, k_s=16000.0, b_s=1800.0))
    res = fit(start, run, free=["k_s", "b_s"], band=(0.5, 15.0))
    np.testing.assert_allclose(res.estimate, [QC["k_s"], QC["b_s"]], rtol=0.02)


def test_bad_fit_requests_are_clear_errors():
    run = qc_run()
    car = bgjax.QuarterCar(**QC)
    with pytest.raises(ValueError, match="not a field"):
        fit(car, run, free=["k_spring"])
    with pytest.raises(ValueError, match="outside"):
        fit(car, run, free={"k_s": (1.0, 10.0)})
    other = RideRun(
        run.road, run.measured, ("heave_acceleration", "suspension_deflection"), run.units
    )
    with pytest.raises(ValueError, match="not outputs of QuarterCar"):
        fit(car, other, free=["k_s"])
    with pytest.raises(ValueError, match="no free parameters"):
        fit(car, run, free=[])
    two = bgjax.wheel_inputs(bgjax.iso8608_profile(jax.random.key(1), length=60.0,
                                                   spacing=0.05, road_class="C"),
                             10.0, layout="roll_half_car")  # fmt: skip
    with pytest.raises(ValueError, match="2 wheels .* QuarterCar has 1 road inputs"):
        fit(car, RideRun(two, run.measured, run.channels, run.units), free=["k_s"])


def test_explicit_starts_are_used_and_the_best_is_kept():
    run = qc_run(seed=1)
    car = bgjax.QuarterCar(**dict(QC, k_s=16000.0, b_s=1800.0))
    starts = [{"k_s": 9000.0, "b_s": 900.0}, {"k_s": 21000.0, "b_s": 1450.0}]
    res = fit(car, run, free=["k_s", "b_s"], starts=starts, max_steps=50)
    assert res.starts_tried == 2
    # The kept start is one of those given (both reach the same optimum here).
    assert any(np.allclose(res.start, [s["k_s"], s["b_s"]], rtol=1e-12) for s in starts)
    np.testing.assert_allclose(res.estimate, [QC["k_s"], QC["b_s"]], rtol=0.01)
    with pytest.raises(ValueError, match="not free parameters"):
        fit(car, run, free=["k_s"], starts=[{"b_s": 1.0}])


def raised_road_run(seed=0, offset=0.02, channels=("sprung_acceleration",
                                                   "suspension_deflection"),
                    initial_state=None, length=60.0):  # fmt: skip
    """A quarter-car run logged as a car meets the road: the state is `initial_state`
    (default zero, the static equilibrium on a road at height 0) while the road starts
    `offset` up. Returns the run and the true initial state."""
    road = bgjax.iso8608_profile(jax.random.key(seed), length=length, spacing=0.05,
                                 road_class="C")  # fmt: skip
    inputs = bgjax.wheel_inputs(road, 10.0, layout="quarter_car")
    inputs = eqx.tree_at(lambda i: i.elevation, inputs, inputs.elevation + offset)
    x0 = jnp.zeros(4) if initial_state is None else jnp.asarray(initial_state)
    sim = np.asarray(bgjax.simulate(bgjax.QuarterCar(**QC), inputs, outputs=channels,
                                    initial_state=x0).outputs)  # fmt: skip
    rng = np.random.default_rng(seed)
    meas = sim + 0.05 * sim.std(axis=0) * rng.normal(size=sim.shape)
    units = tuple("m" if c.startswith("suspension") else "m/s^2" for c in channels)
    return RideRun(inputs, jnp.asarray(meas), tuple(channels), units, name=f"raised{seed}"), x0


def test_a_run_that_starts_off_equilibrium_is_fitted_with_its_initial_state():
    """Acceptance (issue: runs as they are logged): the default estimates the initial state,
    recovers the parameters as well as from an equilibrium start, and reports the state; the
    old assumption (equilibrium) is confidently wrong on the same data, and its classical
    intervals come with a warning that the residuals are not white."""
    run, x0 = raised_road_run()
    start = bgjax.QuarterCar(**dict(QC, k_s=14000.0, b_s=2100.0))
    truth = np.array([QC["k_s"], QC["b_s"]])
    res = fit(start, run, free=["k_s", "b_s"])
    assert res.converged, res.reason
    assert res.initial_state_method == ("estimate",)
    assert res.covariance_method == "hac"
    np.testing.assert_allclose(res.estimate, truth, rtol=0.005)
    assert np.all(np.abs(res.estimate - truth) < 3 * res.std)
    # The state the car was in, not the equilibrium 2 cm up: positions to 0.2 mm.
    assert res.state_names == (
        "sprung_heave",
        "unsprung_heave",
        "sprung_heave_dot",
        "unsprung_heave_dot",
    )
    np.testing.assert_allclose(res.initial_states[0][:2], x0[:2], atol=2e-4)
    road_start = float(run.road.elevation[0, 0])  # the equilibrium's body and wheel heights
    assert road_start > 0.005
    # The residuals left are white.
    for channel in run.channels:
        assert res.whiteness[0][channel]["ljung_box_p"] > 0.01

    with pytest.warns(UserWarning, match="not white"):
        old = fit(
            start, run, free=["k_s", "b_s"], initial_state="equilibrium", covariance="classical"
        )
    z_old = np.abs(old.estimate - truth) / old.std
    assert np.max(z_old) > 2.5, z_old
    assert np.max(np.abs(old.estimate / truth - 1)) > 3 * np.max(np.abs(res.estimate / truth - 1))
    np.testing.assert_allclose(old.initial_states[0], [road_start, road_start, 0, 0], rtol=1e-12)


def test_multi_run_fits_estimate_one_initial_state_per_run_or_take_them_given():
    moving = np.array([0.0, 0.0, 0.15, -0.3])  # body and wheel already moving at t = 0
    run_a, x0_a = raised_road_run(seed=1)
    run_b, x0_b = raised_road_run(seed=2, offset=-0.01, initial_state=moving)
    start = bgjax.QuarterCar(**dict(QC, k_s=16000.0, b_s=1800.0))
    res = fit(start, [run_a, run_b], free=["k_s", "b_s"])
    np.testing.assert_allclose(res.estimate, [QC["k_s"], QC["b_s"]], rtol=0.005)
    assert len(res.initial_states) == 2
    np.testing.assert_allclose(res.initial_states[0][:2], x0_a[:2], atol=2e-4)
    np.testing.assert_allclose(res.initial_states[1][:2], x0_b[:2], atol=2e-4)
    np.testing.assert_allclose(res.initial_states[1][2:], x0_b[2:], atol=0.02)
    # Given per run (one may still be estimated): used as given, and reported.
    mixed = fit(start, [run_a, run_b], free=["k_s", "b_s"], initial_state=[x0_a, "estimate"])
    assert mixed.initial_state_method == ("given", "estimate")
    np.testing.assert_array_equal(mixed.initial_states[0], np.asarray(x0_a))
    np.testing.assert_allclose(mixed.estimate, res.estimate, rtol=2e-3)


def test_bad_initial_states_are_clear_errors():
    run, _ = raised_road_run(length=20.0)
    car = bgjax.QuarterCar(**QC)
    with pytest.raises(ValueError, match="'estimate', 'equilibrium' or a state array"):
        fit(car, run, free=["k_s"], initial_state="rest")
    with pytest.raises(ValueError, match=r"shape \(4,\), the states \('sprung_heave'"):
        fit(car, run, free=["k_s"], initial_state=np.zeros(3))
    with pytest.raises(ValueError, match="not finite"):
        fit(car, run, free=["k_s"], initial_state=[0.0, np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="warmup must be non-negative"):
        fit(car, run, free=["k_s"], warmup=-1.0)
    with pytest.raises(ValueError, match="'hac' or 'classical'"):
        fit(car, run, free=["k_s"], covariance="sandwich")
    with pytest.raises(ValueError, match="fit.*initial_state=.*not in simulate_options"):
        fit(car, run, free=["k_s"], simulate_options={"initial_state": np.zeros(4)})


def test_a_run_too_short_to_separate_its_transient_is_flagged():
    """50 ms of suspension travel alone: with the initial state unknown the stiffness is
    barely determined (the free response absorbs what the data hold), and the fit says so."""
    run, x0 = raised_road_run(channels=("suspension_deflection",))
    short = RideRun(
        bgjax.WheelInputs(ts=run.ts[:11], elevation=run.road.elevation[:11],
                          elevation_rate=run.road.elevation_rate[:11], jump_ts=jnp.zeros(0),
                          wheel_names=run.road.wheel_names),
        run.measured[:11], run.channels, run.units)  # fmt: skip
    car = bgjax.QuarterCar(**dict(QC, k_s=18000.0))
    with pytest.warns(IdentifiabilityWarning, match="too short to separate the initial"):
        fit(car, short, free=["k_s", "b_s"], max_steps=20)
    known = fit(car, short, free=["k_s", "b_s"], max_steps=20, initial_state=x0)
    assert np.all(np.isfinite(known.std))


def test_optimistix_verdicts_map_to_result_codes():
    from bgjax._results import from_optimistix

    expected = {"successful": "successful", "nonlinear_max_steps_reached": "max_steps_reached",
                "nonfinite": "nonfinite", "nonlinear_divergence": "stalled",
                "singular": "solver_failed"}  # fmt: skip
    for name, code in expected.items():
        assert from_optimistix(getattr(optx.RESULTS, name)) is bgjax.RESULTS(code)
    assert str(bgjax.RESULTS.max_steps_reached) == "max_steps_reached"


@pytest.mark.parametrize("n_channels", [1, 7])
def test_the_channels_figure_title_clears_its_column_titles(tmp_path, monkeypatch, n_channels):
    """The report's channels figure, short (one channel) or tall (seven): the figure's title
    overlaps none of the columns' titles."""
    from types import SimpleNamespace

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bgjax._identify import _report

    t = np.arange(4001) * 0.005
    measured = np.random.default_rng(0).normal(size=(t.size, n_channels))
    run = SimpleNamespace(ts=t, measured=measured, channels=[f"c{i}" for i in range(n_channels)],
                          units=["m"] * n_channels, name="run")  # fmt: skip
    figures = []
    monkeypatch.setattr(plt, "close", figures.append)  # keep the figure to measure it
    _report._channels_plot(tmp_path, run, 0.9 * measured, plt)
    (fig,) = figures
    renderer = fig.canvas.get_renderer()
    title = fig._suptitle.get_window_extent(renderer)
    titles = [ax.title.get_window_extent(renderer) for ax in fig.axes if ax.get_title()]
    assert len(titles) == 3
    assert not any(title.overlaps(box) for box in titles)
    monkeypatch.undo()
    plt.close(fig)

"""Suspension design: gradients of the design objective, an active limit located against a
brute-force grid search, the Pareto front's monotonicity, the assembly guard, bad inputs and
the report files."""

import json

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import bgjax
from bgjax._design import (
    AssemblyGuard,
    DesignProblem,
    assembly_margins,
    design,
    pareto_front,
    write_design_report,
)

SPEEDS = np.array([10.0, 20.0])
WS_LIMIT = 0.012  # m: tighter than the comfort optimum allows, looser than the start needs


@pytest.fixture(scope="module")
def roads():
    return [
        bgjax.iso8608_profile(jax.random.key(s), length=20.0, spacing=0.05, road_class="C")
        for s in range(2)
    ]


@pytest.fixture(scope="module")
def car():
    return bgjax.example_quarter_car()


@pytest.fixture(scope="module")
def constrained(car, roads):
    calls = []
    result = design(
        car,
        roads,
        SPEEDS,
        free=["b_s"],
        limits={"working_space_rms": WS_LIMIT},
        steps=150,
        progress=lambda i, values: calls.append((i, values)),
    )
    return result, calls


def _reference_metrics(cars, roads):
    """Per car (leading axis): worst RMS suspension deflection over the runs and the mean
    Wk-weighted RMS body acceleration, from bgjax.simulate with the RMS in plain numpy."""
    runs = [bgjax.wheel_inputs(r, s, layout="quarter_car") for r in roads for s in SPEEDS]
    inputs = jax.tree.map(lambda *x: jnp.stack(x), *runs)

    @jax.jit
    @jax.vmap
    def outputs(c):
        return jax.vmap(
            lambda u: (
                bgjax.simulate(
                    c, u, outputs=("sprung_acceleration", "suspension_deflection")
                ).outputs
            )
        )(inputs)

    y = np.asarray(outputs(cars))  # (n_cars, n_runs, n_times, 2)
    working_space = np.max(np.sqrt(np.mean(y[..., 1] ** 2, axis=2)), axis=1)
    comfort = np.mean(
        [
            np.asarray(bgjax.weighted_rms(y[:, j, :, 0], float(u.ts[1] - u.ts[0])))
            for j, u in enumerate(runs)
        ],
        axis=0,
    )
    return working_space, comfort


def test_objective_gradient_matches_central_differences(car, roads):
    problem = DesignProblem(car, roads, SPEEDS, free=["k_s", "b_s"])
    space = problem.space

    @jax.jit
    def value_and_grad(p):
        return jax.value_and_grad(lambda q: problem.objective(space.to_theta(q), 1.0, 0.5)[0])(p)

    p0 = jnp.asarray(space.initial_physical())
    value, grad = value_and_grad(p0)
    assert np.all(np.isfinite(grad)) and np.all(grad != 0)
    for i in range(2):
        h = 1e-5 * float(p0[i])
        e = jnp.zeros(2).at[i].set(h)
        fd = (float(value_and_grad(p0 + e)[0]) - float(value_and_grad(p0 - e)[0])) / (2 * h)
        np.testing.assert_allclose(float(grad[i]), fd, rtol=1e-5)


def test_simulated_roads_stream_and_agree_with_the_trajectory_route(car, roads):
    """The default design reduces its simulated runs inside the recursion; an option only the
    trajectory route has (segments) keeps that route. Metrics and the objective's gradient
    agree to round-off."""
    streamed = DesignProblem(car, roads, SPEEDS, free=["k_s", "b_s"])
    trajectory = DesignProblem(car, roads, SPEEDS, free=["k_s", "b_s"],
                               simulate_options={"checkpoint_segment": 64})  # fmt: skip
    assert streamed.streaming is not None and trajectory.streaming is None
    theta = streamed.theta_start + jnp.asarray([0.2, -0.3])
    # One compiled program per route gives the metrics, the objective and its gradient.
    ((j1, m1), g1), ((j2, m2), g2) = (
        jax.jit(jax.value_and_grad(lambda t, p=p: p.objective(t, 1.0, 0.5), has_aux=True))(theta)
        for p in (streamed, trajectory)
    )
    assert set(m1) == set(m2) and np.all(np.isfinite(j1))
    for name in m1:
        np.testing.assert_allclose(m1[name], m2[name], rtol=1e-10, err_msg=name)
    np.testing.assert_allclose(j1, j2, rtol=1e-10)
    np.testing.assert_allclose(g1, g2, rtol=1e-8)


def test_active_limit_matches_grid_search(constrained, car, roads):
    result, calls = constrained
    # The optimiser improved comfort, compiled its step once and reported every step.
    assert result.comfort < 0.95 * result.start_comfort
    assert result.objective < result.start_objective
    # (at most once: an earlier test of the same structure may have compiled it already)
    assert result.n_traces <= 1 and result.n_steps == 150 and len(calls) == 150
    assert [i for i, _ in calls] == list(range(150))
    assert result.result is bgjax.RESULTS.successful
    assert result.history["objective"].shape == (150,)
    # The limit is satisfied and active at the end.
    c = result.constraints["working_space_rms"]
    assert result.satisfied and c["satisfied"]
    assert 0.99 * WS_LIMIT < c["worst"] <= 1.001 * WS_LIMIT
    # Brute force over the damping: the constrained optimum is the feasible grid point of
    # best comfort.
    grid = np.linspace(1000.0, 1500.0, 51)
    values = np.append(grid, result.parameters[0])  # the design's optimum rides along
    cars = eqx.tree_at(
        lambda q: q.b_s, jax.vmap(lambda _: car)(jnp.asarray(values)), jnp.asarray(values)
    )
    working_space, comfort = _reference_metrics(cars, roads)
    feasible = working_space[:-1] <= WS_LIMIT
    assert feasible.any() and not feasible.all()  # the limit cuts the grid
    best = grid[feasible][np.argmin(comfort[:-1][feasible])]
    assert abs(result.parameters[0] - best) <= 2 * (grid[1] - grid[0])
    # The design's own metrics agree with the reference at its optimum.
    np.testing.assert_allclose(c["worst"], working_space[-1], rtol=1e-8)
    np.testing.assert_allclose(result.comfort, comfort[-1], rtol=1e-8)


def test_a_second_design_of_the_same_structure_reuses_the_compiled_step(constrained, car,
                                                                         roads):  # fmt: skip
    result, _ = constrained
    # The same problem again: no new compilation, the same answer.
    again = design(
        car, roads, SPEEDS, free=["b_s"], limits={"working_space_rms": WS_LIMIT}, steps=150
    )
    assert again.n_traces == 0
    np.testing.assert_array_equal(again.parameters, result.parameters)
    # Another limit value and another start are leaves of the compiled step, not constants
    # baked into it: the looser limit is met and active at its own value.
    looser = 1.08 * WS_LIMIT
    start = eqx.tree_at(lambda q: q.b_s, car, 0.9 * car.b_s)
    other = design(
        start, roads, SPEEDS, free=["b_s"], limits={"working_space_rms": looser}, steps=150
    )
    assert other.n_traces == 0
    assert other.start[0] == pytest.approx(0.9 * float(car.b_s))
    c = other.constraints["working_space_rms"]
    assert c["limit"] == pytest.approx(looser) and c["satisfied"]
    assert 0.99 * looser < c["worst"] <= 1.001 * looser
    assert other.parameters[0] < result.parameters[0]  # a looser limit allows softer damping


def test_pareto_front_trades_comfort_for_road_holding(car, roads):
    weights = np.array([0.0, 0.3, 0.6, 1.0])
    front = pareto_front(car, roads, SPEEDS, free=["k_s", "b_s"], weights=weights, steps=100)
    assert front.n_traces <= 1 and front.parameters.shape == (4, 2)
    # Comfort worsens and road holding improves as the road-holding weight grows.
    assert np.all(np.diff(front.comfort) > 0)
    assert np.all(np.diff(front.road_holding) < 0)
    # The two ends beat the start design on their own criterion.
    assert front.comfort[0] < front.start_comfort
    assert front.road_holding[-1] < front.start_road_holding
    # Each member is the vehicle its parameters describe.
    for v, p in zip(front.vehicles, front.parameters):
        np.testing.assert_allclose([float(v.k_s), float(v.b_s)], p)


def test_a_bounded_parameter_starts_at_the_vehicles_value(car, roads):
    # The bounds' midpoint (35 kN/m) is not the car's spring (20 kN/m): the optimiser and the
    # reported start must both be the car as given.
    result = design(car, roads, SPEEDS, free={"k_s": (10e3, 60e3)}, steps=1)
    np.testing.assert_allclose(result.start, [20e3])
    _, comfort = _reference_metrics(jax.tree.map(lambda x: jnp.asarray(x)[None], car), roads)
    np.testing.assert_allclose(result.start_comfort, comfort[0], rtol=1e-9)
    np.testing.assert_allclose(result.history["comfort"][0], comfort[0], rtol=1e-9)
    with pytest.raises(ValueError, match=r"start value of 'k_s' \(20000.0\) is outside"):
        design(car, roads, SPEEDS, free={"k_s": (30e3, 60e3)}, steps=1)
    # Bounds as a list or an array are the same bounds (and the same compiled step).
    for bounds in ([10e3, 60e3], np.array([10e3, 60e3])):
        again = design(car, roads, SPEEDS, free={"k_s": bounds}, steps=1)
        assert again.n_traces == 0
        np.testing.assert_array_equal(again.parameters, result.parameters)
    with pytest.raises(ValueError, match="bounds of 'k_s' must be a pair"):
        design(car, roads, SPEEDS, free={"k_s": 3e4}, steps=1)


def test_assembly_guard_stops_at_the_boundary():
    # Comfort alone wants the spring axis flat (zero wheel rate): the unconstrained optimum lies
    # outside |sin(alpha)| >= tolerance. A large tolerance keeps the run short.
    half = bgjax.example_half_car()
    roads = [
        bgjax.iso8608_profile(
            jax.random.key(3),
            length=10.0,
            spacing=0.05,
            road_class="C",
            tracks=bgjax.IndependentTracks(),
        )
    ]
    guard = AssemblyGuard(tolerance=0.5)
    # Without the physical limits (on by default), whose sag limit would stop it first.
    result = design(
        half,
        roads,
        [15.0],
        free=["alpha"],
        steps=40,
        assembly=guard,
        optimiser=optax.adam(0.1),
        physical_limits={},
    )
    alpha = float(result.vehicle.alpha)
    assert np.all(result.history["lowest_margin"] > 0)
    assert 0.5 < abs(np.sin(alpha)) < 0.5 + guard.barrier_width + 0.02
    assert result.margins["spring axis (|sin alpha|)"] > 0
    assert np.any(result.history["step_scale"] < 1) or np.any(
        result.history["lowest_margin"] < guard.barrier_width
    )
    # Beyond the boundary comfort would still improve: the guard, not the objective, stopped it.
    inputs = bgjax.wheel_inputs(roads[0], 15.0, layout="roll_half_car")

    @jax.jit
    @jax.vmap
    def heave(a):
        return bgjax.simulate(
            eqx.tree_at(lambda h: h.alpha, half, a), inputs, outputs=("heave_acceleration",)
        ).outputs[:, 0]

    y = np.asarray(heave(jnp.array([alpha, 0.6 * alpha])))
    at_design, beyond = (
        float(bgjax.weighted_rms(v, float(inputs.ts[1] - inputs.ts[0]))) for v in y
    )
    np.testing.assert_allclose(at_design, result.comfort, rtol=1e-8)
    assert beyond < at_design


def test_assembly_margins_without_raising():
    # One car, four corners: swing axle in and out of reach, double wishbone closing and not.
    axle = bgjax.SwingAxle(r1=0.25, r2=0.2, r4=0.4)
    L, E = np.array([0.35, 0.35]), np.array([0.35, -0.1])
    reach = bgjax.SwingAxleSuspension(axle, L=L, E=E, G_z=-0.3)
    no_reach = bgjax.SwingAxleSuspension(axle, L=L, E=E, G_z=-0.55)
    dw = bgjax.DoubleWishbone(r1=0.25, r2=0.2, r4=0.4, r5=0.3, r7=0.1, r8=0.304, rho4=-1.736)
    J, L_dw, E_dw = np.array([0.05, 0.3]), np.array([0.25, 0.45]), np.zeros(2)
    closes = bgjax.DoubleWishboneSuspension(dw, J=J, L=L_dw, E=E_dw, R_z=0.02)
    open_ = eqx.tree_at(lambda s: s.geometry.r5, closes, jnp.asarray(0.05))  # cannot reach B
    car = bgjax.FullCar(
        m_s=1200,
        I_xx=420,
        I_yy=1800,
        m_u=40,
        k_s=3e4,
        b_s=2200,
        k_t=2e5,
        b_t=60,
        a=1.1,
        b=1.5,
        t_f=1.5,
        t_r=1.48,
        suspensions=[reach, no_reach, closes, open_],
    )
    m = {k: float(v) for k, v in eqx.filter_jit(assembly_margins)(car).items()}
    s_in, s_out = (-0.3 - E[1]) / 0.4, (-0.55 - E[1]) / 0.4
    np.testing.assert_allclose(
        m["FL lower arm reach (cos beta5)"], np.sqrt(1 - s_in**2) - 0.05, rtol=1e-12
    )
    beta5 = np.arcsin(s_in)
    d = E + 0.25 * np.array([np.cos(beta5), np.sin(beta5)]) - L
    np.testing.assert_allclose(
        m["FL damper column length / r4"], np.hypot(*d) / 0.4 - 0.05, rtol=1e-12
    )
    # Out of reach: reported (as 1 - s², negative), not raised.
    np.testing.assert_allclose(m["FR lower arm reach (cos beta5)"], 1 - s_out**2 - 0.05, rtol=1e-12)
    assert m["FR lower arm reach (cos beta5)"] < 0
    with pytest.raises(Exception, match="out of the arm's reach"):
        axle.solve_position(L, E, -0.55)
    # The closing double wishbone: the upper arm's angle from the closed 4-bar.
    assert m["RL 4-bar closes"] == 1.0 and m["RL upper arm (cos beta7)"] > 0
    state = dw.solve_position(J, L_dw, E_dw, 0.02)
    g = E_dw + 0.4 * np.array([np.cos(state.beta5), np.sin(state.beta5)])
    b = g + 0.304 * np.array([np.cos(state.beta8), np.sin(state.beta8)])
    np.testing.assert_allclose(np.hypot(*(b - J)), 0.3, rtol=1e-9)  # the 4-bar closed
    np.testing.assert_allclose(m["RL upper arm (cos beta7)"], (b - J)[0] / 0.3 - 0.05, rtol=1e-8)
    assert m["RR 4-bar closes"] == -1.0
    assert all(v == -1.0 for k, v in m.items() if k.startswith("RR "))
    assert m["k_s must be positive (k_s)"] == 1.0


def test_bad_inputs_give_clear_errors(car, roads):
    kw = dict(free=["k_s"], steps=2)
    with pytest.raises(ValueError, match="limit 'rattle' names no ride metric"):
        design(car, roads, SPEEDS, limits={"rattle": 0.01}, **kw)
    with pytest.raises(ValueError, match="must be finite and positive"):
        design(car, roads, SPEEDS, limits={"working_space_rms": -1.0}, **kw)
    with pytest.raises(ValueError, match="not a field of QuarterCar"):
        design(car, roads, SPEEDS, free=["k_spring"])
    with pytest.raises(ValueError, match="speeds must be finite and positive"):
        design(car, roads, [10.0, -5.0], **kw)
    with pytest.raises(ValueError, match="method must be one of"):
        design(car, roads, SPEEDS, method="barrier", **kw)
    with pytest.raises(ValueError, match="steps must be a positive integer"):
        design(car, roads, SPEEDS, free=["k_s"], steps=0)
    with pytest.raises(ValueError, match="not both 0"):
        design(car, roads, SPEEDS, comfort_weight=0.0, **kw)
    with pytest.raises(ValueError, match="optax.GradientTransformation"):
        design(car, roads, SPEEDS, optimiser="adam", **kw)
    with pytest.raises(ValueError, match=r"weights must lie in \[0, 1\]"):
        pareto_front(car, roads, SPEEDS, weights=[0.0, 1.5], **kw)
    with pytest.raises(ValueError, match="road has 2 wheels"):
        design(car, roads, SPEEDS, layout="roll_half_car", **kw)
    with pytest.raises(ValueError, match="non-empty list of bgjax.ISO8608Road"):
        design(car, [], SPEEDS, **kw)
    with pytest.raises(ValueError, match="start design is not assemblable"):
        design(
            bgjax.example_half_car(),
            roads,
            SPEEDS,
            free=["alpha"],
            steps=2,
            assembly=AssemblyGuard(tolerance=0.99),
        )
    with pytest.raises(ValueError, match="barrier_width must be positive"):
        AssemblyGuard(barrier_width=0.0)


def test_report_files(constrained, tmp_path):
    result, _ = constrained
    out = tmp_path / "report"
    write_design_report(out, result)
    record = json.loads((out / "design.json").read_text())
    assert record["design"]["parameters"][0]["parameter"] == "b_s"
    assert record["design"]["satisfied"] is True
    assert record["design"]["result"] == "successful"
    assert "working_space_rms" in (out / "table.txt").read_text()
    assert (out / "history.png").stat().st_size > 0
    before = (out / "design.json").read_bytes()
    with pytest.raises(FileExistsError, match="exists"):
        write_design_report(out, result)
    assert (out / "design.json").read_bytes() == before
    write_design_report(out, result, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no temporaries left

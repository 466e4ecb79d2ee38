"""Every vehicle declares what the layers above ask of it (`bgjax.AbstractVehicle`): its
parameters' value checks, its road inputs and its output channels; those layers refuse what
is not a vehicle with an error that says so."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bgjax

VEHICLES = {
    "quarter": bgjax.example_quarter_car,
    "half": bgjax.example_half_car,
    "full": bgjax.example_full_car,
    "nonlinear": bgjax.example_nonlinear_half_car,
}
# A parameter of each that must be positive.
POSITIVE = {"quarter": "k_s", "half": "k_1", "full": "k_s", "nonlinear": "k_1"}


@pytest.mark.parametrize("name", VEHICLES)
def test_vehicles_declare_their_roads_and_outputs(name):
    vehicle = VEHICLES[name]()
    assert isinstance(vehicle, bgjax.AbstractVehicle)
    n_wheels = {"quarter": 1, "half": 2, "full": 4, "nonlinear": 2}[name]
    assert len(vehicle.road_inputs) == n_wheels
    if isinstance(vehicle, bgjax.AbstractLinearVehicle):
        model = vehicle.linear_model()
        assert isinstance(model, bgjax.AbstractVehicle)
        assert vehicle.road_inputs == model.road_inputs
        assert vehicle.output_names == model.output_names
    else:  # the nonlinear half car: the outputs of its linearisation, in the same order
        assert vehicle.output_names == vehicle.linearised().output_names
        assert vehicle.road_inputs == vehicle.linearised().road_inputs


@pytest.mark.parametrize("name", VEHICLES)
def test_parameter_checks_flag_a_traced_invalid_value_without_raising(name):
    vehicle = VEHICLES[name]()
    field = POSITIVE[name]
    checks = vehicle.parameter_checks()
    assert checks and all(isinstance(c, bgjax.ParameterCheck) for c in checks)
    assert not any(bool(jnp.any(c.bad)) for c in checks)

    @jax.jit
    def valid(value):
        trial = eqx.tree_at(lambda v: getattr(v, field), vehicle, value)
        flagged = [c.name for c in trial.parameter_checks() if c.name == field]
        assert flagged, f"no check names {field}"
        return trial.parameters_valid()

    value = jnp.asarray(getattr(vehicle, field))  # the full car's per corner
    assert bool(valid(value))
    assert not bool(valid(value.at[..., 0].set(-1.0) if value.ndim else -value))


def test_a_concrete_invalid_value_is_refused_when_the_vehicle_is_built():
    with pytest.raises(ValueError, match="k_s must be positive"):
        bgjax.QuarterCar(m_s=300.0, m_u=40.0, k_s=-1.0, b_s=1e3, k_t=2e5, b_t=0.0)


def test_the_layers_refuse_what_is_not_a_vehicle():
    profile = bgjax.iso8608_profile(jax.random.key(0), length=20.0, spacing=0.05, road_class="B")
    road = bgjax.wheel_inputs(profile, 10.0, layout="quarter_car")
    run = bgjax.RideRun(road, np.zeros((road.ts.shape[0], 1)), ("sprung_acceleration",), ("m/s^2",))
    with pytest.raises(TypeError, match="fit needs a bgjax vehicle"):
        bgjax.fit({"k_s": 1.0}, run, free=["k_s"])
    with pytest.raises(TypeError, match="cannot simulate a dict"):
        bgjax.simulate({"k_s": 1.0}, road)
    with pytest.raises(TypeError, match="design needs a bgjax vehicle"):
        bgjax.design(bgjax.example_nonlinear_half_car(), profile, [10.0], free=["k_1"])
    with pytest.raises(TypeError, match="sweep's build must return a bgjax vehicle"):
        bgjax.sweep(lambda p: dict(p), {"k_s": np.ones(2)}, [profile], [10.0], layout="quarter_car")


def test_parameter_transforms_round_trip_and_keep_their_ranges():
    from bgjax._parameters import LinearTransform, LogisticTransform, LogTransform

    car = eqx.tree_at(lambda c: c.l_i, bgjax.example_half_car(), jnp.asarray(0.0))
    space = bgjax.ParameterSpace(car, {"k_1": None, "b_1": (500.0, 8000.0), "l_i": None})
    kinds = [type(p.transform) for p in space.parameters]
    assert kinds == [LogTransform, LogisticTransform, LinearTransform]
    assert space.parameters[1].bounds == (500.0, 8000.0) and space.parameters[0].bounds is None
    theta = jnp.array([-30.0, 40.0, 2.5])  # far out: the ranges must still hold
    physical = np.asarray(space.to_physical(theta))
    assert physical[0] > 0 and 500.0 <= physical[1] <= 8000.0
    start = space.initial_physical()
    np.testing.assert_allclose(space.to_physical(space.to_theta(start)), start, rtol=1e-14)
    # Each transform by its formula, in numpy.
    moved = np.asarray(space.to_physical(jnp.array([0.3, -0.7, 0.4])))
    sigmoid = 1.0 / (1.0 + np.exp(0.7))
    np.testing.assert_allclose(moved[0], start[0] * np.exp(0.3), rtol=1e-14)
    np.testing.assert_allclose(moved[1], 500.0 + 7500.0 * sigmoid, rtol=1e-14)
    np.testing.assert_allclose(moved[2], start[2] + 0.4 * max(abs(start[2]), 1.0), rtol=1e-14)
    assert not np.isfinite(space.to_theta(np.array([-1.0, 400.0, 0.0]))[:2]).any()
